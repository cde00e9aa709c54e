"""``pp-r2r validate`` on hostile inputs (issue 19): it reports what the other commands refuse,
and reads no file outside the dataset directory (a link that leads out is reported, never
followed), nor waits on a named pipe.

Each test asserts the problem's line in the report, the last line on stderr and the exit
status, and that nothing outside the working folders was read or written
(:func:`hostile.confined`, :func:`hostile.no_hang`).
"""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from hostile import DATASET_CASES, House, change_entry, confined, house_dataset, no_hang
from pp_r2r.cli import cli


@pytest.fixture
def house(tmp_path) -> House:
    return house_dataset(tmp_path)


def _validate(house: House, *args: str):
    house.out.mkdir(exist_ok=True)
    with confined(house.root, house.out, *house.folders), no_hang():
        return CliRunner().invoke(cli, ["validate", str(house.ds), "--connectivity",
                                        str(house.conn), *args])


@pytest.mark.parametrize("case, line", [
    ("dotdot", "  manifest.json: splits[0].file '../../../../bait/R2R_train.json' is not a file "
               "name in the dataset directory"),
    ("absolute", "  manifest.json: splits[0].file '/etc/passwd' is not a file name in the "
                 "dataset directory"),
    ("nul", "  manifest.json: splits[0].file 'R2R_train.json\\x00../x' is not a file name in "
            "the dataset directory"),
    ("newline", "  manifest.json: splits[0].file 'R2R_train.json\\n' is not a file name in the "
                "dataset directory"),
    ("table-dotdot", "  manifest.json: splits[0].deletable_edges.file "
                     "'deletable_edges/../../../../../bait/secret.json' is not a file in the "
                     "dataset directory"),
    ("symlink-out", "  manifest.json: splits[0].file 'R2R_train.json' is a symbolic link out of "
                    "the dataset directory, to {bait}/R2R_train.json - it is not read"),
    ("manifest-symlink-out", "  manifest.json: a symbolic link out of the dataset directory, to "
                             "{bait}/manifest.json - it is not read"),
    ("a-fifo", "  R2R_train.json: R2R_train.json is not a regular file in the dataset directory "
               "(manifest.json lists it at splits[0])"),
    ("a-folder", "  R2R_train.json: R2R_train.json is not a regular file in the dataset "
                 "directory (manifest.json lists it at splits[0])"),
    ("listed-twice", "  manifest.json: splits[1].file 'R2R_train.json' is also that of "
                     "splits[0]"),
])
def test_a_hostile_dataset_is_reported(house, case, line):
    DATASET_CASES[case](house)
    result = _validate(house)
    assert result.exit_code == 1
    assert line.format(bait=house.bait.resolve()) in result.stdout.splitlines()
    assert result.stderr.startswith("Error: ") and result.stderr.endswith(f" in {house.ds}\n")


def test_a_manifest_that_is_a_pipe_does_not_hang(house):
    DATASET_CASES["manifest-fifo"](house)
    result = _validate(house)
    assert result.exit_code == 1
    assert ("  manifest.json: manifest.json is not there - is this a dataset directory "
            "OUT/NAME/VERSION, and did its build finish?") in result.stdout.splitlines()


def test_a_link_out_is_not_read_without_a_manifest_either(house):
    """With no readable manifest, validate looks at the files on disk: not through links."""
    (house.manifest).unlink()
    split = house.split
    split.unlink()
    split.symlink_to(house.bait / "R2R_train.json")
    result = _validate(house)
    assert result.exit_code == 1
    assert "R2R_train.json" not in [line.split(":")[0].strip() for line in
                                    result.stdout.splitlines()]


@pytest.mark.parametrize("scan", ["../../../../bait/house", "house\n"])
def test_a_scan_id_that_is_not_one_is_reported_and_names_no_file(house, scan):
    change_entry(house, lambda e: e.update(scan=scan))
    result = _validate(house)
    assert result.exit_code == 1
    assert (f"  R2R_train.json: entry 0 (path_id 1000000001000): scan: {scan!r} is not a "
            "Matterport3D id - letters, digits, '_' and '-' (1 to 64), as Matterport3D's "
            "17DRP5sb8fy") in result.stdout.splitlines()


def test_an_input_annotation_name_that_leads_out_is_not_looked_for(house):
    m = house.read_manifest()
    m["inputs"]["annotations"][0]["file"] = "../bait/secret.json"
    house.write_manifest(m)
    annotations = house.root / "work"
    with confined(house.root, house.out, *house.folders, annotations), no_hang():
        result = CliRunner().invoke(cli, ["validate", str(house.ds), "--annotations",
                                          str(annotations)])
    assert (result.exit_code, result.stderr) == (0, "")
    assert (f"note: split train: the manifest's input file name '../bait/secret.json' has a "
            f"'..' part, so it was not looked for in {annotations}") in result.stdout.splitlines()
