"""``pp-r2r validate``: the exit status and the error line, the report for a person (grouped by
rule, ``--limit``) and for a program (JSON), usage errors, and the installed wheel."""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import orjson
import pytest
from click.testing import CliRunner

import pp_r2r.validate as validate_module
from pp_r2r.cli import cli
from pp_r2r.core.ids import episode_id
from pp_r2r.validate import RULES, format_json, rules_table

from test_validate import _flip_heading, _manifest_count, _wrong_distance, ds  # noqa: F401

ROOT = Path(__file__).resolve().parent.parent


def invoke(*args):
    return CliRunner().invoke(cli, ["validate", *map(str, args)])


def _hide_graphs(ds):
    """Move the connectivity folder the build read (and recorded in the manifest) away, as a
    user who moved it would: the graph checks are then left out without --connectivity."""
    ds.connectivity.rename(ds.connectivity.with_name("moved"))


def test_cli_finds_the_graphs_the_build_read(ds):
    r = invoke(ds.dir)
    assert r.exit_code == 0, r.output
    assert r.stdout == (f"{ds.dir}: valid - checked 5 files, 6 episodes, 4 input paths; graph "
                        "checks on 1 scan\n")


def test_cli_clean(ds):
    r = invoke(ds.dir, "--connectivity", ds.connectivity, "--annotations", ds.inputs)
    assert r.exit_code == 0, r.output
    assert r.stdout == (f"{ds.dir}: valid - checked 7 files, 6 episodes, 4 input paths; graph "
                        "checks on 1 scan\n")
    assert r.stderr == ""


def test_cli_text_report(ds):
    _hide_graphs(ds)
    _wrong_distance(ds)
    _flip_heading(ds)
    r = invoke(ds.dir)
    assert r.exit_code == 1
    lines = r.stdout.splitlines()
    assert lines[0] == f"checksum: 1 problem - {RULES['checksum']}"
    assert lines[1].startswith("  R2R_train.json: SHA-256 is ")
    assert lines[2].startswith("note: graph checks skipped")
    assert lines[3] == (f"{ds.dir}: 1 problem (checksum 1) - checked 5 files, 6 episodes, 4 "
                        "input paths; graph checks skipped")
    assert r.stderr == f"Error: 1 problem found in {ds.dir}\n"


def _three_distances(ds):
    for i, extra in ((0, 0.5), (1, 0.25), (3, 1.0)):
        ds.edit_entry(i, lambda e, extra=extra: e.update(distance=e["distance"] + extra))


def test_cli_groups_problems_by_rule(ds):
    """Grouped by rule in the order of RULES, each group headed by its count and meaning."""
    _three_distances(ds)
    _manifest_count(ds)
    r = invoke(ds.dir, "--connectivity", ds.connectivity)
    assert r.exit_code == 1
    pid = [episode_id(1, 0), episode_id(1, 1), episode_id(2, 1)]
    assert r.stdout == (
        f"count: 1 problem - {RULES['count']}\n"
        "  manifest.json: splits[0].num_examples is 5, but R2R_train.json has 4\n"
        f"distance: 3 problems - {RULES['distance']}\n"
        f"  R2R_train.json: entry 0 (path_id {pid[0]}): distance is 5.5, but the path is 5 m "
        "long\n"
        f"  R2R_train.json: entry 1 (path_id {pid[1]}): distance is 5.25, but the path is 5 m "
        "long\n"
        f"  R2R_train.json: entry 3 (path_id {pid[2]}): distance is 5, but the path is 4 m long\n"
        f"{ds.dir}: 4 problems (count 1, distance 3) - checked 5 files, 6 episodes, 4 input "
        "paths; graph checks on 1 scan\n")


def test_cli_limit_shows_n_per_rule_and_every_count(ds):
    _three_distances(ds)
    _manifest_count(ds)
    r = invoke(ds.dir, "--connectivity", ds.connectivity, "--limit", "1")
    assert r.exit_code == 1
    lines = r.stdout.splitlines()
    assert lines[2:5] == [
        f"distance: 3 problems - {RULES['distance']}",
        f"  R2R_train.json: entry 0 (path_id {episode_id(1, 0)}): distance is 5.5, but the path "
        "is 5 m long",
        "  ... 2 more distance problems not shown (--limit 1; --format json lists them all)"]
    assert lines[-1].startswith(f"{ds.dir}: 4 problems (count 1, distance 3) - ")
    assert r.stderr == f"Error: 4 problems found in {ds.dir}\n"
    r = invoke(ds.dir, "--connectivity", ds.connectivity, "--limit", "0")
    assert [x for x in r.stdout.splitlines() if x.startswith("  ")] == [
        "  ... 1 more count problem not shown (--limit 0; --format json lists them all)",
        "  ... 3 more distance problems not shown (--limit 0; --format json lists them all)"]
    # JSON stays complete whatever the limit
    r = invoke(ds.dir, "--connectivity", ds.connectivity, "--limit", "1", "--format", "json")
    report = orjson.loads(r.stdout)
    assert report["num_problems"] == len(report["problems"]) == 4
    assert report["rules"] == {"count": 1, "distance": 3}


def test_cli_limit_must_be_a_count(ds):
    r = invoke(ds.dir, "--limit", "-1")
    assert r.exit_code == 2 and "Invalid value for '--limit'" in r.stderr


def test_a_valid_report_is_notes_and_one_line(ds):
    _hide_graphs(ds)
    r = invoke(ds.dir)
    assert r.exit_code == 0
    assert r.stdout.splitlines() == [
        r.stdout.splitlines()[0],
        f"{ds.dir}: valid - checked 5 files, 6 episodes, 4 input paths; graph checks skipped"]
    assert r.stdout.startswith("note: graph checks skipped")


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


def test_cli_usage_errors(ds):
    r = invoke(ds.dir, "--format", "xml")
    assert r.exit_code == 2 and "Invalid value for '--format'" in r.stderr
    r = CliRunner().invoke(cli, ["validate"])
    assert r.exit_code == 2 and "Missing argument 'DATASET_DIR'" in r.stderr


def test_cli_missing_inputs_are_exit_1(ds, tmp_path):
    """A missing dataset, connectivity or annotation folder is the library's InputError
    (exit 1), as in every command."""
    r = invoke(tmp_path / "nope")
    assert (r.exit_code, r.stderr) == (1, f"Error: {tmp_path / 'nope'}: dataset directory not "
                                          "found - pass the OUT/NAME/VERSION folder that "
                                          "pp-r2r build wrote\n")
    r = invoke(ds.dir, "--connectivity", tmp_path / "nope")
    assert (r.exit_code, r.stderr) == (1, f"Error: connectivity folder {tmp_path / 'nope'} "
                                          "does not exist or is not a folder - pass "
                                          "--connectivity with the Matterport3D connectivity "
                                          "folder\n")
    r = invoke(ds.dir, "--annotations", tmp_path / "nope")
    assert (r.exit_code, r.stderr) == (1, f"Error: annotation folder {tmp_path / 'nope'} does "
                                          "not exist or is not a folder\n")


def test_cli_help():
    r = CliRunner().invoke(cli, ["validate", "--help"])
    assert r.exit_code == 0 and "pp-r2r validate out/pp_r2r_radius-none/1.0.0 \\\n" in r.stdout


def test_every_rule_is_documented():
    """docs/validate.md holds the table of checks as the registry makes it, and every rule."""
    doc = (ROOT / "docs" / "validate.md").read_text()
    assert rules_table() in doc
    missing = [rule for rule in RULES if f"`{rule}`" not in doc]
    assert missing == []
    assert "Rules" in validate_module.__doc__


# --- the installed wheel -------------------------------------------------------------------------


@pytest.mark.slow  # make test-fast leaves it out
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
    venv.EnvBuilder(with_pip=False).create(env_dir)  # this interpreter's pip installs into it
    python = env_dir / "bin" / "python"
    # the dependencies come from this interpreter's site-packages, added after the venv's own
    # (a .pth line adds the folder but runs none of its .pth files: no editable checkout)
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], capture_output=True, text=True, check=True).stdout
    deps = [p for p in sys.path if p.endswith("site-packages") and Path(p).is_dir()]
    (Path(site.strip()) / "_deps.pth").write_text("\n".join(deps) + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
                    "--no-index", "--quiet", str(wheel)], check=True, capture_output=True,
                   timeout=300)

    outside = tmp_path / "elsewhere"
    outside.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    where = subprocess.run(
        [str(python), "-c", "import pp_r2r, pp_r2r.io.schemas as s, pp_r2r.core.perturb as p; "
         "print(pp_r2r.__file__); print(s.schema_dir())"], cwd=outside,
        env=env, capture_output=True, text=True, check=True).stdout.split()
    assert all(Path(p).is_relative_to(env_dir) for p in where[:2]), where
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


def test_cli_finds_the_demo_connectivity(tmp_path):
    """The demo dataset's connectivity folder is found by its checksums, as eval does."""
    built = CliRunner().invoke(cli, ["build", "-q", "--out", str(tmp_path)])
    assert built.exit_code == 0, built.output
    r = invoke(built.stdout.strip())
    assert r.exit_code == 0, r.output
    assert r.stdout.endswith("; graph checks on 3 scans\n")  # the demo's three scans
