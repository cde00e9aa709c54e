"""``pp_r2r.stats`` and ``pp-r2r stats``: Tables 1-3 and more, on hand-drawn scans and real data.

Every expected number below is worked out by hand on the house scan of ``conftest.py``:

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

(unit edges; (c, d) and (d, t) are the only bridges, so a step is deletable exactly when its
edge is not one of them and the goal stays on v_t's side).
"""

from __future__ import annotations

import copy
import csv
import gzip
import io
import math
import re

import jsonschema
import orjson
import pytest
from click.testing import CliRunner

from pp_r2r.build import build_dataset
from pp_r2r.cli import cli
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.errors import InputError, OutputError
from pp_r2r.core.paper import PUBLISHED
from pp_r2r.io.schemas import load_schema
from pp_r2r.stats import (
    CSV_COLUMNS,
    TABLE3_DEFINITION,
    compare_with_paper,
    dataset_stats,
    deletable_bin,
    display_tables,
    input_kind,
    r2r_stats,
    render,
    render_csv,
    render_json,
    render_latex,
    render_markdown,
    select,
    share,
    step_thirds,
    summary,
    viewpoint_thirds,
)
from pp_r2r.io.jsonio import write_atomic

from conftest import HOUSE, HOUSE_EDGES, house_entry, sources, write_json, write_scan

B, M, E = "beginning", "middle", "end"


def S(count, mean, lo, med, hi):
    return {"count": count, "mean": mean, "min": lo, "median": med, "max": hi}


@pytest.fixture
def house_ds(house_inputs, tmp_path):
    """house_inputs built with radius none: (dataset directory, connectivity folder, inputs)."""
    conn, files = house_inputs
    result = build_dataset(conn, sources(files), tmp_path / "out", radius="none")
    return result.directory, conn, files


@pytest.fixture
def house_stats(house_ds):
    directory, conn, _ = house_ds
    return dataset_stats(directory, connectivity=conn)


# Paths for Tables 2 and 3: deletable steps (by the bridge rule) and thirds, by hand.
THIRDS_PATHS = [
    # n=4, thirds of viewpoints B|M M|E; steps 0, 1 deletable -> {B, M}; k=2
    ["a", "b", "c", "d"],
    # n=7, B B|M M M|E E; steps 0-4 deletable, step 4 (g, c) touches E -> {B, M, E}; k=5
    ["e", "a", "b", "f", "g", "c", "d"],
    # n=5, B B|M|E E; steps 0, 1 -> {B, M}; k=2
    ["f", "g", "c", "d", "t"],
    # n=6, B B|M M|E E; steps 0-3, step 3 (b, c) touches E -> {B, M, E}; k=4
    ["a", "e", "f", "b", "c", "d"],
    # n=4; steps 0, 1, 2, step 2 (g, c) touches E -> {B, M, E}; k=3
    ["e", "f", "g", "c"],
    # n=2, a bridge: not perturbable
    ["d", "t"],
    # n=7; steps 0-3 (4, 5 are bridges) -> {B, M}; k=4
    ["a", "e", "f", "g", "c", "d", "t"],
    # n=5; steps 0, 1 bridges, steps 2, 3 -> {M, E}, no beginning; k=2
    ["t", "d", "c", "b", "a"],
]


@pytest.fixture
def thirds_stats(tmp_path):
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    train = write_json(tmp_path / "R2R_train.json",
                       [house_entry(i, p) for i, p in enumerate(THIRDS_PATHS, 1)])
    test = write_json(tmp_path / "R2R_test.json", [house_entry(99, ["a"])])
    return r2r_stats(conn, sources([train, test]), radius="none")


def by_name(stats):
    return {s["name"]: s for s in stats["splits"]}


# --- definitions ------------------------------------------------------------------------------


def test_summary_share_and_bins():
    assert summary([4, 2, 9]) == S(3, 5.0, 2, 4, 9)
    assert summary([1.5, 2.5]) == S(2, 2.0, 1.5, 2.0, 2.5)
    assert share(2, 3)["pct"] == pytest.approx(200 / 3)
    assert [deletable_bin(k) for k in range(1, 8)] == ["1-2"] * 2 + ["3-4"] * 2 + ["5+"] * 3
    with pytest.raises(ValueError):
        deletable_bin(0)


@pytest.mark.parametrize("n, thirds", [
    (4, [B, M, M, E]),
    (5, [B, B, M, E, E]),
    (6, [B, B, M, M, E, E]),  # the paper's footnote: nodes 1-2, 3-4, 5-6
    (7, [B, B, M, M, M, E, E]),
])
def test_viewpoint_thirds(n, thirds):
    assert viewpoint_thirds(n) == thirds


@pytest.mark.parametrize("n, steps", [
    (4, [(B, M), (M,), (M, E)]),
    (5, [(B,), (B, M), (M, E), (E,)]),
    (6, [(B,), (B, M), (M,), (M, E), (E,)]),
    (7, [(B,), (B, M), (M,), (M,), (M, E), (E,)]),
])
def test_step_thirds(n, steps):
    assert step_thirds(n) == steps


@pytest.mark.parametrize("n", range(1, 41))
def test_thirds_are_contiguous_and_mirror_symmetric(n):
    parts = viewpoint_thirds(n)
    assert parts == sorted(parts, key=[B, M, E].index)
    mirror = {B: E, M: M, E: B}
    assert parts[::-1] == [mirror[p] for p in parts]
    if n >= 3:  # every third holds a viewpoint and a step
        assert set(parts) == {B, M, E}
        assert set().union(*step_thirds(n)) == {B, M, E}


# --- the tables on hand-made data -----------------------------------------------------------


def test_table1(house_stats):
    s = by_name(house_stats)
    # train: a-b-c-d, e-f-g, d-t (4, 3, 2 viewpoints; 3, 2, 1 m); 4 episodes of 6, 6, 5, 5
    # viewpoints and 5, 5, 4, 4 m (a-e-f-b-c-d, a-b-f-g-c-d, e-a-b-f-g, e-f-b-c-g)
    assert s["train"]["table1"] == {
        "r2r": {"trajectories": 3, "steps": S(3, 3.0, 2, 3, 4),
                "distance": S(3, 2.0, 1.0, 2.0, 3.0)},
        "pp_r2r": {"trajectories": 2, "episodes": 4, "steps": S(4, 5.5, 5, 5.5, 6),
                   "distance": S(4, 4.5, 4.0, 4.5, 5.0)},
    }
    # val_seen: f-b-c gives f-g-c (3 viewpoints, 2 m) and f-b-f-g-c (5, 4 m)
    assert s["val_seen"]["table1"] == {
        "r2r": {"trajectories": 1, "steps": S(1, 3.0, 3, 3, 3),
                "distance": S(1, 2.0, 2.0, 2.0, 2.0)},
        "pp_r2r": {"trajectories": 1, "episodes": 2, "steps": S(2, 4.0, 3, 4, 5),
                   "distance": S(2, 3.0, 2.0, 3.0, 4.0)},
    }


def test_r2r_distance_needs_the_graph_for_unperturbed_paths(house_ds):
    directory, _, _ = house_ds
    stats = dataset_stats(directory)
    s = by_name(stats)
    assert s["train"]["table1"]["r2r"]["distance"] is None  # d-t has no episode
    assert s["val_seen"]["table1"]["r2r"]["distance"] == S(1, 2.0, 2.0, 2.0, 2.0)
    assert stats["notes"] == [{"table": "1", "text": (
        "R2R distance unknown where paths were not perturbed (train 1 of 3 paths): the dataset "
        "does not hold their length - pass --connectivity DIR to measure them on the graph")}]
    assert select(stats, "2")["notes"] == []


def test_connectivity_must_be_the_one_built_from(house_ds, tmp_path):
    directory, _, _ = house_ds
    other = tmp_path / "other"
    write_scan(other, "house", {**HOUSE, "t": (5, 0)}, HOUSE_EDGES)  # t moved: different bytes
    with pytest.raises(InputError, match=r"house_connectivity.json: not the file .*manifest.json"):
        dataset_stats(directory, connectivity=other)


def test_table2(thirds_stats):
    t = by_name(thirds_stats)["train"]["table2"]
    # k = 2, 5, 2, 4, 3, 4, 2 over the 7 perturbable paths
    assert t["paths"] == 7
    assert t["deletable_steps"] == S(7, 22 / 7, 2, 3, 5)
    assert t["histogram"] == [{"value": 2, "count": 3}, {"value": 3, "count": 1},
                              {"value": 4, "count": 2}, {"value": 5, "count": 1}]
    assert {b: v["count"] for b, v in t["bins"].items()} == {"1-2": 3, "3-4": 3, "5+": 1}
    assert t["bins"]["1-2"]["pct"] == pytest.approx(300 / 7)
    assert t["bins"]["5+"]["pct"] == pytest.approx(100 / 7)


def test_table3(thirds_stats):
    t = by_name(thirds_stats)["train"]["table3"]
    # beginning: all but t-d-c-b-a; middle: all 7; end: paths 2, 4, 5 and 8
    assert {p: t[p]["count"] for p in (B, M, E)} == {B: 6, M: 7, E: 4}
    assert t[B]["pct"] == pytest.approx(600 / 7)
    assert t[M]["pct"] == 100
    assert t[E]["pct"] == pytest.approx(400 / 7)


def test_single_viewpoint_split(thirds_stats):
    s = by_name(thirds_stats)["test"]
    assert s["table1"]["r2r"] == {"trajectories": 1, "steps": S(1, 1.0, 1, 1, 1),
                                  "distance": S(1, 0.0, 0.0, 0.0, 0.0)}
    assert s["table1"]["pp_r2r"]["episodes"] == 0
    assert s["table2"]["bins"]["1-2"] == {"count": 0, "pct": None}
    assert s["table3"][B] == {"count": 0, "pct": None}
    assert s["paths_skipped"] == {"single_viewpoint": 1}


def test_detours(house_stats):
    s = by_name(house_stats)
    # train: every episode has 2 extra viewpoints and 2 extra metres, rejoins at v_{t+1};
    # only e-f-b-c-g (step 1 of e-f-g) rejoins at the goal; none backtracks
    assert s["train"]["detours"] == {
        "episodes": 4,
        "extra_steps": S(4, 2.0, 2, 2, 2),
        "extra_steps_histogram": [{"value": 2, "count": 4}],
        "extra_metres": S(4, 2.0, 2.0, 2.0, 2.0),
        "rejoin_offset": S(4, 1.0, 1, 1, 1),
        "rejoin_offset_histogram": [{"value": 1, "count": 4}],
        "rejoin_at_next": {"count": 4, "pct": 100.0},
        "rejoin_at_goal": {"count": 1, "pct": 25.0},
        "backtracking": {"count": 0, "pct": 0.0},
    }
    # val_seen: f-g-c skips b (offset 2, nothing extra); f-b-f-g-c goes back through f
    d = s["val_seen"]["detours"]
    assert d["extra_steps"] == S(2, 1.0, 0, 1, 2)
    assert d["extra_metres"] == S(2, 1.0, 0.0, 1.0, 2.0)
    assert d["rejoin_offset_histogram"] == [{"value": 1, "count": 1}, {"value": 2, "count": 1}]
    assert d["rejoin_at_next"] == {"count": 1, "pct": 50.0}
    assert d["rejoin_at_goal"] == {"count": 2, "pct": 100.0}
    assert d["backtracking"] == {"count": 1, "pct": 50.0}


def test_scans_and_radius(house_stats, house_inputs):
    assert house_stats["scans"] == [{
        "scan": "house", "splits": ["train", "val_seen"], "num_input_paths": 4,
        "num_perturbable_paths": 3, "num_episodes": 6, "radius": None}]
    assert house_stats["radius"] is None and house_stats["config"] == {"radius": "none"}
    conn, files = house_inputs
    # mean edge length 1 m: other neighbours of v_t are sqrt(2) or 2 m from v_{t+1}, never < 1
    mean = r2r_stats(conn, sources(files))
    assert mean["scans"][0]["radius"] == 1.0 and mean["scans"][0]["num_episodes"] == 0
    assert mean["radius"] == S(1, 1.0, 1.0, 1.0, 1.0)
    # 1.5 m admits the sqrt(2) neighbours: every reachable step passes, as with none
    wide = r2r_stats(conn, sources(files), radius=1.5)
    assert wide["scans"][0]["radius"] == 1.5 and wide["scans"][0]["num_episodes"] == 6


def test_r2r_input_gives_the_dataset_numbers(house_ds, house_stats):
    _, conn, files = house_ds
    direct = r2r_stats(conn, sources(files), radius="none")
    assert direct["source"]["kind"] == "r2r" and house_stats["source"]["kind"] == "dataset"
    strip = lambda s: {k: v for k, v in s.items() if k != "source"}  # noqa: E731
    assert strip(direct) == strip(house_stats)


def test_input_kind(house_ds):
    directory, conn, files = house_ds
    assert input_kind([str(directory)]) == "dataset"
    assert input_kind([str(directory)], conn) == "dataset"
    assert input_kind([str(files[0])], conn) == "r2r"
    with pytest.raises(ValueError, match="--radius applies to R2R input only"):
        input_kind([str(directory)], None, "none")
    with pytest.raises(ValueError, match="need --connectivity"):
        input_kind([str(f) for f in files])


# --- comparison with the paper --------------------------------------------------------------


def test_compare_with_paper(house_stats):
    rows = compare_with_paper(house_stats)
    # 6 + 6 + 3 published cells per paper split; val_unseen is not in this dataset
    assert len(rows) == 2 * 15 and {r["split"] for r in rows} == {"train", "val_seen"}
    first = rows[0]
    assert first == {"table": "1", "split": "train", "metric": "r2r.trajectories", "computed": 3,
                     "published": 4675, "decimals": 0, "difference": -4672, "match": False}
    tweaked = copy.deepcopy(house_stats)
    steps = by_name(tweaked)["train"]["table1"]["r2r"]["steps"]
    steps["mean"] = 5.96  # prints as the paper's 6.0
    row = next(r for r in compare_with_paper(tweaked) if r["metric"] == "r2r.steps.mean")
    assert row["match"] is True and row["difference"] == pytest.approx(-0.04)
    steps["mean"] = 6.06  # prints as 6.1
    row = next(r for r in compare_with_paper(tweaked) if r["metric"] == "r2r.steps.mean")
    assert row["match"] is False


def test_published_values_are_the_papers():
    cells = {(p.table, p.split, p.metric): p.text for p in PUBLISHED}
    assert cells["1", "val_seen", "pp_r2r.distance.mean"] == "14.6"
    assert cells["2", "val_unseen", "bins.5+.pct"] == "31.47"
    assert cells["3", "train", "end.pct"] == "91.97"
    assert len(cells) == 3 * (6 + 6 + 3)


# --- formats ---------------------------------------------------------------------------------


def md_tables(text):
    """``{title: [rows of cells]}`` of a Markdown text, checking the pipe-table structure."""
    out, title, rows = {}, None, None
    for line in text.splitlines() + [""]:
        if line.startswith("### "):
            title, rows = line[4:], []
        elif line.startswith("|"):
            assert line.endswith(" |")
            rows.append([c.strip() for c in line[1:-1].split(" | ")])
        elif rows:
            header, rule, *body = rows
            assert all(re.fullmatch(r"---:?", c) for c in rule) and len(rule) == len(header)
            assert all(len(r) == len(header) for r in body)
            out[title], rows = [header, *body], None
    return out


def test_markdown(house_stats):
    text = render(house_stats, "markdown", compare="paper")
    assert text == render_markdown(display_tables(house_stats, compare="paper"))
    tables = md_tables(text)
    assert list(tables) == [
        "Table 1. R2R and PP-R2R: trajectories, steps and distance", "Table 1 beside the paper",
        "Table 2. Deletable steps per perturbable path", "Table 2 beside the paper",
        "Table 3. Perturbable paths with a deletable step in each third",
        "Table 3 beside the paper", "Detours of the perturbed episodes", "Scans"]
    t1 = tables["Table 1. R2R and PP-R2R: trajectories, steps and distance"]
    assert t1[1] == ["train", "3", "3.0 (2 / 3 / 4)", "2.0 (1.0 / 2.0 / 3.0)", "2", "4",
                     "5.5 (5 / 5.5 / 6)", "4.5 (4.0 / 4.5 / 5.0)"]
    paper = tables["Table 1 beside the paper"]
    assert paper[0] == ["split", "quantity", "computed", "paper", "difference", "equal"]
    assert paper[1] == ["train", "R2R paths", "3", "4,675", "-4672", "no"]
    t3 = render(house_stats, "markdown", table="3")
    assert TABLE3_DEFINITION in t3 and "Table 1" not in t3


def test_csv_round_trip(house_stats):
    rows = list(csv.DictReader(io.StringIO(render_csv(house_stats, compare="paper"))))
    assert tuple(rows[0]) == CSV_COLUMNS
    cell = {(r["table"], r["group"], r["metric"]): r for r in rows}
    assert float(cell["1", "train", "pp_r2r.steps.mean"]["value"]) == 5.5
    assert cell["1", "train", "r2r.trajectories"]["published"] == "4675"
    assert float(cell["1", "train", "r2r.trajectories"]["difference"]) == -4672
    assert cell["1", "train", "r2r.trajectories"]["match"] == "false"
    assert cell["1", "train", "pp_r2r.episodes"]["published"] == ""
    assert int(cell["detours", "val_seen", "extra_steps_histogram.0"]["value"]) == 1
    assert float(cell["detours", "val_seen", "backtracking.pct"]["value"]) == 50.0
    assert cell["scans", "house", "splits"]["value"] == "train val_seen"
    assert cell["scans", "house", "radius"]["value"] == ""
    # every number of the JSON is a CSV row, at full precision
    for s in house_stats["splits"]:
        assert float(cell["2", s["name"], "deletable_steps.mean"]["value"]) == \
            s["table2"]["deletable_steps"]["mean"]
    only2 = list(csv.DictReader(io.StringIO(render_csv(house_stats, table="2"))))
    assert {r["table"] for r in only2} == {"2"}


@pytest.mark.parametrize("table", ["1", "2", "3", "detours", "scans", "all"])
@pytest.mark.parametrize("compare", [None, "paper"])
def test_json_validates(house_stats, table, compare):
    data = orjson.loads(render_json(house_stats, table, compare))
    jsonschema.validate(data, load_schema("stats"))
    assert ("comparison" in data) == (compare == "paper")
    if table == "scans":
        assert "table1" not in data["splits"][0] and data["scans"][0]["scan"] == "house"
    if table == "all":
        assert data == {**select(house_stats), **({"comparison": compare_with_paper(house_stats)}
                                                  if compare else {})}


def test_schema_has_id_and_version():
    schema = load_schema("stats")
    assert schema["$id"] == "https://pp-r2r.github.io/schemas/1.0.0/stats.schema.json"
    assert schema["schema_version"] == "1.0.0"
    jsonschema.Draft202012Validator.check_schema(schema)


def check_latex(text):
    """A booktabs table body: balanced environments and braces, rules in order, full rows."""
    body = [ln for ln in text.splitlines() if not ln.startswith("%")]
    assert text.count(r"\begin{tabular}") == text.count(r"\end{tabular}") >= 1
    no_escapes = re.sub(r"\\[{}%&_#$]", "", "\n".join(body))
    assert no_escapes.count("{") == no_escapes.count("}")
    assert "%" not in no_escapes and "_" not in no_escapes.replace(r"\_", "")
    blocks = re.findall(r"\\begin\{tabular\}\{([lr]+)\}\n(.*?)\\end\{tabular\}", "\n".join(body),
                        re.S)
    assert len(blocks) == text.count(r"\begin{tabular}")
    for align, inner in blocks:
        lines = inner.strip().splitlines()
        assert lines[0] == r"\toprule" and lines[2] == r"\midrule" and lines[-1] == r"\bottomrule"
        assert sum(ln in (r"\toprule", r"\bottomrule") for ln in lines) == 2
        for row in [lines[1], *lines[3:-1]]:
            assert row.endswith(r" \\")
            assert len(re.findall(r"(?<!\\)&", row)) == len(align) - 1
    return blocks


def test_latex(house_stats):
    text = render(house_stats, "latex", compare="paper")
    blocks = check_latex(text)
    assert len(blocks) == 8
    assert r"val\_seen & 1 & 3.0 (3 / 3 / 3)" in text
    assert check_latex(render_latex(display_tables(house_stats, "2")))


def test_outputs_are_deterministic(house_ds):
    directory, conn, _ = house_ds
    a, b = dataset_stats(directory, connectivity=conn), dataset_stats(directory, connectivity=conn)
    for fmt in ("markdown", "csv", "latex", "json"):
        assert render(a, fmt, compare="paper") == render(b, fmt, compare="paper")


def test_write_atomic(tmp_path):
    target = tmp_path / "t.md"
    write_atomic(target, b"x\n")
    write_atomic(target, b"y\n")
    assert target.read_text() == "y\n" and [p.name for p in tmp_path.iterdir()] == ["t.md"]
    with pytest.raises(OutputError, match="does not exist"):
        write_atomic(tmp_path / "no" / "t.md", b"x")
    with pytest.raises(OutputError, match="is a folder"):
        write_atomic(tmp_path, b"x")


# --- bad datasets ----------------------------------------------------------------------------


def rewrite(path, change):
    data = orjson.loads(path.read_bytes())
    change(data)
    path.write_bytes(orjson.dumps(data))


def test_bad_entry_names_file_entry_and_field(house_ds):
    directory, _, _ = house_ds
    split = directory / "R2R_train.json"
    rewrite(split, lambda d: d[1].pop("distance"))
    with pytest.raises(InputError) as err:
        dataset_stats(directory)
    assert str(err.value) == f"{split}: entry 1: field 'distance' is missing or not a finite number"


def test_bad_manifest_names_the_field(house_ds):
    directory, _, _ = house_ds
    rewrite(directory / "manifest.json", lambda m: m["splits"][0].update(num_examples="4"))
    with pytest.raises(InputError) as err:
        dataset_stats(directory)
    assert str(err.value) == (f"{directory / 'manifest.json'}: field 'splits[0].num_examples': "
                              "'4' is not of type 'integer'")


def test_split_disagreeing_with_its_table(house_ds):
    directory, _, _ = house_ds
    opa = directory / "deletable_edges" / "R2R_train.json"
    rewrite(opa, lambda d: d[0]["steps"][0].update(deletable=False))  # its episode is still there
    expected = r"R2R_train.json: entry 0: expected the episode of step 1 of R2R_train.json entry 0"
    with pytest.raises(InputError, match=expected):
        dataset_stats(directory)


# --- the command -----------------------------------------------------------------------------


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_cli_dataset(house_ds):
    directory, conn, _ = house_ds
    result = invoke("stats", directory, "--connectivity", conn)
    assert result.exit_code == 0, result.output
    assert result.stderr == ""
    assert result.stdout == render(dataset_stats(directory, connectivity=conn))
    quiet = invoke("stats", directory, "-q", "--table", "1")
    assert quiet.exit_code == 0 and quiet.stderr == ""
    noted = invoke("stats", directory, "--table", "1")
    assert noted.stderr.startswith("Note: R2R distance unknown where paths were not perturbed")
    assert "| train | 3 | 3.0 (2 / 3 / 4) | n/a |" in noted.stdout


def test_cli_r2r_input_json(house_ds):
    directory, conn, files = house_ds
    result = invoke("stats", "--connectivity", conn, *files, "--radius", "none", "--format",
                    "json", "--compare", "paper")
    assert result.exit_code == 0, result.output
    data = orjson.loads(result.stdout)
    jsonschema.validate(data, load_schema("stats"))
    assert data["source"]["kind"] == "r2r" and data["config"]["radius"] == "none"
    assert by_name(data)["val_seen"]["table1"]["pp_r2r"]["episodes"] == 2


def test_cli_out_file(house_ds, tmp_path):
    directory, conn, _ = house_ds
    out = tmp_path / "report" / "table2.tex"
    out.parent.mkdir()
    result = invoke("stats", directory, "--table", "2", "--format", "latex", "--out", out)
    assert result.exit_code == 0, result.output
    assert (result.stdout, result.stderr) == ("", f"Wrote {out}\n")
    check_latex(out.read_text())
    assert [p.name for p in out.parent.iterdir()] == ["table2.tex"]


def test_cli_missing_dataset(tmp_path):
    missing = tmp_path / "nope"
    out = tmp_path / "stats.md"
    result = invoke("stats", missing, "--out", out)
    assert result.exit_code == 1
    assert result.stderr == (f"Error: {missing}: dataset directory not found - pass the "
                             "OUT/NAME/VERSION folder that pp-r2r build wrote\n")
    assert not out.exists()


def test_cli_invalid_dataset(tmp_path, house_ds):
    empty = tmp_path / "empty"
    empty.mkdir()
    result = invoke("stats", empty)
    assert result.exit_code == 1
    assert result.stderr == (f"Error: {empty}: no manifest.json, so not a finished dataset "
                             "directory - build one with pp-r2r build\n")
    directory, _, _ = house_ds
    (directory / "deletable_edges" / "R2R_val_seen.json").unlink()
    result = invoke("stats", directory)
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {directory / 'deletable_edges' / 'R2R_val_seen.json'}: file not found\n")
    (directory / "manifest.json").write_text("{")
    result = invoke("stats", directory)
    assert result.exit_code == 1
    assert result.stderr.startswith(f"Error: {directory / 'manifest.json'}: not valid JSON")


def test_cli_out_folder_missing(house_ds, tmp_path):
    directory, _, _ = house_ds
    out = tmp_path / "no" / "stats.md"
    result = invoke("stats", directory, "-q", "--out", out)
    assert result.exit_code == 1
    assert result.stderr == f"Error: cannot write {out}: folder {out.parent} does not exist\n"


@pytest.mark.parametrize("args, message", [
    ([], "give a dataset directory, or --connectivity DIR and R2R files"),
    (["a.json", "b.json"], "several inputs are R2R files, which need --connectivity DIR"),
    (["--radius", "none", "{dir}"], "--radius applies to R2R input only"),
    (["{dir}", "--table", "4"], "Invalid value for '--table'"),
    (["{dir}", "--format", "html"], "Invalid value for '--format'"),
    (["{dir}", "--compare", "r2r"], "Invalid value for '--compare'"),
    (["--connectivity", "{conn}", "x.json", "--radius", "-1"], "Invalid value for '--radius'"),
])
def test_cli_usage_errors(house_ds, args, message):
    directory, conn, _ = house_ds
    result = invoke("stats", *[a.format(dir=directory, conn=conn) for a in args])
    assert result.exit_code == 2
    assert message in result.stderr


def test_cli_help_has_an_example():
    result = invoke("stats", "--help")
    assert result.exit_code == 0
    assert "pp-r2r stats out/pp_r2r/1.0.0 --compare paper" in result.stdout


# --- real data: the acceptance numbers --------------------------------------------------------


@pytest.fixture(scope="module")
def real_stats(real_data, tmp_path_factory):
    files = [parse_annotation_arg(str(real_data / "R2R" / f"R2R_{s}.json"))
             for s in ("train", "val_seen", "val_unseen", "test")]
    built = build_dataset(real_data / "connectivity", files, tmp_path_factory.mktemp("stats"),
                          radius="none")
    return dataset_stats(built.directory, connectivity=real_data / "connectivity")


@pytest.mark.realdata
def test_real_table1(real_stats):
    s = by_name(real_stats)
    got = {
        name: (t["r2r"]["trajectories"], round(t["r2r"]["steps"]["mean"], 1),
               round(t["r2r"]["distance"]["mean"], 1), t["pp_r2r"]["trajectories"],
               round(t["pp_r2r"]["steps"]["mean"], 1), round(t["pp_r2r"]["distance"]["mean"], 1))
        for name in ("train", "val_seen", "val_unseen") for t in [s[name]["table1"]]
    }
    assert got == {
        "train": (4675, 6.0, 9.9, 4623, 7.8, 13.3),
        "val_seen": (340, 6.1, 10.2, 335, 7.9, 13.6),  # the paper prints 14.6: see README
        "val_unseen": (783, 6.0, 9.5, 769, 9.0, 15.9),
    }


@pytest.mark.realdata
@pytest.mark.parametrize("split, shares", [
    ("train", (12.72, 51.31, 35.97)), ("val_seen", (11.94, 48.06, 40.00)),
    ("val_unseen", (14.43, 54.10, 31.47)),
])
def test_real_table2(real_stats, split, shares):
    t = by_name(real_stats)[split]["table2"]
    d = t["deletable_steps"]
    assert (d["min"], d["max"], round(d["mean"])) == (1, 6, 4)
    assert tuple(round(t["bins"][b]["pct"], 2) for b in ("1-2", "3-4", "5+")) == shares


@pytest.mark.realdata
def test_real_compare_paper(real_stats):
    rows = compare_with_paper(real_stats)
    assert len(rows) == len(PUBLISHED)
    mismatched = {(r["split"], r["metric"]) for r in rows if r["table"] in "12" and not r["match"]}
    assert mismatched == {("val_seen", "pp_r2r.distance.mean")}
    text = render(real_stats, "markdown", table="3", compare="paper")
    assert TABLE3_DEFINITION in text
    paper3 = md_tables(text)["Table 3 beside the paper"]
    assert [r[3] for r in paper3[1:]] == [p.text for p in PUBLISHED if p.table == "3"]
    for s in real_stats["splits"][:3]:
        assert all(0 <= s["table3"][p]["pct"] <= 100 for p in (B, M, E))
    jsonschema.validate(orjson.loads(render_json(real_stats, compare="paper")),
                        load_schema("stats"))
    assert math.isclose(by_name(real_stats)["test"]["table1"]["r2r"]["steps"]["mean"], 1.0)


def test_any_container_and_id_scheme(tmp_path, house_stats):
    # the same train paths as JSON Lines, gzipped, keyed by string instr_ids: same numbers

    tmp_path = tmp_path / "jsonl"
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    entries = [house_entry(1, ["a", "b", "c", "d"]), house_entry(2, ["e", "f", "g"]),
               house_entry(3, ["d", "t"])]
    lines = b"".join(orjson.dumps({**e, "instr_id": f"{e.pop('path_id')}_0"}) + b"\n"
                     for e in entries)
    train = tmp_path / "R2R_train.jsonl.gz"
    train.write_bytes(gzip.compress(lines))
    built = build_dataset(conn, sources([train]), tmp_path / "out", radius="none",
                          id_field="instr_id")
    got = by_name(dataset_stats(built.directory, connectivity=conn))["train"]
    want = by_name(house_stats)["train"]
    assert got["file"] == "R2R_train.jsonl.gz"
    assert {k: v for k, v in got.items() if k != "file"} == \
        {k: v for k, v in want.items() if k != "file"}
