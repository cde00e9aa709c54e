"""``validate_dataset`` and ``pp-r2r validate``: a clean build passes, and each corruption of it
is named by the right rule."""

from __future__ import annotations

import copy
import hashlib
import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import jsonschema
import orjson
import pytest
from click.testing import CliRunner

import pp_r2r.validate as validate_module
from pp_r2r.build import build_dataset
from pp_r2r.core.ids import episode_id
from pp_r2r.cli import cli
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.errors import ValidationError
from pp_r2r.io.jsonio import dumps_meta
from pp_r2r.validate import RULES, format_json, format_text, validate_dataset

from conftest import HOUSE, HOUSE_EDGES, house_entry, sources, write_json, write_scan

ROOT = Path(__file__).resolve().parent.parent


def load(path: Path):
    return orjson.loads(path.read_bytes())


def rules(report) -> set[str]:
    return {p.rule for p in report.problems}


class Dataset:
    """A freshly built house dataset and the tools to corrupt it."""

    def __init__(self, directory: Path, connectivity: Path, inputs: Path):
        self.dir, self.connectivity, self.inputs = directory, connectivity, inputs

    def validate(self, **kw):
        kw.setdefault("connectivity", self.connectivity)
        return validate_dataset(self.dir, **kw)

    def manifest(self) -> dict:
        return load(self.dir / "manifest.json")

    def write_manifest(self, m: dict) -> None:
        (self.dir / "manifest.json").write_bytes(dumps_meta(m))

    def edit(self, rel: str, change, reseal: bool = True) -> None:
        """Apply ``change`` to the JSON array in ``rel``; with ``reseal``, fix the manifest's
        size and SHA-256 of it, so that only the semantic rules can see the change."""
        data = load(self.dir / rel)
        change(data)
        raw = orjson.dumps(data) + b"\n"
        (self.dir / rel).write_bytes(raw)
        if reseal:
            m = self.manifest()
            for s in m["splits"]:
                for rec in (s, s["deletable_edges"]):
                    if rec["file"] == rel:
                        rec["num_bytes"], rec["sha256"] = len(raw), hashlib.sha256(raw).hexdigest()
            self.write_manifest(m)

    def edit_entry(self, index: int, change, rel: str = "R2R_train.json") -> None:
        def apply(entries):
            change(entries[index])

        self.edit(rel, apply)


def make_dataset(house_inputs, tmp_path, radius="none") -> Dataset:
    conn, files = house_inputs
    result = build_dataset(conn, sources(files), tmp_path / "out", radius=radius)
    return Dataset(result.directory, conn, tmp_path)


@pytest.fixture
def ds(house_inputs, tmp_path) -> Dataset:
    return make_dataset(house_inputs, tmp_path)


# --- the clean build -----------------------------------------------------------------------------


def test_clean_build_is_valid(ds):
    report = ds.validate(annotations=ds.inputs)
    assert report.problems == []
    assert report.valid and report.graph_checks
    # 2 split files, 2 tables, the manifest, 2 inputs; 4 + 2 episodes; 3 + 1 input paths
    assert (report.files_checked, report.entries_checked, report.input_paths_checked) == (7, 6, 4)
    assert report.scans_checked == 1 and report.notes == []


def test_clean_build_with_a_radius_is_valid(house_inputs, tmp_path):
    ds = make_dataset(house_inputs, tmp_path, radius=1.5)
    assert len(load(ds.dir / "R2R_train.json")) == 4
    assert ds.validate(annotations=ds.inputs).problems == []
    mean = make_dataset(house_inputs, tmp_path / "mean", radius="mean")
    assert mean.validate().problems == []  # r = 1 m: every step rejected, and rightly so


def test_without_graphs_the_report_says_so(ds):
    report = validate_dataset(ds.dir)
    assert report.valid and not report.graph_checks
    assert report.notes == [
        "graph checks skipped (walks, deleted edge in the graph, distances, shortest detours, "
        "nearest rejoin nodes, Algorithm 1's verdicts) - pass --connectivity DIR, the folder of "
        "{scan}_connectivity.json files, to run them"]


# --- the corruption suite ------------------------------------------------------------------------


def _flip_heading(ds):
    raw = (ds.dir / "R2R_train.json").read_bytes()
    assert raw.count(b'"heading":1.25') == 4
    (ds.dir / "R2R_train.json").write_bytes(raw.replace(b'"heading":1.25', b'"heading":1.26', 1))


def _truncate(ds):
    raw = (ds.dir / "R2R_train.json").read_bytes()
    (ds.dir / "R2R_train.json").write_bytes(raw[: len(raw) // 2])


def _append_newline(ds):
    with open(ds.dir / "R2R_train.json", "ab") as f:
        f.write(b"\n")


def _remove_entry(ds):
    ds.edit("R2R_train.json", lambda es: es.pop(1))


def _duplicate_entry(ds):
    ds.edit("R2R_train.json", lambda es: es.append(copy.deepcopy(es[0])))


def _duplicate_id(ds):
    ds.edit("R2R_train.json", lambda es: es[1].update(path_id=es[0]["path_id"]))


def _through_deleted_edge(ds):
    # episode 0 deletes (a, b) of a-b-c-d; walk along it anyway, consistently recorded
    def change(e):
        e["path"], e["distance"] = ["a", "b", "c", "d"], 3.0
        e["perturbation"].update(detour=["a", "b"], detour_length=1.0, rejoin_index=1,
                                 rejoin_node="b")
    ds.edit_entry(0, change)


def _detour_not_shortest(ds):
    # episode 2 deletes (e, f) of e-f-g: e-a-b-c-g-f (5 m) instead of e-a-b-f (3 m)
    def change(e):
        e["path"], e["distance"] = ["e", "a", "b", "c", "g", "f", "g"], 6.0
        e["perturbation"].update(detour=["e", "a", "b", "c", "g", "f"], detour_length=5.0)
    ds.edit_entry(2, change)


def _wrong_distance(ds):
    ds.edit_entry(0, lambda e: e.update(distance=e["distance"] + 0.5))


def _rejoin_later(ds):
    # episode 0 (a-b-c-d without (a, b)): rejoin at c by a shortest detour (4 m), though b is
    # nearer (3 m); everything else consistent
    def change(e):
        e["path"], e["distance"] = ["a", "e", "f", "g", "c", "d"], 5.0
        e["perturbation"].update(detour=["a", "e", "f", "g", "c"], detour_length=4.0,
                                 rejoin_index=2, rejoin_node="c")
    ds.edit_entry(0, change)


def _rejoin_node_field(ds):
    ds.edit_entry(0, lambda e: e["perturbation"].update(rejoin_node="c"))


def _manifest_count(ds):
    m = ds.manifest()
    m["splits"][0]["num_examples"] += 1
    ds.write_manifest(m)


def _missing_split_file(ds):
    (ds.dir / "R2R_val_seen.json").unlink()


def _missing_table(ds):
    (ds.dir / "deletable_edges" / "R2R_train.json").unlink()


def _missing_manifest(ds):
    (ds.dir / "manifest.json").unlink()


def _schema_violation(ds):
    ds.edit_entry(0, lambda e: e["perturbation"].pop("detour"))


def _edge_not_on_path(ds):
    ds.edit_entry(0, lambda e: e["perturbation"].update(deleted_edge=["c", "g"]))


def _wrong_end(ds):
    def change(e):
        e["path"], e["distance"] = ["a", "e", "f", "b", "c"], 4.0
    ds.edit_entry(0, change)


def _not_a_walk(ds):
    ds.edit_entry(0, lambda e: e["path"].__setitem__(1, "g"))  # a-g is no edge


def _table_verdict(ds):
    # step 2 of a-b-c-d deletes the bridge (c, d): call it deletable
    def change(table):
        table[0]["steps"][2].update(deletable=True, reason=None, new_path_id=episode_id(1, 2))
    ds.edit("deletable_edges/R2R_train.json", change)


def _unknown_original(ds):
    ds.edit_entry(0, lambda e: e.update(original_path_id=99, path_id=episode_id(99, 0)))


def _schema_version(ds):
    m = ds.manifest()
    m["schema_version"] = "9.9.9"
    ds.write_manifest(m)


def _config_edited(ds):
    m = ds.manifest()
    m["config"]["radius"] = "mean"
    ds.write_manifest(m)


def _path_escapes(ds):
    m = ds.manifest()
    m["splits"][0]["file"] = "../R2R_train.json"
    ds.write_manifest(m)


def _format_mismatch(ds):
    m = ds.manifest()
    m["splits"][0]["format"] = "jsonl"
    ds.write_manifest(m)


def _unlisted_scan(ds):
    m = ds.manifest()
    m["inputs"]["connectivity"] = []
    ds.write_manifest(m)


CORRUPTIONS = {
    # name: (corruption, the rules it must be named by - exactly these)
    "flipped_byte": (_flip_heading, {"checksum"}),
    "truncated_file": (_truncate, {"size", "checksum", "unreadable"}),
    "appended_byte": (_append_newline, {"size", "checksum"}),
    "removed_entry": (_remove_entry, {"count", "opa_mismatch"}),
    "duplicated_entry": (_duplicate_entry, {"duplicate_id", "count"}),
    "duplicated_id": (_duplicate_id, {"duplicate_id", "id_scheme", "opa_mismatch"}),
    "path_through_deleted_edge": (_through_deleted_edge, {"uses_deleted_edge"}),
    "detour_not_shortest": (_detour_not_shortest, {"detour_not_shortest"}),
    "wrong_distance": (_wrong_distance, {"distance"}),
    "wrong_rejoin_node": (_rejoin_later, {"rejoin_not_nearest"}),
    "rejoin_node_field": (_rejoin_node_field, {"composition"}),
    "changed_manifest_count": (_manifest_count, {"count"}),
    "missing_split_file": (_missing_split_file, {"missing_file"}),
    "missing_table": (_missing_table, {"missing_file"}),
    "missing_manifest": (_missing_manifest, {"missing_file"}),
    "schema_violation": (_schema_violation, {"schema"}),
    "deleted_edge_not_on_path": (_edge_not_on_path, {"deleted_edge_not_on_path"}),
    "wrong_endpoint": (_wrong_end, {"endpoints", "composition"}),
    "not_a_walk": (_not_a_walk, {"walk", "composition"}),
    "table_verdict": (_table_verdict, {"reachability", "opa_mismatch", "count"}),
    "unknown_original": (_unknown_original, {"unknown_original", "opa_mismatch"}),
    "schema_version": (_schema_version, {"schema_version"}),
    "config_edited": (_config_edited, {"checksum", "manifest"}),
    "path_escapes": (_path_escapes, {"manifest"}),
    "format_mismatch": (_format_mismatch, {"manifest"}),
    "unlisted_scan": (_unlisted_scan, {"unknown_scan"}),
}


@pytest.mark.parametrize("name", sorted(CORRUPTIONS))
def test_corruption_is_named(ds, name):
    corrupt, expected = CORRUPTIONS[name]
    corrupt(ds)
    report = ds.validate()
    assert rules(report) == expected, format_text(report)
    assert all(p.rule in RULES for p in report.problems)
    r = CliRunner().invoke(cli, ["validate", str(ds.dir), "--connectivity", str(ds.connectivity)])
    assert r.exit_code == 1
    n = len(report.problems)
    assert r.stderr == f"Error: {n} problem{'s' * (n != 1)} found in {ds.dir}\n"


def test_suite_covers_many_rules():
    named = set().union(*(rules for _, rules in CORRUPTIONS.values()))
    assert len(CORRUPTIONS) >= 15 and len(named) >= 20


def test_problem_names_file_entry_id_and_field(ds):
    _wrong_distance(ds)
    (p,) = ds.validate().problems
    assert (p.file, p.index, p.id, p.field, p.rule) == (
        "R2R_train.json", 0, episode_id(1, 0), "distance", "distance")
    assert p.describe() == (
        "R2R_train.json: entry 0 (path_id 1000000001000): distance: distance is 5.5, but the "
        "path is 5 m long")


def test_every_problem_is_reported_not_just_the_first(ds):
    _wrong_distance(ds)
    ds.edit_entry(3, lambda e: e.update(distance=0.0))
    _manifest_count(ds)
    report = ds.validate()
    assert [(p.file, p.index, p.rule) for p in report.problems] == [
        ("R2R_train.json", 0, "distance"), ("R2R_train.json", 3, "distance"),
        ("manifest.json", None, "count")]


def test_rejoin_and_detour_details(ds):
    _rejoin_later(ds)
    (p,) = ds.validate().problems
    assert p.detail == ("rejoins at original_path[2] c, but original_path[1] b is nearer to a "
                        "without the edge (3 m, the detour 4 m)")
    assert p.field == "perturbation.rejoin_index"


def test_wrong_graph_is_noticed(ds, tmp_path):
    # the same house without (a, b): the deleted edge of episode 0 is then no edge at all
    conn = tmp_path / "other"
    write_scan(conn, "house", HOUSE, [e for e in HOUSE_EDGES if e != ("a", "b")])
    report = validate_dataset(ds.dir, connectivity=conn)
    assert {"input_checksum", "deleted_edge_not_in_graph", "walk", "reachability"} <= rules(report)
    (p,) = [p for p in report.problems if p.rule == "input_checksum"]
    assert p.file == str(conn / "house_connectivity.json")


def test_missing_scan_file(ds, tmp_path):
    (tmp_path / "empty").mkdir()
    report = validate_dataset(ds.dir, connectivity=tmp_path / "empty")
    assert rules(report) == {"unknown_scan"} and len(report.problems) == 1


def test_annotation_inputs(ds):
    assert ds.validate(annotations=ds.inputs).valid
    train = ds.inputs / "R2R_train.json"
    entries = load(train)
    entries[1]["instructions"][0] = "go left"
    train.write_bytes(orjson.dumps(entries))
    report = ds.validate(annotations=ds.inputs)
    assert rules(report) == {"input_checksum", "input_mismatch"}
    mismatched = [p for p in report.problems if p.rule == "input_mismatch"]
    assert [(p.index, p.detail) for p in mismatched] == [
        (2, "field 'instructions' is not the input entry's"),
        (3, "field 'instructions' is not the input entry's")]


def test_annotation_input_not_there_is_a_note(ds, tmp_path):
    (tmp_path / "none").mkdir()
    report = ds.validate(annotations=tmp_path / "none")
    assert report.valid
    assert report.notes[0] == (f"split train: R2R_train.json is not in {tmp_path / 'none'}, so "
                               "it was not checked against its input")


def test_radius_rule(house_inputs, tmp_path):
    ds = make_dataset(house_inputs, tmp_path, radius=1.5)
    m = ds.manifest()  # claim a tighter r: sqrt(2) m alternatives no longer pass
    m["config"]["radius"] = 1.2
    m["config_sha256"] = hashlib.sha256(dumps_meta(m["config"])).hexdigest()
    m["radius_per_scan"] = {"house": 1.2}
    ds.write_manifest(m)
    report = ds.validate()
    assert rules(report) == {"radius"} and len(report.problems) == 6  # every episode
    assert report.problems[0].detail == (
        "perturbation.radius is 1.5, but the manifest's r for scan house is 1.2; no other "
        "neighbour of a lies within r = 1.2 m of b (the nearest: 1.414214 m)")


def test_nearest_alternative_is_recomputed(house_inputs, tmp_path):
    ds = make_dataset(house_inputs, tmp_path, radius=1.5)
    ds.edit_entry(0, lambda e: e["perturbation"].update(nearest_alternative=1.0))
    report = ds.validate()
    assert rules(report) == {"radius"}
    assert validate_dataset(ds.dir).valid  # without the graph, 1.0 < r is all one can see


def test_mean_radius_per_scan_is_recomputed(house_inputs, tmp_path):
    ds = make_dataset(house_inputs, tmp_path, radius="mean")
    m = ds.manifest()
    m["radius_per_scan"]["house"] = 1.1
    ds.write_manifest(m)
    report = ds.validate()
    assert rules(report) == {"radius"}
    assert report.problems[0].detail == (
        "radius_per_scan gives r = 1.1 m for scan house, but the mean edge length of its graph "
        "is 1 m")


def test_extra_file_is_a_note(ds):
    (ds.dir / "README.txt").write_text("hello")
    report = ds.validate()
    assert report.valid and report.notes == ["not listed in manifest.json: README.txt"]


def test_raise_if_invalid(ds):
    ds.validate().raise_if_invalid()
    _wrong_distance(ds)
    with pytest.raises(ValidationError, match=r"^1 problem found in "):
        ds.validate().raise_if_invalid()


# --- stats.json ----------------------------------------------------------------------------------


@pytest.fixture
def stats_schema(tmp_path, monkeypatch):
    """An installation whose stats schema asks for a schema_version and a source."""
    d = tmp_path / "schemas"
    d.mkdir()
    for name in ("entry", "manifest", "deletable_edges"):
        shutil.copy(ROOT / "schemas" / f"{name}.schema.json", d)
    (d / "stats.schema.json").write_bytes(orjson.dumps({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://example.org/stats.schema.json",
        "type": "object", "required": ["schema_version", "source"],
        "properties": {"schema_version": {"type": "string"}},
    }))
    monkeypatch.setattr(validate_module, "schema_dir", lambda: d)
    validate_module._schemas.cache_clear()
    validate_module._validator.cache_clear()
    yield d
    validate_module._schemas.cache_clear()
    validate_module._validator.cache_clear()


def test_stats_json_is_checked(ds, stats_schema):
    sha = hashlib.sha256((ds.dir / "manifest.json").read_bytes()).hexdigest()
    stats = {"schema_version": "1.0.0", "source": {"manifest_sha256": sha}}
    (ds.dir / "stats.json").write_bytes(orjson.dumps(stats))
    assert ds.validate().valid
    (ds.dir / "stats.json").write_bytes(orjson.dumps({"schema_version": 1, "source": {
        "manifest_sha256": "0" * 64}}))
    report = ds.validate()
    assert [(p.file, p.rule, p.field) for p in report.problems] == [
        ("stats.json", "schema", "schema_version"),
        ("stats.json", "checksum", "source.manifest_sha256")]


def test_stats_json_without_a_stats_schema_is_a_note(ds, stats_schema):
    (stats_schema / "stats.schema.json").unlink()
    validate_module._schemas.cache_clear()
    validate_module._validator.cache_clear()
    (ds.dir / "stats.json").write_text("{}")
    report = ds.validate()
    assert report.valid
    assert report.notes == ["stats.json not checked: this pp_r2r has no stats schema"]


# --- the schemas ---------------------------------------------------------------------------------


def _mutations(instance, path=()):
    """Variants of ``instance`` with one value replaced by a wrong one, or one key removed."""
    wrong = (None, "", -1, 2.5, True, [], {"x": 1}, ["x", 3])
    if isinstance(instance, dict):
        for key, value in instance.items():
            removed = dict(instance)
            del removed[key]
            yield removed
            for variant in _mutations(value, path + (key,)):
                yield {**instance, key: variant}
    elif isinstance(instance, list):
        for k, value in enumerate(instance[:3]):
            for variant in _mutations(value, path + (k,)):
                yield instance[:k] + [variant] + instance[k + 1:]
    for w in wrong:
        if w != instance or type(w) is not type(instance):
            yield w


def _errors(validator, instance):
    return sorted((e.json_path, e.message) for e in validator.iter_errors(instance))


@pytest.mark.parametrize("name", ["entry", "deletable_edges", "manifest"])
def test_fast_validator_agrees_with_jsonschema(ds, name):
    """The inlined, fast-path validator reports exactly what plain jsonschema reports."""
    instance = {"entry": lambda: load(ds.dir / "R2R_train.json")[0],
                "deletable_edges": lambda: load(ds.dir / "deletable_edges" / "R2R_train.json")[:2],
                "manifest": ds.manifest}[name]()
    schema = load(ROOT / "schemas" / f"{name}.schema.json")
    plain = jsonschema.Draft202012Validator(
        schema, format_checker=jsonschema.Draft202012Validator.FORMAT_CHECKER)
    fast = validate_module._validator(name)
    assert fast.__class__ is validate_module._FastValidator
    variants = list(_mutations(instance))
    assert len(variants) > 100
    disagree = [v for v in variants if _errors(fast, v) != _errors(plain, v)]
    assert disagree == []
    assert sum(bool(_errors(plain, v)) for v in variants) > len(variants) // 2


def test_schemas_are_draft_2020_12_with_ids():
    for path in sorted((ROOT / "schemas").glob("*.schema.json")):
        schema = load(path)
        jsonschema.Draft202012Validator.check_schema(schema)
        assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
        assert schema["$id"].endswith(f"/{schema['schema_version']}/{path.name}")


def test_manifest_names_the_installed_schemas(ds):
    m = ds.manifest()
    assert m["schema"] == load(ROOT / "schemas" / "manifest.schema.json")["$id"]
    assert m["entry_schema"] == load(ROOT / "schemas" / "entry.schema.json")["$id"]


# --- the CLI -------------------------------------------------------------------------------------


def invoke(*args):
    return CliRunner().invoke(cli, ["validate", *map(str, args)])


def test_cli_clean(ds):
    r = invoke(ds.dir, "--connectivity", ds.connectivity, "--annotations", ds.inputs)
    assert r.exit_code == 0, r.output
    assert r.stdout == (f"{ds.dir}: valid - checked 7 files, 6 episodes, 4 input paths; graph "
                        "checks on 1 scan\n")
    assert r.stderr == ""


def test_cli_text_report(ds):
    _wrong_distance(ds)
    _flip_heading(ds)
    r = invoke(ds.dir)
    assert r.exit_code == 1
    lines = r.stdout.splitlines()
    assert lines[0].startswith("R2R_train.json: checksum: SHA-256 is ")
    assert lines[1].startswith("note: graph checks skipped")
    assert lines[2] == (f"{ds.dir}: 1 problem (checksum 1) - checked 5 files, 6 episodes, 4 "
                        "input paths; graph checks skipped")
    assert r.stderr == f"Error: 1 problem found in {ds.dir}\n"


def test_cli_json_report(ds):
    _wrong_distance(ds)
    _manifest_count(ds)
    r = invoke(ds.dir, "--connectivity", ds.connectivity, "--format", "json")
    assert r.exit_code == 1
    report = orjson.loads(r.stdout)
    assert report["valid"] is False and report["num_problems"] == 2
    assert report["rules"] == {"count": 1, "distance": 1}
    assert report["problems"][0] == {
        "file": "R2R_train.json", "index": 0, "id": 1000000001000, "id_field": "path_id",
        "field": "distance", "rule": "distance",
        "detail": "distance is 5.5, but the path is 5 m long"}
    assert report["problems"][1]["field"] == "splits[0].num_examples"
    assert report["checked"] == {"files": 5, "episodes": 6, "input_paths": 4,
                                 "graph_checks": True, "scans": 1}
    assert r.stderr == f"Error: 2 problems found in {ds.dir}\n"
    assert format_json(ds.validate(connectivity=ds.connectivity)) == r.stdout


def test_cli_usage_errors(ds, tmp_path):
    r = invoke(tmp_path / "nope")
    assert r.exit_code == 2 and "does not exist" in r.stderr
    r = invoke(ds.dir, "--format", "xml")
    assert r.exit_code == 2 and "Invalid value for '--format'" in r.stderr
    r = invoke(ds.dir, "--connectivity", tmp_path / "nope")
    assert r.exit_code == 2
    r = CliRunner().invoke(cli, ["validate"])
    assert r.exit_code == 2 and "Missing argument 'DATASET_DIR'" in r.stderr


def test_cli_help():
    r = CliRunner().invoke(cli, ["validate", "--help"])
    assert r.exit_code == 0 and "pp-r2r validate out/pp_r2r/1.0.0 --connectivity" in r.stdout


def test_every_rule_is_documented():
    readme = (ROOT / "README.md").read_text()
    doc = validate_module.__doc__
    assert "Rules" in doc
    missing = [rule for rule in RULES if f"`{rule}`" not in readme]
    assert missing == []


# --- the installed wheel -------------------------------------------------------------------------


def test_installed_wheel_validates_with_its_own_schemas(ds, tmp_path):
    """Build the wheel, install it in a fresh virtual environment, validate from outside the
    checkout: the schemas must come from the installed package."""
    dist = tmp_path / "dist"
    build = subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(ROOT)],
        capture_output=True, text=True, timeout=300,
    )
    if build.returncode != 0:
        offline = any(s in build.stdout + build.stderr for s in (
            "No matching distribution", "Could not find a version", "Failed to establish",
            "Temporary failure in name resolution", "Network is unreachable"))
        if offline and not os.environ.get("CI"):
            pytest.skip("cannot build a wheel offline (hatchling not available): "
                        + build.stderr.strip().splitlines()[-1])
        pytest.fail(f"python -m build failed:\n{build.stdout}\n{build.stderr}")
    (wheel,) = dist.glob("pp_r2r-*.whl")

    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    # the dependencies come from this interpreter's site-packages, added after the venv's own
    # (a .pth line adds the folder but runs none of its .pth files: no editable checkout)
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], capture_output=True, text=True, check=True).stdout
    deps = [p for p in sys.path if p.endswith("site-packages") and Path(p).is_dir()]
    (Path(site.strip()) / "_deps.pth").write_text("\n".join(deps) + "\n")
    subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--no-index", "--quiet",
                    str(wheel)], check=True, capture_output=True, timeout=300)

    outside = tmp_path / "elsewhere"
    outside.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    where = subprocess.run(
        [str(python), "-c", "import pp_r2r, pp_r2r.io.schemas as s; print(pp_r2r.__file__); "
         "print(s.schema_dir())"], cwd=outside, env=env, capture_output=True, text=True,
        check=True).stdout.split()
    assert all(Path(p).is_relative_to(env_dir) for p in where), where
    assert (Path(where[1]) / "entry.schema.json").is_file()

    run = subprocess.run(
        [str(python), "-m", "pp_r2r", "validate", str(ds.dir), "--connectivity",
         str(ds.connectivity), "--format", "json"],
        cwd=outside, env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    assert orjson.loads(run.stdout)["valid"] is True
    _wrong_distance(ds)
    run = subprocess.run([str(python), "-m", "pp_r2r", "validate", str(ds.dir), "--connectivity",
                          str(ds.connectivity)], cwd=outside, env=env, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 1
    assert run.stderr == f"Error: 1 problem found in {ds.dir}\n"


# --- the real data -------------------------------------------------------------------------------


@pytest.mark.realdata
@pytest.mark.parametrize("radius", ["none", "mean"])
def test_real_builds_validate_clean(real_data, tmp_path, radius):
    files = [parse_annotation_arg(str(real_data / "R2R" / f"R2R_{s}.json"))
             for s in ("train", "val_seen", "val_unseen", "test")]
    result = build_dataset(real_data / "connectivity", files, tmp_path, radius=radius)
    report = validate_dataset(
        result.directory, connectivity=real_data / "connectivity",
        annotations=real_data / "R2R" if radius == "none" else None)
    assert report.problems[:5] == []
    assert report.scans_checked == 90 and report.input_paths_checked == 4675 + 340 + 783 + 1391
    episodes = sum(s["num_examples"] for s in result.manifest["splits"])
    assert report.entries_checked == episodes == (22981 if radius == "none" else 16723)


@pytest.mark.parametrize("k", [1, 2])
def test_walk_along_an_edge_twice_validates_clean(tmp_path, k):
    """a-b-f-b-c: step 2 (f, b) is edge_walked_before; a table that says otherwise is caught."""
    write_scan(tmp_path / "conn", "house", HOUSE, HOUSE_EDGES)
    f = write_json(tmp_path / "R2R_train.json", [house_entry(1, ["a", "b", "f", "b", "c"])])
    r = build_dataset(tmp_path / "conn", [parse_annotation_arg(str(f))], tmp_path / "out",
                      radius="none", deletions=k)
    report = validate_dataset(r.directory, connectivity=tmp_path / "conn")
    assert report.valid, format_text(report)
    table = r.directory / "deletable_edges" / "R2R_train.json"
    records = orjson.loads(table.read_bytes())
    assert records[0]["steps"][2]["reason"] == "edge_walked_before"
    records[0]["steps"][1]["reason"] = "edge_walked_before"  # step 1 is the edge's first walk
    records[0]["steps"][1]["deletable"] = False
    table.write_bytes(orjson.dumps(records))
    report = validate_dataset(r.directory, connectivity=tmp_path / "conn")
    assert any(p.rule == "table" and "first at step 1" in p.detail for p in report.problems)


def test_cli_finds_the_demo_connectivity(tmp_path):
    """The demo dataset's connectivity folder is found by its checksums, as eval does."""
    built = CliRunner().invoke(cli, ["build", "-q", "--out", str(tmp_path)])
    assert built.exit_code == 0, built.output
    r = invoke(built.stdout.strip())
    assert r.exit_code == 0, r.output
    assert r.stdout.endswith("; graph checks on 3 scans\n")  # the demo's three scans
