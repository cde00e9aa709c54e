"""``pp-r2r eval``: its output (table, JSON, per-episode records), ``--strict``, usage errors and
error messages, on the house of ``test_eval.py`` (one and two deleted edges)."""

from __future__ import annotations

import orjson
import pytest
from click.testing import CliRunner

from conftest import HOUSE, HOUSE_EDGES, write_json, write_scan
from pp_r2r.builder import build_dataset
from pp_r2r.cli import cli
from pp_r2r.core.scoring import METRICS
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.io.demo import demo_inputs
from test_eval_results import built  # noqa: F401 (a fixture)
from test_eval import (
    ONE,
    PER_FREE,
    POSITIONS,
    REJOIN,
    TRAJECTORIES,
    parse_table,
    predictions,
    steps,
)


def run(*args):
    return CliRunner().invoke(cli, ["eval", *map(str, args)])


@pytest.fixture
def house(tmp_path):
    """Connectivity folder, and a writer of split and prediction files."""
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", POSITIONS, HOUSE_EDGES)

    def files(entry, names, split="PP_val_seen.json"):
        return (write_json(tmp_path / split, [entry]),
                write_json(tmp_path / "preds.json", predictions(entry, names)))

    return conn, files


def warning(n, total, moves, then):
    return (f"Warning: {n} of {total} trajectories move along a deleted edge ({moves} moves): "
            "they were made in an environment that does not block the episode's deleted "
            "edges, so the agent never met the perturbation (see docs/agents/README.md for the "
            f"agent codebases). {then}\n")


REFUSE = ("The environment refused each such move: the trajectory is scored as if the agent "
          "had stopped where the move began (--invalid-moves refuse).")
FAIL = "Each of them scores zero (--invalid-moves fail)."
COUNT = ("Their moves along deleted edges were only counted and charged the detour, so these "
         "scores reward walking through a deleted edge (--invalid-moves count).")
FULL = ("They were scored on the scan's whole graph (--graph full), where the deleted edges "
        "are walkable.")


@pytest.mark.parametrize("entry, names, columns, line", [
    # refused: original scores as the stop. TL (4 + 0 + 0) / 3; NE (1 + 5 + 5) / 3; SR 1 of 3
    (ONE, ["detour", "original", "stop"], {"per-based": ["1", "3", "1.33", "3.67", "33.33"]},
     "3 instructions of 1 path scored, SR 33.33, SPL 33.33; 1 invalid move in 1 trajectory, "
     "1 refused"),
    # refused: original as the stop, second at b (TL 3, NE 4). TL (7 + 0 + 5 + 3 + 0) / 5 = 3;
    # NE (0 + 5 + 0 + 4 + 5) / 5 = 2.8; SR 2 of 5; SPL (5/7 + 1) / 5 = 0.3428...
    (REJOIN, ["gt", "original", "short", "second", "stop"],
     {"per-based": ["1", "5", "3.00", "2.80", "40.00"],
      "K 2, 2 detours": ["1", "5", "3.00", "2.80", "40.00"]},
     "5 instructions of 1 path scored, SR 40.00, SPL 34.29; 3 invalid moves in 2 "
     "trajectories, 2 refused"),
], ids=["K1", "K2"])
def test_table_and_json(house, entry, names, columns, line):
    conn, files = house
    split, preds = files(entry, names)
    r = run("--dataset", split, "--results", preds, "--connectivity", conn)
    assert r.exit_code == 0, r.output
    head, rows = parse_table(r.stdout)
    assert head == ["val_seen", *columns]
    invalid = 1 if entry is ONE else 3
    for i, (paths, instructions, tl, ne, sr) in enumerate(columns.values()):
        assert (rows["paths"][i], rows["instructions"][i]) == (paths, instructions)
        assert (rows["TL (m)"][i], rows["NE (m)"][i], rows["SR (%)"][i]) == (tl, ne, sr)
        assert rows["graph"][i] == "episode" and rows["invalid moves"][i] == str(invalid)
        assert rows["refused moves"][i] == str(1 if entry is ONE else 2)
    n = 1 if entry is ONE else 2
    assert r.stderr == (f"val_seen (per-based, episode graph): {line}\n"
                        + warning(n, len(names), invalid, REFUSE))
    r = run("--dataset", split, "--results", preds, "--connectivity", conn, "--format", "json",
            "--graph", "full", "-q")
    assert r.exit_code == 0 and r.stderr == warning(n, len(names), invalid, FULL)
    summary = orjson.loads(r.stdout)
    assert summary["graph"] == "full" and summary["num_episodes"] == len(names)
    assert list(summary["metrics"]) == sorted(METRICS)
    if entry is ONE:
        assert summary["metrics"]["SPL"] == pytest.approx(100 * (0.75 + 1) / 3, abs=1e-10)
        assert "groups" not in summary
    else:
        assert [g["detours"] for g in summary["groups"]] == [2]


@pytest.mark.parametrize("policy, sr, spl, refused, then", [
    ("refuse", 0.0, 0.0, 3, REFUSE),
    ("fail", 0.0, 0.0, 3, FAIL),
    ("count", 100.0, 100.0, 0, COUNT),
])
def test_invalid_moves_option(house, policy, sr, spl, refused, then):
    """The original path of K = 1 (a-b-c-d, through the deleted a-b) for every instruction."""
    conn, files = house
    split, preds = files(ONE, ["original"] * 3)
    r = run("--dataset", split, "--results", preds, "--connectivity", conn, "--format", "json",
            "-q", "--invalid-moves", policy)
    assert r.exit_code == 0 and r.stderr == warning(3, 3, 3, then)
    s = orjson.loads(r.stdout)
    assert (s["metrics"]["SR"], s["metrics"]["SPL"]) == (sr, spl)
    assert s["invalid_moves"] == {"total": 3, "episodes": 3, "deleted_edge": 3,
                                  "not_neighbour": 0, "refused": refused, "policy": policy}
    assert s["deleted_edge_moves"] == s["deleted_edge_trajectories"] == 3
    # refused at the start: TL 0 and NE d'(a, d) = 5 m, as the stop; fail zeroes nDTW too
    assert s["metrics"]["TL"] == (5.0 if policy == "count" else 0.0)
    assert s["metrics"]["NE"] == (0.0 if policy == "count" else 5.0)
    assert (s["metrics"]["nDTW"] == 0.0) == (policy == "fail")
    r = run("--dataset", split, "--results", preds, "--connectivity", conn, "-q",
            "--invalid-moves", "skip")
    assert r.exit_code == 2 and "Invalid value for '--invalid-moves'" in r.stderr


def test_no_warning_without_a_deleted_edge_move(house):
    conn, files = house
    split, preds = files(ONE, ["detour", "stop", "detour"])
    r = run("--dataset", split, "--results", preds, "--connectivity", conn, "-q")
    assert r.exit_code == 0 and r.stderr == ""


@pytest.mark.parametrize("entry", [ONE, REJOIN], ids=["K1", "K2"])
def test_per_episode_file(house, tmp_path, entry):
    conn, files = house
    names = ["detour", "original", "stop", "short", "gt"][:len(entry["instructions"])]
    split, preds = files(entry, names)
    out = tmp_path / "per.json"
    r = run("--dataset", split, "--results", preds, "--connectivity", conn, "--per-episode", out)
    assert r.exit_code == 0
    records = orjson.loads(out.read_bytes())
    assert [x["instr_id"] for x in records] == [f"{entry['path_id']}_{k}"
                                                for k in range(len(names))]
    assert records[1]["num_invalid_moves"] == (1 if entry is ONE else 2)
    if entry is REJOIN:
        assert [(x["deletions"], x["detours"]) for x in records] == [(2, 2)] * 5
    jl = tmp_path / "per.jsonl"
    assert run("--dataset", split, "--results", preds, "--connectivity", conn,
               "--per-episode", jl).exit_code == 0
    assert [orjson.loads(x) for x in jl.read_bytes().splitlines()] == records


def test_strict(house, tmp_path):
    conn, files = house
    split, preds = files(ONE, ["detour", "original", "stop"])
    r = run("--dataset", split, "--results", preds, "--connectivity", conn, "--strict", "-q")
    assert r.exit_code == 1
    assert parse_table(r.stdout)[1]["invalid moves"] == ["1"]
    assert r.stderr == warning(1, 3, 1, REFUSE) + (
        "Error: 1 invalid move in 1 trajectory (1 along deleted edges) - --strict allows none\n")
    ok = write_json(tmp_path / "ok.json", predictions(ONE, ["detour", "detour", "stop"]))
    assert run("--dataset", split, "--results", ok, "--connectivity", conn,
               "--strict").exit_code == 0


@pytest.mark.parametrize("graph", ["episode", "full"])
def test_a_per_free_split_is_scored_on_the_full_graph_and_says_so(house, graph):
    """A per-free episode deletes nothing: its graph is the scan's whole graph, whatever
    --graph says (the JSON keeps the option given)."""
    conn, files = house
    split, preds = files(PER_FREE, ["original", "detour", "stop"], split="R2R_val_seen.json")
    r = run("--dataset", split, "--results", preds, "--connectivity", conn, "--graph", graph)
    assert r.exit_code == 0, r.output
    head, rows = parse_table(r.stdout)
    assert head == ["val_seen", "per-free"] and rows["graph"] == ["full"]
    assert rows["instructions"] == ["3"]
    # SR 2 of 3; SPL (1 + 0.75 + 0) / 3
    assert r.stderr == ("val_seen (per-free, full graph): 3 instructions of 1 path scored, "
                        "SR 66.67, SPL 58.33; 0 invalid moves in 0 trajectories, 0 refused\n")
    r = run("--dataset", split, "--results", preds, "--connectivity", conn, "--graph", graph,
            "--format", "json", "-q")
    assert orjson.loads(r.stdout)["graph"] == graph


def test_unreachable_viewpoint_gives_no_nan(house, tmp_path):
    conn, files = house
    split, _ = files(PER_FREE, [], split="R2R_val_seen.json")
    preds = predictions(PER_FREE, ["original"] * 3)
    preds[0]["trajectory"] = steps(["a", "b", "c", "z"])
    preds = write_json(tmp_path / "preds.json", preds)
    out = run("--dataset", split, "--results", preds, "--connectivity", conn, "--format", "json",
              "--per-episode", tmp_path / "per.json")
    text = out.stdout + (tmp_path / "per.json").read_text()
    assert out.exit_code == 0 and "NaN" not in text and "Infinity" not in text


@pytest.mark.parametrize("deletions", [1, 2])
def test_oracle_on_a_dataset_directory(house_inputs, tmp_path, deletions):
    conn, files = house_inputs
    d = build_dataset(conn, [parse_annotation_arg(str(f)) for f in files], tmp_path / "out",
                      radius="none", deletions=deletions).directory
    for graph in ("episode", "full"):
        r = run("--dataset", d, "--split", "train", "--oracle", "--connectivity", conn,
                "--graph", graph, "--format", "json")
        assert r.exit_code == 0, r.output
        s = orjson.loads(r.stdout)
        # three instructions each: K = 1, paths 1 and 2 give two episodes each; K = 2, one
        n = 12 if deletions == 1 else 6
        assert (s["metrics"]["SR"], s["metrics"]["NE"], s["num_episodes"]) == (100.0, 0.0, n)
        assert s["setting"] == "per-based" and s["file"] == str(d / "R2R_train.json")
    r = run("--dataset", d, "--split", "val_unseen", "--oracle", "--connectivity", conn)
    assert r.exit_code == 1
    assert r.stderr == (
        f"Error: {d / 'manifest.json'}: no split named 'val_unseen' - the splits are: "
        "train, val_seen\n")


def test_demo_needs_no_connectivity(tmp_path):
    conn, sources = demo_inputs()
    d = build_dataset(conn, sources, tmp_path / "out", radius="mean", name="demo").directory
    r = run("--dataset", d, "--split", "val_seen", "--oracle", "--format", "json", "-q")
    assert r.exit_code == 0, r.output
    s = orjson.loads(r.stdout)
    assert s["metrics"]["SR"] == 100.0 and s["metrics"]["NE"] == 0.0


def test_connectivity_must_match_the_manifest(house_inputs, tmp_path):
    conn, files = house_inputs
    d = build_dataset(conn, [parse_annotation_arg(str(f)) for f in files], tmp_path / "out",
                      radius="none").directory
    other = tmp_path / "other"
    write_scan(other, "house", dict(HOUSE, a=(0, 0.5)), HOUSE_EDGES)
    r = run("--dataset", d, "--split", "train", "--oracle", "--connectivity", other)
    assert r.exit_code == 1
    assert r.stderr.startswith(f"Error: {other / 'house_connectivity.json'}: differs from the "
                               "connectivity file the dataset was built with (SHA-256 ")


@pytest.mark.parametrize(
    "args, message",
    [
        ([], "Give exactly one of --results, --oracle and --stop."),
        (["--oracle", "--stop"], "Give exactly one of --results, --oracle and --stop "
                                 "(got --oracle, --stop)."),
        (["--oracle", "--against", "{preds}"], "--against goes with --results (not with a "
                                               "baseline)."),
        (["--stop", "--results-free", "{preds}"], "--results-free goes with --results (not "
                                                  "with a baseline)."),
        (["--results", "{preds}", "--results-free", "{preds}", "--against", "{preds}"],
         "--results-free and --against go one at a time."),
        (["--results", "{preds}", "--against", "{preds}", "--by", "cut"],
         "--by goes with one predictions file or with --results-free (not with --against)."),
        (["--results", "{preds}", "--results-free", "{preds}", "--per-episode", "x.json"],
         "--per-episode goes with one predictions file (not with --results-free)."),
        (["--results", "{preds}", "--seed", "3"], "--seed and --resamples go with --against."),
        (["--results", "{preds}", "--plot", "f.png"],
         "--plot draws the groups of --by: give --by too."),
        (["--results", "{preds}", "--by", "cut", "--plot", "f.gif"],
         "--plot: 'f.gif': the file name must end in .png, .svg or .pdf"),
    ],
)
def test_usage_errors(house, args, message):
    conn, files = house
    split, preds = files(ONE, [])
    r = run("--dataset", split, "--connectivity", conn, *(a.format(preds=preds) for a in args))
    assert r.exit_code == 2 and r.stderr.endswith(f"Error: {message}\n")


def test_directory_needs_split_and_plain_file_needs_connectivity(house, tmp_path):
    conn, files = house
    split, _ = files(ONE, [])
    (tmp_path / "ds").mkdir()
    r = run("--dataset", tmp_path / "ds", "--oracle", "--connectivity", conn)
    assert r.exit_code == 2
    assert r.stderr.endswith("Error: Missing option '--split' (needed with a dataset directory).\n")
    r = run("--dataset", split, "--oracle")
    assert r.exit_code == 1
    assert r.stderr == (f"Error: {split}: a split file without a dataset manifest beside it "
                        "records no connectivity graphs - pass --connectivity DIR\n")


def bad_prediction_cases():
    good = predictions(ONE, ["detour"] * 3)
    yield "missing", good[:2], "1 of 3 instructions of split val_seen have no prediction: " \
        "1000000001000_2"
    yield "unknown", good + [{"instr_id": "7_0", "trajectory": steps(["a"])}], \
        "entry 3 (instr_id 7_0): not an instruction of split val_seen ({split}) - ids are " \
        "'<path_id>_<k>' for each instruction k of an entry"
    yield "duplicate", good + [good[1]], \
        "entry 3 (instr_id 1000000001000_1): instr_id repeats entry 1"
    yield "no id", good + [{"trajectory": []}], \
        "entry 3: field 'instr_id' is missing or not a string"
    yield "empty", [dict(good[0], trajectory=[])] + good[1:], \
        "entry 0 (instr_id 1000000001000_0): field 'trajectory' is missing or not a non-empty list"
    yield "bare step", [dict(good[0], trajectory=[["a", 0, 0], "e"])] + good[1:], \
        "entry 0 (instr_id 1000000001000_0): field 'trajectory[1]' is 'e', expected " \
        "[viewpoint, heading, elevation] (a viewpoint id and finite numbers)"
    yield "heading", [dict(good[0], trajectory=[["a", "north", 0]])] + good[1:], \
        "entry 0 (instr_id 1000000001000_0): field 'trajectory[0]' is ['a', 'north', 0], " \
        "expected [viewpoint, heading, elevation] (a viewpoint id and finite numbers)"
    yield "unknown viewpoint", [dict(good[0], trajectory=steps(["a", "e", "zz"]))] + good[1:], \
        "entry 0 (instr_id 1000000001000_0): field 'trajectory[2]': zz is not a viewpoint of " \
        "scan house"
    yield "wrong start", good[:2] + [dict(good[2], trajectory=steps(["e", "f"]))], \
        "entry 2 (instr_id 1000000001000_2): field 'trajectory[0]': e is not the episode's " \
        "start a - trajectories must include the start viewpoint"


@pytest.mark.parametrize("case", list(bad_prediction_cases()), ids=lambda c: c[0])
def test_bad_predictions(house, tmp_path, case):
    _, items, message = case
    conn, files = house
    split, _ = files(ONE, [])
    preds = write_json(tmp_path / "preds.json", items)
    out = tmp_path / "per.json"
    r = run("--dataset", split, "--results", preds, "--connectivity", conn, "--per-episode", out)
    assert r.exit_code == 1
    assert r.stderr == f"Error: {preds}: {message.format(split=split)}\n"
    assert not out.exists() and [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_missing_results_file(house, tmp_path):
    conn, files = house
    split, _ = files(ONE, [])
    r = run("--dataset", split, "--results", tmp_path / "nope.json", "--connectivity", conn)
    assert r.exit_code == 1 and r.stderr == f"Error: {tmp_path / 'nope.json'}: file not found\n"


@pytest.mark.parametrize("entry, message", [
    (dict(ONE, path=TRAJECTORIES["original"]),
     "field 'path[1]': b is not a navigable neighbour of a in the episode's graph of scan "
     "house: it is the deleted edge perturbation.deleted_edge"),
    (dict(REJOIN, path=TRAJECTORIES["second"]),
     "field 'path[4]': c is not a navigable neighbour of b in the episode's graph of scan "
     "house: it is the deleted edge perturbation.deleted_edges[1]"),
], ids=["K1", "K2"])
def test_bad_dataset_entries(house, tmp_path, entry, message):
    conn, _ = house
    split = write_json(tmp_path / "bad_val_seen.json", [entry])
    r = run("--dataset", split, "--oracle", "--connectivity", conn)
    assert r.exit_code == 1
    assert r.stderr == f"Error: {split}: entry 0 (path_id {entry['path_id']}): {message}\n"


def test_help_lists_every_option():
    r = CliRunner().invoke(cli, ["eval", "--help"])
    assert r.exit_code == 0
    for option in ("--dataset", "--split", "--results", "--oracle", "--stop", "--connectivity",
                   "--graph", "--format", "--per-episode", "--invalid-moves", "--strict",
                   "--results-free", "--against", "--seed", "--resamples", "--by", "--plot",
                   "--ids"):
        assert option in r.stdout


def test_help_gives_the_instruction_ids_and_the_invalid_move_rule():
    text = " ".join(CliRunner().invoke(cli, ["eval", "--help"]).stdout.split())
    assert '{"instr_id": "<path_id>_<k>", "trajectory": [[viewpoint, heading, elevation], ' \
           '...]}: one per instruction k (from 0) of every entry' in text
    assert ("A move along a deleted edge is refused (--invalid-moves refuse): the trajectory "
            "is scored as if the agent had stopped where the move began") in text
    assert "[default: refuse]" in text


# ------------------------------------------------------------------------------- progress


def test_evaluate_reports_its_progress_over_the_entries(house):
    from pp_r2r.evaluate import evaluate

    conn, files = house
    split, _ = files(REJOIN, [])
    seen = []

    def spy(items, label):
        seen.append((len(items), label))
        yield from items

    r = evaluate(split, baseline="oracle", connectivity=conn, progress=spy)
    assert seen == [(1, "scoring")] and len(r.episodes) == 5


@pytest.mark.parametrize("quiet", [False, True])
def test_the_command_draws_a_bar_unless_quiet(house, monkeypatch, quiet):
    import pp_r2r.cli.evaluate as command

    calls = []

    def spy(items, label, enabled, unit="it"):
        calls.append((len(items), label, enabled, unit))
        return items

    monkeypatch.setattr(command, "progress", spy)
    conn, files = house
    split, _ = files(ONE, [])
    r = run("--dataset", split, "--oracle", "--connectivity", conn, *(["-q"] if quiet else []))
    assert r.exit_code == 0 and calls == [(1, "scoring", not quiet, "path")]


def test_the_bar_is_drawn_on_a_terminal_only(monkeypatch):
    import io
    import sys

    from pp_r2r.cli._common import progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    for stream, drawn in ((Terminal(), True), (io.StringIO(), False)):
        monkeypatch.setattr(sys, "stderr", stream)
        assert list(progress(range(3), "scoring", True, unit="path")) == [0, 1, 2]
        text = stream.getvalue()
        assert ("scoring:" in text and "/3 " in text and "path/s" in text) == drawn  # a total
        # and a unit
        assert drawn or text == ""
    monkeypatch.setattr(sys, "stderr", Terminal())
    assert list(progress(range(3), "scoring", False)) == [0, 1, 2]
    assert sys.stderr.getvalue() == ""


# ------------------------------------------------------------- what a paper reports


@pytest.fixture
def built_house(built, tmp_path):
    """The two-path build of ``test_eval_results.py`` and its three predictions files."""
    from test_eval_results import per_based, per_free

    d, conn, entries = built
    stop = [dict(p, trajectory=p["trajectory"][:1]) for p in per_based(entries)]
    files = {name: write_json(tmp_path / f"{name}.json", preds) for name, preds in
             (("based", per_based(entries)), ("free", per_free(entries)), ("stop", stop))}
    return ["--dataset", d, "--split", "val_seen", "--connectivity", conn], files, entries


def test_both_settings_table_and_json(built_house):
    base, f, _ = built_house
    r = run(*base, "--results", f["based"], "--results-free", f["free"])
    assert r.exit_code == 0, r.output
    head, rows = parse_table(r.stdout)
    assert head[:6] == ["val_seen", "instructions", "TL (m)", "NE (m)", "SR (%)", "OSR (%)"]
    assert list(rows) == ["per-free", "per-based", "drop"]
    # hand-worked in test_eval_results: SR 2/3 per-free, 6/15 per-based; SPL 2/3, 5.2/15
    assert rows["per-free"][:4:3] == ["15", "66.67"] and rows["per-based"][3] == "40.00"
    assert rows["drop"][3] == "26.67" and rows["drop"][5] == "32.00"
    assert rows["per-based"][-2:] == ["5", "5"] and rows["drop"][0] == ""
    assert ("val_seen: 15 instructions of 5 paths scored per-free and per-based: SR 66.67 -> "
            "40.00 (drop 26.67), SPL 66.67 -> 34.67 (drop 32.00)\n") in r.stderr
    j = run(*base, "--results", f["based"], "--results-free", f["free"], "--format", "json")
    s = orjson.loads(j.stdout)
    assert s["results"] == str(f["based"]) and s["results_free"] == str(f["free"])
    assert s["drop"]["SR"] == pytest.approx(s["per-free"]["metrics"]["SR"] - 40.0)
    strict = run(*base, "--results", f["based"], "--results-free", f["free"], "--strict")
    assert strict.exit_code == 1 and strict.stderr.endswith(
        "Error: 5 invalid moves in 5 trajectories (5 along deleted edges) - --strict allows "
        "none\n")


def test_against_table(built_house):
    base, f, _ = built_house
    r = run(*base, "--results", f["based"], "--against", f["stop"], "--seed", "7",
            "--resamples", "200")
    assert r.exit_code == 0, r.output
    table, note = r.stdout.split("\n\n")
    head, rows = parse_table(table)
    assert head == ["val_seen", "A", "B", "A - B", "95 % interval", "differ (%)"]
    assert rows["SR (%)"][:3] == ["40.00", "0.00", "40.00"] and rows["SR (%)"][4] == "40.00"
    j = orjson.loads(run(*base, "--results", f["based"], "--against", f["stop"], "--seed", "7",
                         "--resamples", "200", "--format", "json").stdout)
    lo, hi = j["comparison"]["metrics"]["SR"]["interval"]
    assert rows["SR (%)"][3] == f"[{lo:.2f}, {hi:.2f}]"
    assert note == (f"A: {f['based']}; B: {f['stop']}; 15 instructions, paired bootstrap over "
                    "instructions: 200 resamples, seed 7, percentile interval.\n")
    default = orjson.loads(run(*base, "--results", f["based"], "--against", f["stop"],
                               "--format", "json").stdout)
    assert default["comparison"]["bootstrap"]["seed"] == 0
    assert default["comparison"]["bootstrap"]["resamples"] == 1000


def test_by_table_and_plot(built_house, tmp_path):
    pytest.importorskip("matplotlib")
    base, f, _ = built_house
    r = run(*base, "--results", f["based"], "--by", "cut", "--plot", tmp_path / "cut.svg")
    assert r.exit_code == 0, r.output
    head, rows = parse_table(r.stdout)
    assert head == ["val_seen", "per-based", "first third", "middle third", "last third"]
    assert rows["instructions"] == ["15", "6", "6", "3"]
    assert rows["SR (%)"] == ["40.00", "33.33", "50.00", "33.33"]
    assert b"middle third" in (tmp_path / "cut.svg").read_bytes()
    again = run(*base, "--results", f["based"], "--by", "cut", "--plot", tmp_path / "cut.svg")
    assert again.exit_code == 1 and "cut.svg already exists - pass --force" in again.stderr


def test_ids_are_counted_on_stderr(built_house, tmp_path):
    base, f, entries = built_house
    pid = entries[1, 0]["path_id"]
    ids = tmp_path / "ids.txt"
    ids.write_text(f"# one entry\n{pid}\n\nmissing_0\n")
    r = run(*base, "--results", f["based"], "--ids", ids)
    assert r.exit_code == 0, r.output
    assert r.stderr.startswith(
        f"--ids {ids}: 1 of 2 ids matched an instr_id or path_id of split val_seen, 3 "
        "instructions chosen; 1 did not match (line 4: missing_0); 12 predictions of other "
        "instructions not scored\n")
    assert parse_table(r.stdout)[1]["instructions"] == ["3"]


def test_per_free_predictions_named_by_r2r_ids_say_so(built_house, tmp_path):
    base, f, entries = built_house
    originals = {e["original_path_id"]: e for e in entries.values()}
    r2r = write_json(tmp_path / "r2r.json", [
        {"instr_id": f"{o}_{k}", "trajectory": steps(e["original_path"])}
        for o, e in originals.items() for k in range(3)])
    r = run(*base, "--results", f["based"], "--results-free", r2r, "-q")
    assert r.exit_code == 0, r.output
    assert parse_table(r.stdout)[1]["per-free"][3] == "100.00"  # SR: every original walked
    r = run(*base, "--results", f["based"], "--results-free", r2r)
    assert ("--results-free names the originals' R2R instructions (<original_path_id>_<k>): "
            "each scored on every episode of its path; 0 predictions of R2R paths without an "
            "episode not scored\n") in r.stderr


def test_both_settings_by_group_table(built_house):
    base, f, _ = built_house
    r = run(*base, "--results", f["based"], "--results-free", f["free"], "--by", "detour")
    assert r.exit_code == 0, r.output
    _, rows = parse_table(r.stdout)
    assert list(rows) == ["per-free", "per-based", "drop",
                          "< 1 m: per-free", "< 1 m: per-based", "< 1 m: drop",
                          "2-4 m: per-free", "2-4 m: per-based", "2-4 m: drop"]
    # path 2 step 1 alone under 1 m: SR 2/3 in both settings; the rest 2/3 and 4/12
    assert [rows[k][0] for k in ("< 1 m: per-free", "2-4 m: per-based")] == ["3", "12"]
    assert rows["< 1 m: drop"][3] == "0.00" and rows["2-4 m: drop"][3] == "33.33"
