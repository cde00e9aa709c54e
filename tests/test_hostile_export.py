"""``pp-r2r export`` on hostile inputs (issue 19): a dataset changed after its build, names that
lead out of it.

Each test asserts the one line of the error (exact stderr), the exit status, and that nothing
outside the working folders was read or written (:func:`hostile.confined`); a named pipe must
not hang the command (:func:`hostile.no_hang`). Export writes ids and scans into JSON, never
into file names, so the id cases of the other commands do not apply.
"""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from hostile import DATASET_CASES, House, confined, house_dataset, no_hang
from pp_r2r.cli import cli


@pytest.fixture
def house(tmp_path) -> House:
    return house_dataset(tmp_path)


def _export(house: House, *args: str):
    argv = ["export", str(house.ds), "--to", "r2r-uno", "--out", str(house.out), "-q", *args]
    with confined(house.root, house.out, *house.folders), no_hang():
        return CliRunner().invoke(cli, argv)


@pytest.mark.parametrize("case", sorted(DATASET_CASES))
def test_a_hostile_dataset_is_refused(house, case):
    message = DATASET_CASES[case](house)
    result = _export(house)
    assert (result.exit_code, result.stderr) == (1, f"Error: {message}\n")
    assert not house.out.exists()


def test_no_verify_reads_a_changed_file(house):
    DATASET_CASES["changed-byte"](house)
    result = _export(house, "--no-verify")
    assert result.exit_code == 0, result.stderr
    assert [p.name for p in house.out.iterdir()] == ["block_1_edge_list.json"]


@pytest.mark.parametrize("name, why", [
    ("R2R_train\n_enc.json", "holds a control character (a newline, a tab, ...)"),
    ("R2R_train_enc\udcff.json", "holds a byte that is not UTF-8"),
])
def test_an_enc_file_whose_name_cannot_be_an_output_name_is_refused(house, name, why):
    """``--to r2r-enc`` writes each split under its ``--enc`` file's name: a name that cannot
    be a file name everywhere is refused, the file named, before anything is written."""
    import os

    enc = os.path.join(os.fsencode(house.root / "work"), os.fsencode(name))
    with open(enc, "wb") as f:
        f.write(b"[]")
    argv = ["export", str(house.ds), "--to", "r2r-enc", "--enc", os.fsdecode(enc), "--out",
            str(house.out), "-q"]
    with no_hang():
        result = CliRunner().invoke(cli, argv)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {os.fsdecode(enc)!r}: its file name {why} - the file written from it keeps "
        "its name: rename the file\n")
    assert not house.out.exists()


def test_a_pipe_as_an_enc_file_is_refused_without_waiting(house):
    import os

    enc = house.root / "work" / "R2R_train_enc.json"
    os.mkfifo(enc)
    argv = ["export", str(house.ds), "--to", "r2r-enc", "--enc", str(enc), "--split", "train",
            "--out", str(house.out), "-q"]
    with no_hang():
        result = CliRunner().invoke(cli, argv)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {enc}: not a regular file (a named pipe) - the --enc file must be one\n")
    assert not house.out.exists()
