"""``pp-r2r stats`` on a PP-NDH dataset (the house of ``conftest.py``): Table 1 says NDH and
PP-NDH, the statistics' ``config`` says which path was cut; an R2R dataset keeps its words."""

from __future__ import annotations

import jsonschema
import orjson
import pytest

from pp_r2r.io.schemas import load_schema
from test_ndh_build import ndh_inputs  # noqa: F401 (fixtures: the NDH file; below, built)
from test_ndh_render import ndh  # noqa: F401
from test_render import run

HEADER = ("| split    | NDH paths |       NDH steps |      NDH distance (m) | PP-NDH paths "
          "| PP-NDH episodes |    PP-NDH steps |   PP-NDH distance (m) |")


@pytest.mark.parametrize("source", ["dataset", "files"])
def test_table1_says_ndh_and_pp_ndh(ndh, source):  # noqa: F811
    conn, val, dataset = ndh
    args = [dataset] if source == "dataset" else ["--connectivity", conn, val, "--radius", "none"]
    r = run("stats", *args, "--table", "1")
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert lines[0] == "### Table 1. NDH and PP-NDH: trajectories, steps and distance"
    assert lines[2] == HEADER
    # entries 108 (a b c d) and 7 (e f g c): 4 viewpoints, 3 m each. Episodes: 108 cut at
    # (a, b) and (b, c), 7 at (e, f) and (g, c), each round a 3 m detour for a 1 m edge (6
    # viewpoints, 5 m); 7 cut at (f, g) rejoins at c by f-b-c (e f b c: 4 viewpoints, 3 m)
    assert lines[4] == ("| val_seen |         2 | 4.0 (4 / 4 / 4) | 3.0 (3.0 / 3.0 / 3.0) "
                        "|            2 |               5 | 5.6 (4 / 6 / 6) "
                        "| 4.6 (3.0 / 5.0 / 5.0) |")
    assert "NDH: every input entry's planner_path (the path cut); PP-NDH paths:" in lines[6]
    assert "R2R" not in r.stdout


def test_json_config_names_the_format_and_the_path_field(ndh):  # noqa: F811
    conn, _, dataset = ndh
    r = run("stats", dataset, "--format", "json")
    assert r.exit_code == 0, r.output
    data = orjson.loads(r.stdout)
    assert data["config"] == {"format": "ndh", "path_field": "planner_path", "radius": "none"}
    jsonschema.validate(data, load_schema("stats"))
    latex = run("stats", dataset, "--table", "1", "--format", "latex").stdout
    assert "PP-NDH episodes" in latex and "R2R" not in latex


def test_an_r2r_dataset_keeps_r2r_words(house_inputs, tmp_path):
    conn, files = house_inputs
    r = run("build", "--connectivity", conn, *files, "--radius", "none", "--out", tmp_path / "o",
            "-q")
    out = run("stats", r.stdout.strip(), "--table", "1", "--format", "json").stdout
    assert "format" not in orjson.loads(out)["config"]
    text = run("stats", r.stdout.strip(), "--table", "1").stdout
    assert text.startswith("### Table 1. R2R and PP-R2R: trajectories") and "NDH" not in text


def test_compare_paper_is_refused_for_an_ndh_build(ndh):  # noqa: F811
    _, _, dataset = ndh
    r = run("stats", dataset, "--compare", "paper")
    assert (r.exit_code, r.stderr) == (
        1, "Error: --compare paper: the paper's Tables 1-3 are R2R's, and this is an NDH build "
        "(docs/ndh.md gives PP-NDH's own counts) - leave --compare out\n")
    assert r.stdout == ""
