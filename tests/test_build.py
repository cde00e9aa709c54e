"""``build_dataset`` and ``pp-r2r build`` on hand-drawn scans and the demo sample."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time

import jsonschema
import orjson
import pytest
from click.testing import CliRunner

from pp_r2r.builder import build_dataset
from pp_r2r.core.ids import ID_OFFSET, episode_id
from pp_r2r.core.radius import parse_radius
from pp_r2r.cli import cli
from pp_r2r.io.demo import DEMO_DIR, generate_demo
from pp_r2r.io.annotations import AnnotationFile, parse_annotation_arg, split_name
from pp_r2r.errors import OutputError
from pp_r2r.io.schemas import load_schema

from conftest import HOUSE, HOUSE_EDGES, house_entry, sources, write_json, write_scan


def load(path):
    return orjson.loads(path.read_bytes())


def tree_bytes(root):
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def house_build(house_inputs, tmp_path):
    conn, files = house_inputs
    return build_dataset(conn, sources(files), tmp_path / "out", radius="none")


def test_house_counts_and_entries(house_build):
    d = house_build.directory
    assert d.name == "1.0.0" and d.parent.name == "pp_r2r"
    assert sorted(p.name for p in d.iterdir()) == [
        "R2R_train.json", "R2R_val_seen.json", "deletable_edges", "manifest.json"]
    train = load(d / "R2R_train.json")
    # path 1 a-b-c-d: steps 0, 1; path 2 e-f-g: steps 0, 1; path 3 d-t: a bridge
    assert [e["path_id"] for e in train] == [episode_id(1, 0), episode_id(1, 1),
                                             episode_id(2, 0), episode_id(2, 1)]
    assert [e["path"] for e in train] == [
        ["a", "e", "f", "b", "c", "d"], ["a", "b", "f", "g", "c", "d"],
        ["e", "a", "b", "f", "g"], ["e", "f", "b", "c", "g"]]
    assert [e["distance"] for e in train] == [5.0, 5.0, 4.0, 4.0]
    first = train[0]
    assert first["perturbation"] == {
        "step": 0, "deleted_edge": ["a", "b"], "rejoin_index": 1, "rejoin_node": "b",
        "detour": ["a", "e", "f", "b"], "detour_length": 3.0, "radius": None,
        "nearest_alternative": pytest.approx(2**0.5), "policy": "rejoin"}
    assert (first["original_path_id"], first["original_path"], first["original_distance"]) == (
        1, ["a", "b", "c", "d"], 3.0)
    val = load(d / "R2R_val_seen.json")
    assert [e["path"] for e in val] == [["f", "g", "c"], ["f", "b", "f", "g", "c"]]
    m = house_build.manifest
    by_name = {s["name"]: s for s in m["splits"]}
    assert by_name["train"]["num_input_paths"] == 3
    assert by_name["train"]["num_perturbable_paths"] == 2
    assert by_name["train"]["num_examples"] == 4
    assert by_name["train"]["num_instructions"] == 12
    assert by_name["train"]["paths_skipped"] == {"no_deletable_step": 1}
    assert by_name["train"]["steps_rejected"] == {"goal_unreachable": 2}
    assert by_name["val_seen"]["num_examples"] == 2


def test_every_input_field_is_kept(house_build):
    train = load(house_build.directory / "R2R_train.json")
    entry = next(e for e in train if e["original_path_id"] == 2)
    assert entry["extra_field"] == {"kept": [1, 2]}
    assert entry["instructions"] == ["go", "walk", "move"]
    assert entry["heading"] == 1.25 and entry["scan"] == "house"
    # input key order first, the added fields after
    assert list(entry)[:7] == ["distance", "scan", "path_id", "path", "heading", "instructions",
                               "extra_field"]


def test_ids_unique_and_disjoint(house_build):
    d = house_build.directory
    new = [e["path_id"] for f in ("R2R_train.json", "R2R_val_seen.json") for e in load(d / f)]
    assert len(set(new)) == len(new)
    assert all(isinstance(i, int) and i >= ID_OFFSET for i in new)
    assert set(new).isdisjoint({1, 2, 3, 7})


def test_deletable_edge_table(house_build):
    table = load(house_build.directory / "deletable_edges" / "R2R_train.json")
    assert [r["path_id"] for r in table] == [1, 2, 3]
    assert [(s["step"], s["deletable"], s["reason"]) for s in table[0]["steps"]] == [
        (0, True, None), (1, True, None), (2, False, "goal_unreachable")]
    assert table[0]["steps"][1]["new_path_id"] == episode_id(1, 1)
    jsonschema.validate(table, load_schema("deletable_edges"))


def test_outputs_match_schemas_and_manifest(house_build):
    d = house_build.directory
    manifest = load(d / "manifest.json")
    jsonschema.validate(manifest, load_schema("manifest"))
    entry_schema = load_schema("entry")
    for s in manifest["splits"]:
        data = (d / s["file"]).read_bytes()
        assert (len(data), hashlib.sha256(data).hexdigest()) == (s["num_bytes"], s["sha256"])
        entries = orjson.loads(data)
        assert len(entries) == s["num_examples"]
        for e in entries:
            jsonschema.validate(e, entry_schema)
        opa = (d / s["deletable_edges"]["file"]).read_bytes()
        assert hashlib.sha256(opa).hexdigest() == s["deletable_edges"]["sha256"]
    assert manifest["config"]["radius"] == "none"
    assert manifest["radius_per_scan"] is None
    assert [f["file"] for f in manifest["inputs"]["connectivity"]] == ["house_connectivity.json"]
    assert "created" not in manifest


def test_radius_in_metres_and_mean(house_inputs, tmp_path):
    conn, files = house_inputs
    # mean edge length is 1 m: no other neighbour is within 1 m of the next viewpoint
    mean = build_dataset(conn, sources(files), tmp_path / "a", radius="mean")
    assert mean.manifest["radius_per_scan"] == {"house": 1.0}
    assert sum(s["num_examples"] for s in mean.manifest["splits"]) == 0
    assert mean.manifest["splits"][0]["steps_rejected"] == {"goal_unreachable": 2,
                                                             "outside_radius": 4}
    wide = build_dataset(conn, sources(files), tmp_path / "b", radius=1.5)
    train = load(wide.directory / "R2R_train.json")
    assert len(train) == 4 and {e["perturbation"]["radius"] for e in train} == {1.5}


def test_rebuild_is_byte_identical(house_inputs, tmp_path):
    conn, files = house_inputs
    a = build_dataset(conn, sources(files), tmp_path / "a", radius="mean")
    b = build_dataset(conn, sources(files), tmp_path / "b", radius="mean")
    assert tree_bytes(a.directory) == tree_bytes(b.directory)


def test_source_date_epoch(house_inputs, tmp_path, monkeypatch):
    conn, files = house_inputs
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    r = build_dataset(conn, sources(files), tmp_path, radius="none")
    assert r.manifest["created"] == "2023-11-14T22:13:20Z"


def test_existing_output_needs_force(house_inputs, tmp_path):
    conn, files = house_inputs
    first = build_dataset(conn, sources(files), tmp_path, radius="none")
    (first.directory / "stale").write_text("x")
    with pytest.raises(OutputError, match="already exists - pass --force"):
        build_dataset(conn, sources(files), tmp_path, radius="none")
    again = build_dataset(conn, sources(files), tmp_path, radius="none", force=True)
    assert not (again.directory / "stale").exists()
    assert [p.name for p in again.directory.parent.iterdir()] == ["1.0.0"]  # nothing left over


def test_split_names():
    assert split_name("R2R_train.json") == "train"
    assert split_name("R2R_val_seen_enc.json") == "val_seen"
    assert split_name("custom.json") == "custom"
    assert parse_annotation_arg("mine=x/R2R_train.json") == AnnotationFile(
        "mine", __import__("pathlib").Path("x/R2R_train.json"))


def test_parse_radius():
    assert parse_radius("none") == "none" and parse_radius("2") == 2.0
    for bad in ("-1", "0", "inf", "nan", "big"):
        with pytest.raises(ValueError):
            parse_radius(bad)


def test_episode_id_bounds():
    assert episode_id(0, 0) == ID_OFFSET
    with pytest.raises(ValueError):
        episode_id(-1, 0)
    with pytest.raises(ValueError):
        episode_id(1, 1000)


# --- the CLI ---------------------------------------------------------------------------------


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_cli_build(house_inputs, tmp_path):
    conn, files = house_inputs
    out = tmp_path / "out"
    r = invoke("build", "--connectivity", conn, *files, "--radius", "none", "--out", out,
               "--name", "house", "--version", "2.1.0")
    assert r.exit_code == 0, r.output
    assert r.stdout == f"{out / 'house' / '2.1.0'}\n"
    assert "train: 2 of 3 paths perturbable, 4 episodes (skipped: no_deletable_step 1)" in r.stderr
    again = invoke("build", "--connectivity", conn, *files, "--out", out, "--name", "house",
                   "--version", "2.1.0")
    assert again.exit_code == 1
    assert again.stderr == f"Error: {out / 'house' / '2.1.0'} already exists - pass --force to replace it\n"


def test_cli_builds_the_demo_with_no_inputs(tmp_path):
    r = invoke("build", "--out", tmp_path)
    assert r.exit_code == 0, r.output
    assert r.stderr.startswith("No inputs given: building the bundled demo sample.\n")
    assert "test: 0 of 3 paths perturbable, 0 episodes (skipped: single_viewpoint 3)" in r.stderr
    manifest = load(tmp_path / "pp_r2r_demo" / "1.0.0" / "manifest.json")
    assert manifest["name"] == "pp_r2r_demo"
    assert {s["name"] for s in manifest["splits"]} == {"train", "val_seen", "test"}
    assert sum(s["num_examples"] for s in manifest["splits"]) > 0


@pytest.mark.parametrize(
    "args, message",
    [
        (["--radius", "wide"], "Invalid value for '--radius'"),
        (["--version", "1.0"], "Invalid value for '--version'"),
        (["--workers", "0"], "Invalid value for '--workers': '0' is not auto or a whole number of "
                             "at least 1"),
        (["R2R_x.json"], "Missing option '--connectivity'"),
    ],
)
def test_cli_usage_errors(args, message, tmp_path):
    r = invoke("build", "--out", tmp_path, *args)
    assert r.exit_code == 2
    assert message in r.stderr
    assert not any(tmp_path.iterdir())


def _bad_inputs(tmp_path, name):
    """A connectivity folder and one annotation file broken in the way ``name`` says."""
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES, excluded={"t"})
    f = tmp_path / "R2R_train.json"
    good = [house_entry(1, ["a", "b", "c"])]
    if name == "truncated":
        f.write_bytes(orjson.dumps(good)[:-5])
    elif name == "top_level":
        write_json(f, {"path_id": 1})
    elif name == "missing_scan":
        write_json(f, good + [{"path_id": 2, "path": ["a", "b"]}])
    elif name == "missing_path":
        write_json(f, good + [{"path_id": 2, "scan": "house"}])
    elif name == "unknown_viewpoint":
        write_json(f, good + [house_entry(2, ["a", "nowhere"])])
    elif name == "excluded_viewpoint":
        write_json(f, good + [house_entry(2, ["c", "d", "t"])])
    elif name == "missing_scan_file":
        write_json(f, good + [dict(house_entry(2, ["a", "b"]), scan="elsewhere")])
    elif name == "duplicate_path_id":
        write_json(f, good + [house_entry(1, ["e", "f"])])
    elif name == "not_neighbours":
        write_json(f, good + [house_entry(2, ["a", "b", "g"])])
    elif name == "mixed_id_kinds":
        write_json(f, good + [house_entry("2", ["e", "f"])])
    elif name == "bool_path_id":
        write_json(f, [dict(good[0], path_id=True)])
    return conn, f


BAD = {
    "truncated": "R2R_train.json: not valid JSON",
    "top_level": "R2R_train.json: top level is a dict, expected an array of entries",
    "missing_scan": "R2R_train.json: entry 1 (path_id 2): field 'scan' is missing or not a string",
    "missing_path": "R2R_train.json: entry 1 (path_id 2): field 'path' is missing or not a non-empty list",
    "unknown_viewpoint": "R2R_train.json: entry 1 (path_id 2): field 'path[1]': nowhere is not a viewpoint of scan house",
    "excluded_viewpoint": "R2R_train.json: entry 1 (path_id 2): field 'path[2]': t is an excluded viewpoint of scan house",
    "missing_scan_file": "scan elsewhere: ",
    "duplicate_path_id": "R2R_train.json: entry 1 (path_id 1): field 'path_id' repeats the path_id of entry 0 with a different path",
    "not_neighbours": "R2R_train.json: entry 1 (path_id 2): field 'path[2]': g is not a navigable neighbour of b in scan house",
    "mixed_id_kinds": "R2R_train.json: entry 1 (path_id 2): field 'path_id' is a str, but earlier ids are ints",
    "bool_path_id": "R2R_train.json: entry 0 (path_id True): field 'path_id' is missing or not an integer or string id",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_cli_bad_input(name, tmp_path):
    conn, f = _bad_inputs(tmp_path, name)
    out = tmp_path / "out"
    r = invoke("build", "--connectivity", conn, f, "--out", out)
    assert r.exit_code == 1
    assert r.stderr.startswith("Error: ") and r.stderr.count("\n") == 1
    assert BAD[name] in r.stderr
    assert not out.exists()


@pytest.mark.slow  # a process started and killed: make test-fast leaves it out
def test_killed_build_leaves_no_dataset(tmp_path):
    """SIGKILL in the middle of a build: the target never exists, only a hidden .incomplete."""
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    big = [house_entry(i, ["a", "b", "c", "d"]) for i in range(60000)]
    f = write_json(tmp_path / "R2R_train.json", big)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "pp_r2r", "build", "--connectivity", str(conn), str(f), "--out",
         str(out), "--radius", "none", "-q"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not any(out.glob("pp_r2r/.1.0.0.*.incomplete")):
        if proc.poll() is not None:
            pytest.fail("the build finished before it could be killed")
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "pp_r2r" / "1.0.0").exists()


def test_demo_files_are_generated():
    """pp_r2r/demo_data is exactly what generate_demo() writes (python -m pp_r2r.io.demo)."""
    assert tree_bytes(DEMO_DIR) == generate_demo()
