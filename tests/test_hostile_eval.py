"""``pp-r2r eval`` on hostile inputs (issue 19): a dataset changed after its build, names that
lead out of it, ids that are not ids, predictions that are not predictions.

Each test asserts the one line of the error (exact stderr), the exit status, and that nothing
outside the working folders was read or written (:func:`hostile.confined`); a named pipe must
not hang the command (:func:`hostile.no_hang`).
"""

from __future__ import annotations

import os
from pathlib import Path

import orjson
import pytest
from click.testing import CliRunner

from hostile import DATASET_CASES, House, change_entry, confined, house_dataset, no_hang, one_line
from pp_r2r.cli import cli
from pp_r2r.io.names import ID_SHAPE


@pytest.fixture
def house(tmp_path) -> House:
    return house_dataset(tmp_path)


def _eval(house: House, *args: str):
    house.out.mkdir(exist_ok=True)
    argv = ["eval", "--dataset", str(house.ds), "--split", "train", "--connectivity",
            str(house.conn), "--per-episode", str(house.out / "records.json"), "-q", *args]
    with confined(house.root, house.out, *house.folders), no_hang():
        return CliRunner().invoke(cli, argv)


@pytest.mark.parametrize("case", sorted(DATASET_CASES))
def test_a_hostile_dataset_is_refused(house, case):
    message = DATASET_CASES[case](house)
    result = _eval(house, "--oracle")
    assert (result.exit_code, result.stderr) == (1, f"Error: {message}\n")
    assert not (house.out / "records.json").exists()


def test_no_verify_reads_a_changed_file(house):
    DATASET_CASES["changed-byte"](house)
    result = _eval(house, "--oracle", "--no-verify")
    assert result.exit_code == 0, result.stderr
    assert (house.out / "records.json").is_file()


def test_a_lone_split_file_of_a_dataset_is_verified(house):
    message = DATASET_CASES["changed-byte"](house)
    house.out.mkdir()
    argv = ["eval", "--dataset", str(house.split), "--oracle", "--connectivity", str(house.conn)]
    with confined(house.root, house.out, *house.folders):
        result = CliRunner().invoke(cli, argv)
    assert (result.exit_code, result.stderr) == (1, f"Error: {message}\n")


def test_a_lone_split_file_beside_a_manifest_linked_out_is_refused(house):
    message = DATASET_CASES["manifest-symlink-out"](house)
    house.out.mkdir()
    argv = ["eval", "--dataset", str(house.split), "--oracle", "--connectivity", str(house.conn)]
    with confined(house.root, house.out, *house.folders):
        result = CliRunner().invoke(cli, argv)
    assert (result.exit_code, result.stderr) == (1, f"Error: {message}\n")


@pytest.mark.parametrize("scan, shown", [
    ("../../../../bait/house", "'../../../../bait/house'"),
    ("/etc/passwd", "'/etc/passwd'"),
    ("house\x00", "'house\\x00'"),
    ("house\n", "'house\\n'"),
    ("house/..", "'house/..'"),
])
def test_a_scan_id_that_is_not_one_is_refused_before_a_file_is_named(house, scan, shown):
    change_entry(house, lambda e: e.update(scan=scan))
    pid = orjson.loads(house.split.read_bytes())[0]["path_id"]
    result = _eval(house, "--oracle")
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {house.split}: entry 0 (path_id {pid}): field 'scan': {shown} is not a scan "
        f"id - {ID_SHAPE}\n")


def test_a_viewpoint_with_a_newline_is_refused(house):
    change_entry(house, lambda e: e["path"].__setitem__(1, "b\nc"))
    pid = orjson.loads(house.split.read_bytes())[0]["path_id"]
    result = _eval(house, "--oracle")
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {house.split}: entry 0 (path_id {pid}): field 'path[1]': 'b\\nc' is not a "
        f"viewpoint id - {ID_SHAPE}\n")


def test_a_very_large_scan_id_gives_one_short_line(house):
    change_entry(house, lambda e: e.update(scan="x" * 5_000_000))
    result = _eval(house, "--oracle")
    assert result.exit_code == 1 and one_line(result.stderr) and len(result.stderr) < 400
    assert "field 'scan': 'xxxxx" in result.stderr and f"is not a scan id - {ID_SHAPE}" in \
        result.stderr


def _predictions(house: House, edit) -> str:
    entries = orjson.loads(house.split.read_bytes())
    preds = [{"instr_id": f"{e['path_id']}_{k}", "trajectory": [[v, 0.0, 0.0] for v in e["path"]]}
             for e in entries for k in range(len(e["instructions"]))]
    edit(preds)
    house.out.mkdir()
    path = house.out / "preds.json"  # where the command may read and write
    path.write_bytes(orjson.dumps(preds))
    return str(path)


@pytest.mark.parametrize("iid, shown", [("1\x00_0", "'1\\x00_0'"), ("1\n_0", "'1\\n_0'")])
def test_an_instr_id_with_a_control_character_is_quoted(house, iid, shown):
    preds = _predictions(house, lambda p: p[0].update(instr_id=iid))
    result = _eval(house, "--results", preds)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {preds}: entry 0 (instr_id {shown}): not an instruction of split train "
        f"({house.split}) - ids are '<path_id>_<k>' for each instruction k of an entry\n")


def test_a_predicted_viewpoint_that_is_not_one_is_refused(house):
    preds = _predictions(house, lambda p: p[0]["trajectory"].append(["../x\n", 0.0, 0.0]))
    first = orjson.loads(Path(preds).read_bytes())[0]
    iid, k = first["instr_id"], len(first["trajectory"]) - 1
    result = _eval(house, "--results", preds)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {preds}: entry 0 (instr_id {iid}): field 'trajectory[{k}][0]': '../x\\n' is "
        f"not a viewpoint id - {ID_SHAPE}\n")


# --- the --ids file, opened as every file the user names (issue 27) ---

IDS_CASES = {
    "fifo": (lambda p: os.mkfifo(p), "not a regular file (a named pipe) - the --ids file must "
             "be one"),
    "binary": (lambda p: p.write_bytes(b"1\n\x89PNG\r\n\x1a\n"),
               "line 2: not UTF-8 text (byte 1 of the line) - is it a binary file?"),
    "endless-line": (lambda p: p.write_bytes(b"1" * ((1 << 20) + 1)),
                     f"line 1: longer than {1 << 20} bytes - is it the right file?"),
}


@pytest.mark.parametrize("case", sorted(IDS_CASES))
def test_a_hostile_ids_file_is_one_line(house, case):
    make, words = IDS_CASES[case]
    ids = house.out / "ids.txt"
    house.out.mkdir(exist_ok=True)
    make(ids)
    result = _eval(house, "--oracle", "--ids", str(ids))
    assert (result.exit_code, result.stderr) == (1, f"Error: {ids}: {words}\n")
    assert not (house.out / "records.json").exists()


def test_a_device_as_the_ids_file_is_refused_unread(house):
    result = _eval(house, "--oracle", "--ids", "/dev/zero")
    assert (result.exit_code, result.stderr) == (
        1, "Error: /dev/zero: not a regular file (a device) - the --ids file must be one\n")


def test_predictions_that_inflate_past_their_bound_are_refused(house, monkeypatch):
    """A gzipped predictions file is inflated a block at a time, within the bound (lowered
    here to 1 MiB so that the test stays small)."""
    import gzip

    from pp_r2r.io import files

    monkeypatch.setitem(files.LIMITS, "predictions", 1 << 20)
    preds = house.out / "preds.json.gz"
    house.out.mkdir(exist_ok=True)
    preds.write_bytes(gzip.compress(b"[" + b" " * (4 << 20) + b"]"))
    result = _eval(house, "--results", str(preds))
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {preds}: inflates to more than the {1 << 20} bytes a file may hold - is it "
        "the right file?\n")


def test_a_device_as_predictions_is_refused_unread(house):
    result = _eval(house, "--results", "/dev/zero")
    assert (result.exit_code, result.stderr) == (
        1, "Error: /dev/zero: not a regular file (a device)\n")
