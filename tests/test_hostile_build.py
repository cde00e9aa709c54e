"""``pp-r2r build`` on hostile inputs (issue 19): annotation entries whose scan id would name a
file outside the connectivity folder, ids that are not ids, inputs that are not files.

Each test asserts the one line of the error (exact stderr), the exit status, and that nothing
outside the working folders was read or written (:func:`hostile.confined`: the build reads the
annotation files and the connectivity folder, and writes only under ``--out``, nothing there
on an error); a named pipe must not hang the command (:func:`hostile.no_hang`).
"""

from __future__ import annotations

import os
from pathlib import Path

import orjson
import pytest
from click.testing import CliRunner

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan
from hostile import confined, no_hang, one_line
from pp_r2r.cli import cli
from pp_r2r.io.names import ID_SHAPE


@pytest.fixture
def work(tmp_path) -> Path:
    """``work/connectivity`` (the house scan) and ``bait/house_connectivity.json`` beside it,
    outside, where a scan id ``../../bait/house`` would lead."""
    write_scan(tmp_path / "work" / "connectivity", "house", HOUSE, HOUSE_EDGES)
    write_scan(tmp_path / "bait", "house", HOUSE, HOUSE_EDGES)
    return tmp_path / "work"


def _build(work: Path, *inputs: Path):
    out = work.parent / "out"
    argv = ["build", "--connectivity", str(work / "connectivity"), *map(str, inputs),
            "--radius", "none", "--out", str(out), "-q"]
    with confined(work.parent, out, work), no_hang():
        result = CliRunner().invoke(cli, argv)
    assert not out.exists()  # nothing written, not even the folder
    return result


def _input(work: Path, **change) -> Path:
    return write_json(work / "R2R_train.json", [house_entry(1, ["a", "b", "c"], **change)])


@pytest.mark.parametrize("scan, shown", [
    ("../../bait/house", "'../../bait/house'"),   # the bait's file is a valid connectivity file
    ("house/../../../bait/house", "'house/../../../bait/house'"),
    ("house\x00", "'house\\x00'"),
    ("house\n", "'house\\n'"),
    ("", "''"),
    (".", "'.'"),
])
def test_a_scan_id_that_is_not_one_is_refused_before_a_file_is_named(work, scan, shown):
    r2r = _input(work, scan=scan)
    result = _build(work, r2r)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {r2r}: entry 0 (path_id 1): field 'scan': {shown} is not a scan id - "
        f"{ID_SHAPE}\n")


def test_an_absolute_scan_id_is_refused(work):
    scan = "/bait/house"  # short: a long value is shown cut, whatever its folder's depth
    r2r = _input(work, scan=scan)
    result = _build(work, r2r)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {r2r}: entry 0 (path_id 1): field 'scan': {scan!r} is not a scan id - "
        f"{ID_SHAPE}\n")


def test_a_viewpoint_with_a_nul_is_refused(work):
    r2r = write_json(work / "R2R_train.json", [house_entry(1, ["a", "b\x00", "c"])])
    result = _build(work, r2r)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {r2r}: entry 0 (path_id 1): field 'path[1]': 'b\\x00' is not a viewpoint id "
        f"- {ID_SHAPE}\n")


@pytest.mark.parametrize("pid, shown", [("p1\n", "'p1\\n'"), ("p\x001", "'p\\x001'")])
def test_a_string_id_with_a_control_character_is_refused(work, pid, shown):
    r2r = write_json(work / "R2R_train.json", [house_entry(pid, ["a", "b", "c"])])
    result = _build(work, r2r)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {r2r}: entry 0 (path_id {shown}): field 'path_id': {shown} holds a control "
        "character - an id is a number or a text on one line\n")


@pytest.mark.parametrize("name", ["R2R_train.json", "R2R_train.jsonl"])
def test_a_very_large_entry_gives_one_short_line(work, name):
    entry = house_entry(1, ["a", "b", "c"], scan="h" * 4_000_000)
    path = work / name
    path.write_bytes(orjson.dumps(entry if name.endswith("l") else [entry]))
    result = _build(work, path)
    assert result.exit_code == 1 and one_line(result.stderr) and len(result.stderr) < 400
    where = "line 1" if name.endswith("l") else "entry 0"
    assert result.stderr.startswith(f"Error: {path}: {where} (path_id 1): field 'scan': 'hhhh")
    assert result.stderr.endswith(f"...' is not a scan id - {ID_SHAPE}\n")


@pytest.mark.parametrize("name", ["R2R_train.json", "R2R_train.jsonl"])
@pytest.mark.parametrize("make, kind", [(os.mkfifo, "a named pipe"), (Path.mkdir, "a folder")])
def test_an_input_that_is_not_a_regular_file_is_refused(work, name, make, kind):
    make(work / name)
    result = _build(work, work / name)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {work / name}: not a regular file ({kind})\n")


def test_a_connectivity_file_that_is_a_pipe_does_not_hang(work):
    conn = work / "connectivity" / "house_connectivity.json"
    conn.unlink()
    os.mkfifo(conn)
    result = _build(work, _input(work))
    assert (result.exit_code, result.stderr) == (
        1, f"Error: scan house: {conn}: not a regular file (a named pipe)\n")


def test_a_symlink_in_the_connectivity_folder_is_followed(work, tmp_path):
    """The connectivity folder is the user's own: a link there is theirs to make (the
    manifest records the SHA-256 of what was read)."""
    conn = work / "connectivity" / "house_connectivity.json"
    conn.unlink()
    conn.symlink_to(tmp_path / "bait" / "house_connectivity.json")
    result = CliRunner().invoke(cli, ["build", "--connectivity", str(work / "connectivity"),
                                      str(_input(work)), "--out", str(tmp_path / "out"), "-q"])
    assert result.exit_code == 0, result.stderr
