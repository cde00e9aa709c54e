"""``pp-r2r stats`` on hostile inputs (issue 19): a dataset changed after its build, names that
lead out of it, ids that are not ids.

Each test asserts the one line of the error (exact stderr), the exit status, and that nothing
outside the working folders was read or written (:func:`hostile.confined`); a named pipe must
not hang the command (:func:`hostile.no_hang`).
"""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from hostile import DATASET_CASES, House, change_entry, confined, house_dataset, no_hang
from pp_r2r.cli import cli
from pp_r2r.io.jsonio import sha256_bytes
from pp_r2r.io.names import ID_SHAPE

BUILT_BY = " - not as pp-r2r build writes it (pp-r2r validate lists every problem)"


@pytest.fixture
def house(tmp_path) -> House:
    return house_dataset(tmp_path)


def _stats(house: House, *args: str):
    argv = ["stats", str(house.ds), "--format", "json", "--out", str(house.out / "stats.json"),
            "-q", *args]
    house.out.mkdir(exist_ok=True)
    with confined(house.root, house.out, *house.folders), no_hang():
        return CliRunner().invoke(cli, argv)


@pytest.mark.parametrize("case", sorted(DATASET_CASES))
def test_a_hostile_dataset_is_refused(house, case):
    message = DATASET_CASES[case](house)
    result = _stats(house)
    assert (result.exit_code, result.stderr) == (1, f"Error: {message}\n")
    assert not (house.out / "stats.json").exists()


def test_no_verify_reads_a_changed_file(house):
    DATASET_CASES["changed-byte"](house)
    result = _stats(house, "--no-verify")
    assert result.exit_code == 0, result.stderr
    assert (house.out / "stats.json").is_file()


def test_a_changed_table_is_refused(house):
    table = house.ds / "deletable_edges" / "R2R_train.json"
    data = table.read_bytes()
    changed = data.replace(b'"deletable":true', b'"deletable":tru ', 1)
    assert len(changed) == len(data) and changed != data
    table.write_bytes(changed)
    want = house.read_manifest()["splits"][0]["deletable_edges"]["sha256"]
    result = _stats(house)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {table}: not the file the manifest lists (rule 'checksum': {len(data)} "
        f"bytes, SHA-256 {sha256_bytes(changed)}; the manifest's deletable_edges record says "
        f"{len(data)} bytes, SHA-256 {want}) - the file changed after the build: check the "
        f"dataset with pp-r2r validate {house.ds}, or pass --no-verify to use it anyway\n")


@pytest.mark.parametrize("scan, shown", [
    ("../../../../bait/house", "'../../../../bait/house'"),
    ("/etc/passwd", "'/etc/passwd'"),
    ("house\x00", "'house\\x00'"),
    ("house\n", "'house\\n'"),
])
def test_a_scan_id_that_is_not_one_is_refused(house, scan, shown):
    change_entry(house, lambda e: e.update(scan=scan))
    result = _stats(house, "--connectivity", str(house.conn))
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {house.split}: entry 0: field 'scan': {shown} is not a Matterport3D id - "
        f"{ID_SHAPE}{BUILT_BY}\n")


def test_a_table_record_whose_scan_leads_out_is_refused_before_the_graph_is_read(house):
    change_entry(house, lambda r: r.update(scan="../bait/house"),
                 "deletable_edges/R2R_train.json")
    table = house.ds / "deletable_edges" / "R2R_train.json"
    result = _stats(house, "--connectivity", str(house.conn))
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {table}: entry 0: field 'scan': '../bait/house' is not a Matterport3D id - "
        f"{ID_SHAPE}{BUILT_BY}\n")


def test_a_plot_named_by_a_split_stays_in_its_folder(house):
    m = house.read_manifest()
    m["splits"][0]["name"] = "../../escaped"
    house.write_manifest(m)
    pytest.importorskip("matplotlib")
    result = _stats(house, "--plot", str(house.out / "plots"))
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {house.manifest}: split ../../escaped: '../../escaped_deletable_steps.png' "
        "has a '..' part - only a plain relative file name inside its folder is accepted\n")
