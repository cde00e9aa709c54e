"""``evaluate`` and ``pp-r2r eval``: hand-worked scores on the house, errors, real data."""

from __future__ import annotations

import math
import random

import networkx as nx
import orjson
import pytest
from click.testing import CliRunner

from pp_r2r.build import build_dataset
from pp_r2r.cli import cli
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.demo import demo_inputs
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.evaluate import METRICS, evaluate

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan

# The house of conftest plus z, an included viewpoint without neighbours (unit grid, metres):
#
#                           z
#   a --- b --- c --- d --- t
#   |     |     |
#   e --- f --- g
#
# Per-free episode: path a-b-c-d (3 m). Per-based episode: the same path with step 0, (a, b),
# deleted; its perturbation-aware path is a-e-f-b-c-d (5 m).
POSITIONS = dict(HOUSE, z=(3, 1))
PER_FREE = house_entry(1, ["a", "b", "c", "d"])
PER_BASED = house_entry(
    1000000001000, ["a", "e", "f", "b", "c", "d"], distance=5.0, original_path_id=1,
    original_path=["a", "b", "c", "d"], original_distance=3.0,
    perturbation={"step": 0, "deleted_edge": ["a", "b"], "rejoin_index": 1, "rejoin_node": "b",
                  "detour": ["a", "e", "f", "b"], "detour_length": 3.0, "radius": None,
                  "nearest_alternative": math.sqrt(2)},
)

E = math.exp
T1 = ["a", "e", "f", "g", "c"]  # valid everywhere; stops 1 m short of d
T2 = ["a", "b", "c", "d"]  # the original path: along the deleted edge
T3 = ["a"]  # stop


def steps(vps):
    return [[v, 0.0, 0.0] for v in vps]


def cls_value(pc, ref_length, length):
    epl = pc * ref_length
    return pc * epl / (epl + abs(epl - length))


# Path coverage of T1 and of T2 against a-e-f-b-c-d: four reference nodes visited, two 1 m off
# (b and d for T1, e and f for T2), on either graph.
PC1 = (4 + 2 * E(-1 / 3)) / 6
# DTW values by hand: the cheapest warping matches each node of P with nodes of R in order.
EXPECTED = {
    ("per-based", "episode"): {
        # T1: TL 4; NE d(c, d) = 1; d_sg = d(a, d) without (a, b) = 5; DTW = 3 (f-b, g-c, c-d).
        "T1": dict(trajectory_length=4.0, nav_error=1.0, oracle_error=1.0, success=True,
                   oracle_success=True, spl=1.0, spl_gt=1.0, ndtw=E(-3 / 18), sdtw=E(-3 / 18),
                   cls=cls_value(PC1, 5, 4), num_invalid_moves=0, deleted_edge_moves=0),
        # T2: the jump a -> b is charged its detour, 3 m: TL 5; DTW = 2 (a-e, b-f).
        "T2": dict(trajectory_length=5.0, nav_error=0.0, oracle_error=0.0, success=True,
                   oracle_success=True, spl=1.0, spl_gt=1.0, ndtw=E(-2 / 18), sdtw=E(-2 / 18),
                   cls=PC1 * PC1, num_invalid_moves=1, deleted_edge_moves=1),
        # T3: NE 5; DTW = 0 + 1 + 2 + 3 + 4 + 5 = 15; LS = EPL / 2 EPL.
        "T3": dict(trajectory_length=0.0, nav_error=5.0, oracle_error=5.0, success=False,
                   oracle_success=False, spl=0.0, spl_gt=0.0, ndtw=E(-15 / 18), sdtw=0.0,
                   cls=sum(E(-k / 3) for k in range(6)) / 6 / 2, num_invalid_moves=0,
                   deleted_edge_moves=0),
    },
    ("per-based", "full"): {
        # d_sg = 3 on the full graph: SPL = 3 / 4; SPL_gt keeps the 5 m reference path.
        "T1": dict(trajectory_length=4.0, nav_error=1.0, oracle_error=1.0, success=True,
                   oracle_success=True, spl=0.75, spl_gt=1.0, ndtw=E(-3 / 18), sdtw=E(-3 / 18),
                   cls=cls_value(PC1, 5, 4), num_invalid_moves=0, deleted_edge_moves=0),
        # a -> b is a valid 1 m move here: TL 3, still counted as a deleted-edge move.
        "T2": dict(trajectory_length=3.0, nav_error=0.0, oracle_error=0.0, success=True,
                   oracle_success=True, spl=1.0, spl_gt=1.0, ndtw=E(-2 / 18), sdtw=E(-2 / 18),
                   cls=cls_value(PC1, 5, 3), num_invalid_moves=0, deleted_edge_moves=1),
        # NE = d(a, d) = 3 exactly: not a success (strictly below 3 m). DTW = 0+1+2+1+2+3.
        "T3": dict(trajectory_length=0.0, nav_error=3.0, oracle_error=3.0, success=False,
                   oracle_success=False, spl=0.0, spl_gt=0.0, ndtw=E(-9 / 18), sdtw=0.0,
                   cls=(1 + 2 * E(-1 / 3) + 2 * E(-2 / 3) + E(-1)) / 6 / 2,
                   num_invalid_moves=0, deleted_edge_moves=0),
    },
    ("per-free", "episode"): {
        # R = a-b-c-d: DTW = 4 (a-a 0, e-a 1, f-b 1, g-c 1, c-c 0, c-d 1); coverage: a, c
        # visited, b and d 1 m off.
        "T1": dict(trajectory_length=4.0, nav_error=1.0, oracle_error=1.0, success=True,
                   oracle_success=True, spl=0.75, spl_gt=0.75, ndtw=E(-4 / 12), sdtw=E(-4 / 12),
                   cls=cls_value((2 + 2 * E(-1 / 3)) / 4, 3, 4), num_invalid_moves=0,
                   deleted_edge_moves=0),
        "T2": dict(trajectory_length=3.0, nav_error=0.0, oracle_error=0.0, success=True,
                   oracle_success=True, spl=1.0, spl_gt=1.0, ndtw=1.0, sdtw=1.0, cls=1.0,
                   num_invalid_moves=0, deleted_edge_moves=0),
        "T3": dict(trajectory_length=0.0, nav_error=3.0, oracle_error=3.0, success=False,
                   oracle_success=False, spl=0.0, spl_gt=0.0, ndtw=E(-6 / 12), sdtw=0.0,
                   cls=(1 + E(-1 / 3) + E(-2 / 3) + E(-1)) / 4 / 2, num_invalid_moves=0,
                   deleted_edge_moves=0),
    },
}


@pytest.fixture
def house(tmp_path):
    """Connectivity folder, the two split files, and a writer of prediction files."""
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", POSITIONS, HOUSE_EDGES)
    free = write_json(tmp_path / "R2R_val_seen.json", [PER_FREE])
    based = write_json(tmp_path / "PP_val_seen.json", [PER_BASED])
    return conn, free, based


def predictions(entry, trajectories):
    return [{"instr_id": f"{entry['path_id']}_{k}", "trajectory": steps(t)}
            for k, t in enumerate(trajectories)]


@pytest.mark.parametrize("setting, graph", sorted(EXPECTED))
def test_hand_worked_values(house, setting, graph):
    conn, free, based = house
    entry, split = (PER_FREE, free) if setting == "per-free" else (PER_BASED, based)
    r = evaluate(split, results=predictions(entry, [T1, T2, T3]), connectivity=conn, graph=graph)
    for name, rec in zip(["T1", "T2", "T3"], r.episodes):
        assert rec["setting"] == setting
        for key, value in EXPECTED[setting, graph][name].items():
            assert rec[key] == pytest.approx(value, abs=1e-12), (name, key)
    exp = EXPECTED[setting, graph]
    mean = lambda k: sum(float(exp[t][k]) for t in exp) / 3  # noqa: E731
    s = r.summary["metrics"]
    assert s["TL"] == pytest.approx(mean("trajectory_length"), abs=1e-12)
    assert s["NE"] == pytest.approx(mean("nav_error"), abs=1e-12)
    for key, field in [("SR", "success"), ("OSR", "oracle_success"), ("SPL", "spl"),
                       ("SPL_gt", "spl_gt"), ("nDTW", "ndtw"), ("SDTW", "sdtw"), ("CLS", "cls")]:
        assert s[key] == pytest.approx(100 * mean(field), abs=1e-10), key


def test_invalid_move_record(house):
    conn, _, based = house
    r = evaluate(based, results=predictions(PER_BASED, [T2, T1, ["a", "e", "e", "b"]]),
                 connectivity=conn)
    assert r.episodes[0]["invalid_moves"] == [
        {"step": 1, "from": "a", "to": "b", "reason": "deleted_edge"}]
    assert r.episodes[2]["invalid_moves"] == [
        {"step": 3, "from": "e", "to": "b", "reason": "not_neighbour"}]
    assert r.summary["invalid_moves"] == {
        "total": 2, "episodes": 2, "deleted_edge": 1, "not_neighbour": 1}
    assert r.summary["deleted_edge_moves"] == 1


def test_stays_do_not_change_the_path_metrics(house):
    conn, _, based = house
    turning = ["a", "a", "e", "f", "f", "f", "g", "c", "c"]
    r = evaluate(based, results=predictions(PER_BASED, [T1, turning, T1]), connectivity=conn)
    a, b = r.episodes[0], r.episodes[1]
    assert (a["steps"], b["steps"]) == (4, 8) and a["moves"] == b["moves"] == 4
    for key in ("trajectory_length", "nav_error", "spl", "ndtw", "cls"):
        assert a[key] == b[key]


def test_unreachable_viewpoint_is_finite(house):
    # c -> z is a jump to a viewpoint with no path to anything: charged the straight-line
    # distance sqrt(2); NE is |z - d| = 1, but the goal cannot be reached from z: no success.
    conn, free, _ = house
    r = evaluate(free, results=predictions(PER_FREE, [["a", "b", "c", "z"], T2, T2]),
                 connectivity=conn)
    rec = r.episodes[0]
    assert rec["trajectory_length"] == pytest.approx(2 + math.sqrt(2), abs=1e-12)
    assert rec["nav_error"] == 1.0 and rec["goal_reachable"] is False
    assert rec["success"] is False and rec["spl"] == 0.0
    assert rec["oracle_error"] == 1.0 and rec["oracle_success"] is True
    # DTW = 1 (z is matched with d, 1 m); PC: d is 1 m from c.
    assert rec["ndtw"] == pytest.approx(E(-1 / 12), abs=1e-12) and rec["sdtw"] == 0.0
    assert rec["cls"] == pytest.approx(cls_value((3 + E(-1 / 3)) / 4, 3, 2 + math.sqrt(2)),
                                       abs=1e-12)
    assert r.summary["unreachable_goal"] == 1
    assert all(math.isfinite(v) for v in r.summary["metrics"].values())
    assert all(math.isfinite(v) for v in rec.values() if isinstance(v, float))
    preds = write_json(free.parent / "preds.json",
                       predictions(PER_FREE, [["a", "b", "c", "z"], T2, T2]))
    out = run("--dataset", free, "--results", preds, "--connectivity", conn, "--format", "json",
              "--per-episode", free.parent / "per.json")
    text = out.stdout + (free.parent / "per.json").read_text()
    assert out.exit_code == 0 and "NaN" not in text and "Infinity" not in text


@pytest.mark.parametrize("graph", ["episode", "full"])
@pytest.mark.parametrize("which", ["free", "based"])
def test_oracle_and_stop_baselines(house, graph, which):
    conn, free, based = house
    split = free if which == "free" else based
    o = evaluate(split, baseline="oracle", connectivity=conn, graph=graph).summary
    assert o["metrics"]["SR"] == 100.0 and o["metrics"]["NE"] == 0.0
    assert o["metrics"]["SPL_gt"] == 100.0 and o["metrics"]["nDTW"] == 100.0
    assert o["metrics"]["CLS"] == pytest.approx(100.0, abs=1e-12)
    assert o["invalid_moves"]["total"] == 0
    s = evaluate(split, baseline="stop", connectivity=conn, graph=graph).summary
    assert s["metrics"]["TL"] == 0.0 and s["metrics"]["SR"] == 0.0


# ---------------------------------------------------------------------------------- CLI


def run(*args):
    return CliRunner().invoke(cli, ["eval", *map(str, args)])


def test_cli_table_and_json(house, tmp_path):
    conn, _, based = house
    preds = write_json(tmp_path / "preds.json", predictions(PER_BASED, [T1, T2, T3]))
    r = run("--dataset", based, "--results", preds, "--connectivity", conn)
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert lines[0].startswith("| split | setting | graph | episodes | TL | NE | SR | OSR | SPL |")
    assert lines[2].startswith("| val_seen | per-based | episode | 3 | 3.00 | 2.00 | 66.67 |")
    assert lines[2].endswith("| 1 |")
    assert r.stderr == (
        "val_seen (per-based, episode graph): 3 episodes scored, SR 66.67, SPL 66.67; "
        "1 invalid moves in 1 episodes\n")
    r = run("--dataset", based, "--results", preds, "--connectivity", conn, "--format", "json",
            "--graph", "full", "-q")
    assert r.exit_code == 0 and r.stderr == ""
    summary = orjson.loads(r.stdout)
    assert summary["graph"] == "full" and summary["num_episodes"] == 3
    assert list(summary["metrics"]) == sorted(METRICS)
    assert summary["metrics"]["SPL"] == pytest.approx(100 * (0.75 + 1) / 3, abs=1e-10)


def test_cli_per_episode_file(house, tmp_path):
    conn, _, based = house
    preds = write_json(tmp_path / "preds.json", predictions(PER_BASED, [T1, T2, T3]))
    out = tmp_path / "per.json"
    r = run("--dataset", based, "--results", preds, "--connectivity", conn, "--per-episode", out)
    assert r.exit_code == 0
    records = orjson.loads(out.read_bytes())
    assert [x["instr_id"] for x in records] == [f"1000000001000_{k}" for k in range(3)]
    assert records[1]["num_invalid_moves"] == 1
    jl = tmp_path / "per.jsonl"
    assert run("--dataset", based, "--results", preds, "--connectivity", conn,
               "--per-episode", jl).exit_code == 0
    assert [orjson.loads(x) for x in jl.read_bytes().splitlines()] == records


def test_cli_strict(house, tmp_path):
    conn, _, based = house
    preds = write_json(tmp_path / "preds.json", predictions(PER_BASED, [T1, T2, T3]))
    r = run("--dataset", based, "--results", preds, "--connectivity", conn, "--strict", "-q")
    assert r.exit_code == 1
    assert r.stdout.startswith("| split |")
    assert r.stderr == (
        "Error: 1 invalid moves in 1 episodes (1 along deleted edges) - --strict allows none\n")
    ok = write_json(tmp_path / "ok.json", predictions(PER_BASED, [T1, T1, T3]))
    assert run("--dataset", based, "--results", ok, "--connectivity", conn,
               "--strict").exit_code == 0


def test_cli_oracle_on_a_dataset_directory(house_inputs, tmp_path):
    conn, files = house_inputs
    d = build_dataset(conn, [parse_annotation_arg(str(f)) for f in files], tmp_path / "out",
                      radius="none").directory
    for graph in ("episode", "full"):
        r = run("--dataset", d, "--split", "train", "--oracle", "--connectivity", conn,
                "--graph", graph, "--format", "json")
        assert r.exit_code == 0, r.output
        s = orjson.loads(r.stdout)
        assert (s["metrics"]["SR"], s["metrics"]["NE"], s["num_episodes"]) == (100.0, 0.0, 12)
        assert s["setting"] == "per-based" and s["file"] == str(d / "R2R_train.json")
    r = run("--dataset", d, "--split", "val_unseen", "--oracle", "--connectivity", conn)
    assert r.exit_code == 1
    assert r.stderr == (
        f"Error: {d / 'manifest.json'}: no split named 'val_unseen' - the splits are: "
        "train, val_seen\n")


def test_cli_demo_needs_no_connectivity(tmp_path):
    conn, sources = demo_inputs()
    d = build_dataset(conn, sources, tmp_path / "out", radius="mean", name="demo").directory
    r = run("--dataset", d, "--split", "val_seen", "--oracle", "--format", "json", "-q")
    assert r.exit_code == 0, r.output
    s = orjson.loads(r.stdout)
    assert s["metrics"]["SR"] == 100.0 and s["metrics"]["NE"] == 0.0


def test_cli_connectivity_must_match_the_manifest(house_inputs, tmp_path):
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
    ],
)
def test_cli_usage_errors(house, args, message):
    conn, _, based = house
    r = run("--dataset", based, "--connectivity", conn, *args)
    assert r.exit_code == 2 and r.stderr.endswith(f"Error: {message}\n")


def test_cli_directory_needs_split_and_plain_file_needs_connectivity(house, tmp_path):
    conn, _, based = house
    (tmp_path / "ds").mkdir()
    r = run("--dataset", tmp_path / "ds", "--oracle", "--connectivity", conn)
    assert r.exit_code == 2
    assert r.stderr.endswith("Error: Missing option '--split' (needed with a dataset directory).\n")
    r = run("--dataset", based, "--oracle")
    assert r.exit_code == 2
    assert "Missing option '--connectivity'" in r.stderr


def bad_prediction_cases():
    good = predictions(PER_BASED, [T1, T1, T1])
    yield "missing", good[:2], "1 of 3 instructions of split val_seen have no prediction: " \
        "1000000001000_2"
    yield "unknown", good + [{"instr_id": "7_0", "trajectory": steps(T1)}], \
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
def test_cli_bad_predictions(house, tmp_path, case):
    _, items, message = case
    conn, _, based = house
    preds = write_json(tmp_path / "preds.json", items)
    out = tmp_path / "per.json"
    r = run("--dataset", based, "--results", preds, "--connectivity", conn, "--per-episode", out)
    assert r.exit_code == 1
    assert r.stderr == f"Error: {preds}: {message.format(split=based)}\n"
    assert not out.exists() and [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_cli_missing_results_file(house, tmp_path):
    conn, _, based = house
    r = run("--dataset", based, "--results", tmp_path / "nope.json", "--connectivity", conn)
    assert r.exit_code == 1 and r.stderr == f"Error: {tmp_path / 'nope.json'}: file not found\n"


@pytest.mark.parametrize(
    "change, message",
    [
        ({"perturbation": {"deleted_edge": ["a", "c"]}},
         "field 'perturbation.deleted_edge': (a, c) is not an edge of scan house"),
        ({"perturbation": {"deleted_edge": ["a"]}},
         "field 'perturbation.deleted_edge' is missing or not a pair of viewpoint ids"),
        ({"path": ["a", "b", "c", "d"]},
         "field 'path[1]': b is not a navigable neighbour of path[0] a in the episode's graph "
         "of scan house (it is the deleted edge)"),
        ({"path": ["a", "q"]}, "field 'path[1]': q is not a viewpoint of scan house"),
        ({"instructions": "go"}, "field 'instructions' is missing or not a list"),
    ],
)
def test_cli_bad_dataset_entries(house, tmp_path, change, message):
    conn, _, _ = house
    split = write_json(tmp_path / "bad_val_seen.json", [dict(PER_BASED, **change)])
    r = run("--dataset", split, "--oracle", "--connectivity", conn)
    assert r.exit_code == 1
    assert r.stderr == f"Error: {split}: entry 0 (path_id 1000000001000): {message}\n"


def test_cli_help_lists_every_option():
    r = CliRunner().invoke(cli, ["eval", "--help"])
    assert r.exit_code == 0
    for option in ("--dataset", "--split", "--results", "--oracle", "--stop", "--connectivity",
                   "--graph", "--format", "--per-episode", "--strict"):
        assert option in r.stdout


# ------------------------------------------------------------------------------ real data


@pytest.fixture(scope="module")
def real_pp(real_data, tmp_path_factory):
    files = [parse_annotation_arg(str(real_data / "R2R" / f"R2R_{s}.json"))
             for s in ("val_seen", "val_unseen")]
    out = tmp_path_factory.mktemp("pp")
    return build_dataset(real_data / "connectivity", files, out, radius="none").directory


@pytest.mark.realdata
@pytest.mark.parametrize("graph", ["episode", "full"])
def test_real_val_unseen_oracle(real_data, real_pp, graph):
    conn = real_data / "connectivity"
    for dataset, split in ((real_pp, "val_unseen"), (real_data / "R2R" / "R2R_val_unseen.json",
                                                     None)):
        s = evaluate(dataset, split, baseline="oracle", connectivity=conn, graph=graph).summary
        assert s["metrics"]["SR"] == 100.0 and s["metrics"]["NE"] == 0.0
        assert s["metrics"]["nDTW"] == 100.0 and s["invalid_moves"]["total"] == 0
        assert s["num_episodes"] == (3012 * 3 if split else 2349)


# The independent implementation: networkx and plain loops, sharing no code with pp_r2r.


def independent_scores(G, entry, vps, cut):
    H = G.copy()
    if cut:
        H.remove_edge(*entry["perturbation"]["deleted_edge"])
    rows = {}

    def d(a, b):
        if a not in rows:
            rows[a] = nx.single_source_dijkstra_path_length(H, a, weight="weight")
        return rows[a][b]

    P = [v for i, v in enumerate(vps) if i == 0 or v != vps[i - 1]]
    R = entry["path"]
    goal = R[-1]
    tl = sum(H[a][b]["weight"] if H.has_edge(a, b) else d(a, b) for a, b in zip(P, P[1:]))
    invalid = sum(not H.has_edge(a, b) for a, b in zip(P, P[1:]))
    ne = d(P[-1], goal)
    oe = min(d(p, goal) for p in P)
    sr = ne < 3.0
    d_sg = d(R[0], goal)
    l_gt = sum(H[a][b]["weight"] for a, b in zip(R, R[1:]))
    table = [[math.inf] * (len(R) + 1) for _ in range(len(P) + 1)]
    table[0][0] = 0.0
    for i in range(1, len(P) + 1):
        for j in range(1, len(R) + 1):
            table[i][j] = d(P[i - 1], R[j - 1]) + min(
                table[i - 1][j], table[i][j - 1], table[i - 1][j - 1])
    ndtw = math.exp(-table[-1][-1] / (3.0 * len(R)))
    pc = sum(math.exp(-min(d(r, p) for p in P) / 3.0) for r in R) / len(R)
    epl = pc * l_gt
    return {
        "trajectory_length": tl, "nav_error": ne, "oracle_error": oe, "success": sr,
        "oracle_success": oe < 3.0, "spl": sr * d_sg / max(tl, d_sg),
        "spl_gt": sr * l_gt / max(tl, l_gt), "ndtw": ndtw, "sdtw": sr * ndtw,
        "cls": pc * epl / (epl + abs(epl - tl)), "num_invalid_moves": invalid,
    }


def make_trajectories(G, entry, rng):
    """Shortest on the full graph, shortest avoiding the deleted edge, and a random walk."""
    H = G.copy()
    if "perturbation" in entry:
        H.remove_edge(*entry["perturbation"]["deleted_edge"])
    start, goal = entry["path"][0], entry["path"][-1]
    walk = [start]
    for _ in range(rng.randint(0, 12)):
        here = walk[-1]
        x = rng.random()
        if x < 0.15:
            walk.append(here)  # turn in place
        elif x < 0.25:
            walk.append(rng.choice(sorted(nx.node_connected_component(H, here))))  # a jump
        elif x < 0.35 and "perturbation" in entry and here in entry["perturbation"]["deleted_edge"]:
            u, v = entry["perturbation"]["deleted_edge"]
            walk.append(v if here == u else u)  # along the deleted edge
        else:
            walk.append(rng.choice(sorted(H[here])))
    return [nx.dijkstra_path(G, start, goal), nx.dijkstra_path(H, start, goal), walk]


@pytest.mark.realdata
@pytest.mark.parametrize("kind, graph", [("pp", "episode"), ("pp", "full"), ("r2r", "episode")])
def test_real_val_seen_against_independent_implementation(real_data, real_pp, tmp_path, kind,
                                                           graph):
    rng = random.Random(f"{kind}-{graph}")
    source = (real_pp / "R2R_val_seen.json" if kind == "pp"
              else real_data / "R2R" / "R2R_val_seen.json")
    entries = rng.sample(orjson.loads(source.read_bytes()), 100 if kind == "pp" else 60)
    split = write_json(tmp_path / "R2R_val_seen.json", entries)
    store = ConnectivityStore(real_data / "connectivity")
    preds, expected = [], []
    for entry in entries:
        G = store.graph(entry["scan"])
        trajs = make_trajectories(G, entry, rng)
        for k in range(len(entry["instructions"])):
            vps = trajs[k % 3]
            preds.append({"instr_id": f"{entry['path_id']}_{k}",
                          "trajectory": [[v, rng.uniform(0, 6.28), 0.0] for v in vps]})
            expected.append(independent_scores(G, entry, vps, kind == "pp" and graph == "episode"))
    r = evaluate(split, results=preds, connectivity=real_data / "connectivity", graph=graph)
    assert len(r.episodes) == len(expected)
    assert sum(x["num_invalid_moves"] for x in expected) > 0  # jumps were exercised
    for rec, exp in zip(r.episodes, expected):
        for key, value in exp.items():
            assert rec[key] == pytest.approx(value, abs=1e-9), (rec["instr_id"], key)
    n = len(expected)
    means = {k: sum(float(e[k]) for e in expected) / n for k in expected[0]}
    m = r.summary["metrics"]
    assert m["TL"] == pytest.approx(means["trajectory_length"], abs=1e-9)
    assert m["NE"] == pytest.approx(means["nav_error"], abs=1e-9)
    for key, field in [("SR", "success"), ("OSR", "oracle_success"), ("SPL", "spl"),
                       ("SPL_gt", "spl_gt"), ("nDTW", "ndtw"), ("SDTW", "sdtw"), ("CLS", "cls")]:
        assert m[key] == pytest.approx(100 * means[field], abs=1e-7), key
