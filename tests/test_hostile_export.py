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
