"""``evaluate`` and ``pp-r2r eval`` on entries with several deleted edges (``--deletions K``):
hand-worked scores on the house, every ground-truth policy, input errors, real data.

The house of ``conftest.py`` (unit grid, metres)::

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

Path 1 = a-b-c-d with steps 0 (a, b) and 1 (b, c) deleted. The graph left, G', is the tree
a-e-f-b, f-g-c-d(-t), so its distances are read off it: from a, e 1, f 2, b 3, g 3, c 4, d 5.

* ``rejoin`` (and ``local-detour``, the same here): at a the nearest of b, c, d is b (a-e-f-b,
  3 m); at b the nearest of c, d is c (b-f-g-c, 3 m); R = a-e-f-b-f-g-c-d, 7 m, 2 detours.
* ``replan``: a-e-f-g-c-d to the goal, 5 m, one detour that passes the cut at step 1.

The shortest start-goal distance in G' is 5 m (a-e-f-g-c-d), on the full graph 3 m (a-b-c-d).
"""

from __future__ import annotations

import math
import random

import networkx as nx
import orjson
import pytest
from click.testing import CliRunner

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan
from pp_r2r.build import build_dataset
from pp_r2r.cli import cli
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.evaluate import evaluate, render_table

E = math.exp
ORIGINAL = ["a", "b", "c", "d"]
REJOIN_PATH = ["a", "e", "f", "b", "f", "g", "c", "d"]
REPLAN_PATH = ["a", "e", "f", "g", "c", "d"]
INSTRUCTIONS = ["one", "two", "three", "four", "five"]


def plural(policy, detours):
    return {"steps": [0, 1], "deleted_edges": [["a", "b"], ["b", "c"]],
            "nearest_alternatives": [math.sqrt(2), math.sqrt(2)], "radius": None,
            "policy": policy, "detours": detours}


REJOIN = house_entry(
    1000001000000, REJOIN_PATH, distance=7.0, original_path_id=1, original_path=ORIGINAL,
    original_distance=3.0, instructions=INSTRUCTIONS,
    perturbation=plural("rejoin", [
        {"step": 0, "rejoin_index": 1, "rejoin_node": "b", "path": ["a", "e", "f", "b"],
         "length": 3.0},
        {"step": 1, "rejoin_index": 2, "rejoin_node": "c", "path": ["b", "f", "g", "c"],
         "length": 3.0},
    ]),
)
REPLAN = house_entry(
    1000001000000, REPLAN_PATH, distance=5.0, original_path_id=1, original_path=ORIGINAL,
    original_distance=3.0, instructions=INSTRUCTIONS,
    perturbation=plural("replan", [
        {"step": 0, "rejoin_index": 3, "rejoin_node": "d", "path": REPLAN_PATH, "length": 5.0},
    ]),
)
# The paper's one-deletion form: step 0 deleted, R = a-e-f-b-c-d.
SINGLE = house_entry(
    1000000001000, ["a", "e", "f", "b", "c", "d"], distance=5.0, original_path_id=1,
    original_path=ORIGINAL, original_distance=3.0,
    perturbation={"step": 0, "deleted_edge": ["a", "b"], "rejoin_index": 1, "rejoin_node": "b",
                  "detour": ["a", "e", "f", "b"], "detour_length": 3.0, "radius": None,
                  "nearest_alternative": math.sqrt(2)},
)

# Five trajectories, one per instruction.
TRAJ = {
    "gt": REJOIN_PATH,                     # the rejoin ground truth
    "original": ORIGINAL,                  # along both deleted edges
    "short": REPLAN_PATH,                  # the shortest path in G'
    "second": ["a", "e", "f", "b", "c", "d"],  # detour 0, then along the second deleted edge
    "stop": ["a"],
}


def cls_value(pc, ref_length, length):
    epl = pc * ref_length
    return pc * epl / (epl + abs(epl - length))


# Path coverage against R = a-e-f-b-f-g-c-d (8 nodes): the nodes P visits count 1, a node 1 m
# from P counts e^(-1/3).
PC_ORIGINAL = (4 + 4 * E(-1 / 3)) / 8  # e, f, f, g are 1 m off a-b-c-d
PC_ONE_OFF = (7 + E(-1 / 3)) / 8  # short misses b (1 m from f), second misses g (1 m from c)
# stop: d(a, r) = 0, 1, 2, 3, 2, 3, 4, 5 along R
PC_STOP = (1 + E(-1 / 3) + 2 * E(-2 / 3) + 2 * E(-1) + E(-4 / 3) + E(-5 / 3)) / 8

EXPECTED_REJOIN = {
    # The reference itself: 7 m against the 5 m shortest path.
    "gt": dict(trajectory_length=7.0, nav_error=0.0, oracle_error=0.0, success=True,
               oracle_success=True, spl=5 / 7, spl_gt=1.0, ndtw=1.0, sdtw=1.0, cls=1.0,
               num_invalid_moves=0, deleted_edge_moves=0),
    # a -> b and b -> c are invalid, each charged its G' distance, 3 m; c -> d 1 m: TL 7.
    # DTW = 4: a-a 0, a-e 1, b-f 1, b-b 0, b-f 1, c-g 1, c-c 0, d-d 0; |R| = 8, so / 24.
    "original": dict(trajectory_length=7.0, nav_error=0.0, oracle_error=0.0, success=True,
                     oracle_success=True, spl=5 / 7, spl_gt=1.0, ndtw=E(-4 / 24),
                     sdtw=E(-4 / 24), cls=cls_value(PC_ORIGINAL, 7, 7), num_invalid_moves=2,
                     deleted_edge_moves=2),
    # TL 5 = d_sg: SPL 1; SPL_gt = 7 / max(5, 7) = 1. DTW = 1 (b matched with f).
    "short": dict(trajectory_length=5.0, nav_error=0.0, oracle_error=0.0, success=True,
                  oracle_success=True, spl=1.0, spl_gt=1.0, ndtw=E(-1 / 24), sdtw=E(-1 / 24),
                  cls=cls_value(PC_ONE_OFF, 7, 5), num_invalid_moves=0, deleted_edge_moves=0),
    # a-e-f-b valid (3 m), b -> c invalid (3 m), c -> d: TL 7. DTW = 2 (b-f, c-g).
    "second": dict(trajectory_length=7.0, nav_error=0.0, oracle_error=0.0, success=True,
                   oracle_success=True, spl=5 / 7, spl_gt=1.0, ndtw=E(-2 / 24),
                   sdtw=E(-2 / 24), cls=cls_value(PC_ONE_OFF, 7, 7), num_invalid_moves=1,
                   deleted_edge_moves=1),
    # NE = d'(a, d) = 5; DTW = 0 + 1 + 2 + 3 + 2 + 3 + 4 + 5 = 20; LS = EPL / 2 EPL.
    "stop": dict(trajectory_length=0.0, nav_error=5.0, oracle_error=5.0, success=False,
                 oracle_success=False, spl=0.0, spl_gt=0.0, ndtw=E(-20 / 24), sdtw=0.0,
                 cls=PC_STOP / 2, num_invalid_moves=0, deleted_edge_moves=0),
}
# On the full graph the deleted edges are walkable (1 m each) and d_sg = 3.
EXPECTED_REJOIN_FULL = {
    "gt": dict(trajectory_length=7.0, nav_error=0.0, success=True, spl=3 / 7, spl_gt=1.0,
               num_invalid_moves=0, deleted_edge_moves=0),
    "original": dict(trajectory_length=3.0, nav_error=0.0, success=True, spl=1.0, spl_gt=1.0,
                     num_invalid_moves=0, deleted_edge_moves=2),
    "short": dict(trajectory_length=5.0, nav_error=0.0, success=True, spl=3 / 5, spl_gt=1.0,
                  num_invalid_moves=0, deleted_edge_moves=0),
    "second": dict(trajectory_length=5.0, nav_error=0.0, success=True, spl=3 / 5, spl_gt=1.0,
                   num_invalid_moves=0, deleted_edge_moves=1),
    # NE = 3 exactly: not below 3 m.
    "stop": dict(trajectory_length=0.0, nav_error=3.0, success=False, spl=0.0, spl_gt=0.0,
                 num_invalid_moves=0, deleted_edge_moves=0),
}
# replan: R = a-e-f-g-c-d (5 m) on the same G'; only the reference changes.
EXPECTED_REPLAN = {
    "gt": dict(trajectory_length=7.0, spl=5 / 7, spl_gt=5 / 7, num_invalid_moves=0),
    # TL 7 as above; DTW against a-e-f-g-c-d = 3 (a-e, b-f, c-g); |R| = 6, so / 18.
    "original": dict(trajectory_length=7.0, spl=5 / 7, spl_gt=5 / 7, ndtw=E(-3 / 18),
                     num_invalid_moves=2, deleted_edge_moves=2),
    "short": dict(trajectory_length=5.0, spl=1.0, spl_gt=1.0, ndtw=1.0, cls=1.0,
                  num_invalid_moves=0),
    "second": dict(trajectory_length=7.0, spl=5 / 7, spl_gt=5 / 7, num_invalid_moves=1,
                   deleted_edge_moves=1),
    "stop": dict(nav_error=5.0, success=False, ndtw=E(-15 / 18)),  # DTW 0+1+2+3+4+5
}


def steps(vps):
    return [[v, 0.0, 0.0] for v in vps]


def predictions(entry, names=tuple(TRAJ)):
    return [{"instr_id": f"{entry['path_id']}_{k}", "trajectory": steps(TRAJ[n])}
            for k, n in enumerate(names)]


@pytest.fixture
def conn(tmp_path):
    folder = tmp_path / "connectivity"
    write_scan(folder, "house", HOUSE, HOUSE_EDGES)
    return folder


def run(*args):
    return CliRunner().invoke(cli, ["eval", *map(str, args)])


@pytest.mark.parametrize("entry, graph, expected", [
    (REJOIN, "episode", EXPECTED_REJOIN),
    (REJOIN, "full", EXPECTED_REJOIN_FULL),
    (REPLAN, "episode", EXPECTED_REPLAN),
], ids=["rejoin-episode", "rejoin-full", "replan-episode"])
def test_hand_worked_values(conn, tmp_path, entry, graph, expected):
    split = write_json(tmp_path / "PP_val_seen.json", [entry])
    r = evaluate(split, results=predictions(entry), connectivity=conn, graph=graph)
    detours = len(entry["perturbation"]["detours"])
    for name, rec in zip(TRAJ, r.episodes):
        assert rec["setting"] == "per-based"
        assert (rec["deletions"], rec["detours"]) == (2, detours)
        for key, value in expected[name].items():
            assert rec[key] == pytest.approx(value, abs=1e-12), (name, key)
    s = r.summary
    if graph == "episode":
        m = lambda k: sum(float(x[k]) for x in expected.values()) / 5  # noqa: E731
        if entry is REJOIN:  # every value above is given
            assert s["metrics"]["TL"] == pytest.approx(m("trajectory_length"), abs=1e-12)
            assert s["metrics"]["SR"] == pytest.approx(100 * m("success"), abs=1e-10)
            assert s["metrics"]["SPL"] == pytest.approx(100 * m("spl"), abs=1e-10)
            assert s["metrics"]["nDTW"] == pytest.approx(100 * m("ndtw"), abs=1e-10)
            assert s["metrics"]["CLS"] == pytest.approx(100 * m("cls"), abs=1e-10)
        # two moves along deleted edge 0 or 1 in "original", one in "second"
        assert s["invalid_moves"] == {"total": 3, "episodes": 2, "deleted_edge": 3,
                                      "not_neighbour": 0}
    else:
        assert s["invalid_moves"]["total"] == 0
    assert s["deleted_edge_moves"] == 3
    (group,) = s["groups"]
    assert (group["deletions"], group["detours"], group["num_episodes"]) == (2, detours, 5)
    assert group["metrics"] == s["metrics"]
    assert group["invalid_moves"] == s["invalid_moves"]["total"]


def test_a_move_along_either_deleted_edge_is_recorded(conn, tmp_path):
    split = write_json(tmp_path / "PP_val_seen.json", [REJOIN])
    back = ["a", "e", "f", "b", "f", "g", "c", "b", "c", "d"]  # c -> b: edge 1, reversed
    r = evaluate(split, connectivity=conn, results=predictions(REJOIN)[:4] + [
        {"instr_id": f"{REJOIN['path_id']}_4", "trajectory": steps(back)}])
    assert r.episodes[1]["invalid_moves"] == [
        {"step": 1, "from": "a", "to": "b", "reason": "deleted_edge"},
        {"step": 2, "from": "b", "to": "c", "reason": "deleted_edge"}]
    assert r.episodes[3]["invalid_moves"] == [
        {"step": 4, "from": "b", "to": "c", "reason": "deleted_edge"}]
    assert r.episodes[4]["invalid_moves"] == [
        {"step": 7, "from": "c", "to": "b", "reason": "deleted_edge"},
        {"step": 8, "from": "b", "to": "c", "reason": "deleted_edge"}]
    # 6 m along R to c, c -> b and b -> c charged 3 m each, c -> d 1 m
    assert r.episodes[4]["trajectory_length"] == pytest.approx(13.0, abs=1e-12)


def test_groups_split_a_mixed_split_by_k_and_detours(conn, tmp_path):
    three = SINGLE["instructions"]
    entries = [dict(SINGLE, path_id=11), dict(REJOIN, path_id=12, instructions=three),
               dict(REPLAN, path_id=13, instructions=three)]
    split = write_json(tmp_path / "PP_val_seen.json", entries)
    preds = [p for e in entries for p in predictions(e, ["original", "short", "stop"])]
    r = evaluate(split, results=preds, connectivity=conn)
    assert "deletions" not in r.episodes[0]  # the one-deletion entry's records are as before
    groups = r.summary["groups"]
    assert [(g["deletions"], g["detours"], g["num_episodes"]) for g in groups] == [
        (1, 1, 3), (2, 1, 3), (2, 2, 3)]
    # the original path walks the single deleted edge once, the two deleted edges twice
    assert [g["deleted_edge_moves"] for g in groups] == [1, 2, 2]
    for g, pid in zip(groups, (11, 13, 12)):
        recs = [x for x in r.episodes if x["path_id"] == pid]
        assert g["metrics"]["TL"] == pytest.approx(
            sum(x["trajectory_length"] for x in recs) / 3, abs=1e-12)
        assert g["metrics"]["SPL_gt"] == pytest.approx(
            100 * sum(x["spl_gt"] for x in recs) / 3, abs=1e-10)
    rows = render_table(r.summary).splitlines()
    assert len(rows) == 6
    assert rows[3].startswith("| val_seen | per-based, K 1, 1 detour | episode | 3 |")
    assert rows[5].startswith("| val_seen | per-based, K 2, 2 detours | episode | 3 |")


def test_one_deletion_splits_have_no_groups(conn, tmp_path):
    split = write_json(tmp_path / "PP_val_seen.json", [SINGLE])
    s = evaluate(split, baseline="oracle", connectivity=conn).summary
    assert "groups" not in s and len(render_table(s).splitlines()) == 3


@pytest.mark.parametrize("policy", ["rejoin", "local-detour", "replan"])
def test_every_policy_of_a_house_build(house_inputs, tmp_path, policy):
    """Built with --deletions 2: the ground truth is the hand-derived path, the oracle scores
    100 % with no invalid move, and walking the original path meets every deleted edge."""
    conn, files = house_inputs
    d = build_dataset(conn, [parse_annotation_arg(str(f)) for f in files], tmp_path / "out",
                      radius="none", deletions=2, gt_policy=policy).directory
    entries = orjson.loads((d / "R2R_train.json").read_bytes())
    (one,) = [e for e in entries if e["original_path_id"] == 1]
    assert one["path"] == (REPLAN_PATH if policy == "replan" else REJOIN_PATH)
    for graph in ("episode", "full"):
        s = evaluate(d, "train", baseline="oracle", connectivity=conn, graph=graph).summary
        assert (s["metrics"]["SR"], s["metrics"]["NE"], s["metrics"]["SPL_gt"]) == (
            100.0, 0.0, 100.0)
        assert s["invalid_moves"]["total"] == 0 and s["deleted_edge_moves"] == 0
        assert sum(g["num_episodes"] for g in s["groups"]) == s["num_episodes"]
    preds = [{"instr_id": f"{e['path_id']}_{k}", "trajectory": steps(e["original_path"])}
             for e in entries for k in range(len(e["instructions"]))]
    r = evaluate(d, "train", results=preds, connectivity=conn)
    for rec in r.episodes:
        e = next(x for x in entries if x["path_id"] == rec["path_id"])
        cut = [frozenset(x) for x in e["perturbation"]["deleted_edges"]]
        walked = sum(frozenset(s) in cut for s in zip(e["original_path"], e["original_path"][1:]))
        assert walked == 2
        assert rec["num_invalid_moves"] == rec["deleted_edge_moves"] == 2
        assert {m["reason"] for m in rec["invalid_moves"]} == {"deleted_edge"}
        assert rec["success"] and rec["nav_error"] == 0.0


@pytest.mark.parametrize(
    "change, message",
    [
        ({"deleted_edges": [["a", "b"], ["b", "zz"]]},
         "field 'perturbation.deleted_edges[1][1]': zz is not a viewpoint of scan house"),
        ({"deleted_edges": [["a", "b"], ["a", "c"]]},
         "field 'perturbation.deleted_edges[1]': (a, c) is not an edge of scan house"),
        ({"deleted_edges": [["a", "b"], ["b"]]},
         "field 'perturbation.deleted_edges[1]' is not a pair of viewpoint ids"),
        ({"deleted_edges": [["a", "b"], ["b", "a"]]},
         "field 'perturbation.deleted_edges[1]': (b, a) repeats perturbation.deleted_edges[0]"),
        ({"deleted_edges": []},
         "field 'perturbation.deleted_edges' is missing or not a non-empty list of pairs of "
         "viewpoint ids"),
        ({"deleted_edges": None},
         "field 'perturbation.deleted_edges' is missing or not a non-empty list of pairs of "
         "viewpoint ids"),
        ({"detours": None}, "field 'perturbation.detours' is missing or not a list"),
        # the path walks edge 1 (b, c): a-e-f-b-c-d
        ({"path": ["a", "e", "f", "b", "c", "d"]},
         "field 'path[4]': c is not a navigable neighbour of path[3] b in the episode's graph "
         "of scan house (it is the deleted edge perturbation.deleted_edges[1])"),
    ],
)
def test_bad_plural_entries_name_the_field(conn, tmp_path, change, message):
    entry = dict(REJOIN, perturbation=dict(REJOIN["perturbation"]))
    if "path" in change:
        entry["path"] = change["path"]
    else:
        entry["perturbation"].update(change)
    split = write_json(tmp_path / "bad_val_seen.json", [entry])
    r = run("--dataset", split, "--oracle", "--connectivity", conn)
    assert r.exit_code == 1
    assert r.stderr == f"Error: {split}: entry 0 (path_id 1000001000000): {message}\n"


def test_cli_reports_the_groups(conn, tmp_path):
    split = write_json(tmp_path / "PP_val_seen.json", [REJOIN])
    preds = write_json(tmp_path / "preds.json", predictions(REJOIN))
    r = run("--dataset", split, "--results", preds, "--connectivity", conn, "-q")
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    # TL (7 + 7 + 5 + 7 + 0) / 5 = 5.2; NE 5 / 5 = 1; SR 4 of 5
    assert lines[2].startswith("| val_seen | per-based | episode | 5 | 5.20 | 1.00 | 80.00 |")
    assert lines[3].startswith("| val_seen | per-based, K 2, 2 detours | episode | 5 | 5.20 |")
    assert lines[3].endswith("| 3 |")
    per = tmp_path / "per.jsonl"
    assert run("--dataset", split, "--results", preds, "--connectivity", conn, "-q",
               "--per-episode", per).exit_code == 0
    records = [orjson.loads(x) for x in per.read_bytes().splitlines()]
    assert [(x["deletions"], x["detours"]) for x in records] == [(2, 2)] * 5


# ------------------------------------------------------------------------------ real data


@pytest.fixture(scope="module")
def real_k2(real_data, tmp_path_factory):
    """val_seen built with --deletions 2, one dataset per policy."""
    src = [parse_annotation_arg(str(real_data / "R2R" / "R2R_val_seen.json"))]
    out = tmp_path_factory.mktemp("k2")
    return {
        policy: build_dataset(real_data / "connectivity", src, out / policy, radius="none",
                              deletions=2, gt_policy=policy).directory
        for policy in ("rejoin", "local-detour", "replan")
    }


@pytest.mark.realdata
@pytest.mark.parametrize("policy", ["rejoin", "local-detour", "replan"])
def test_real_k2_ground_truth_paths_score_full_marks(real_data, real_k2, tmp_path, policy):
    d = real_k2[policy]
    entries = orjson.loads((d / "R2R_val_seen.json").read_bytes())
    assert entries and all(len(e["perturbation"]["deleted_edges"]) == 2 for e in entries)
    preds = write_json(tmp_path / "gt.json", [
        {"instr_id": f"{e['path_id']}_{k}", "trajectory": steps(e["path"])}
        for e in entries for k in range(len(e["instructions"]))])
    # the deleted edges do not depend on the policy (only the ground truth does), so the
    # full graph is scored for one policy
    for graph in ("episode", "full") if policy == "rejoin" else ("episode",):
        s = evaluate(d, "val_seen", preds, connectivity=real_data / "connectivity",
                     graph=graph).summary
        m = s["metrics"]
        assert (m["SR"], m["NE"], m["SPL_gt"], m["nDTW"]) == (100.0, 0.0, 100.0, 100.0)
        assert s["invalid_moves"]["total"] == 0 and s["deleted_edge_moves"] == 0
        assert s["num_episodes"] == sum(len(e["instructions"]) for e in entries)
        want: dict = {}
        for e in entries:
            key = (2, len(e["perturbation"]["detours"]))
            want[key] = want.get(key, 0) + len(e["instructions"])
        assert {(g["deletions"], g["detours"]): g["num_episodes"] for g in s["groups"]} == want
        if policy == "replan":
            assert list(want) == [(2, 1)]


@pytest.mark.realdata
def test_real_k2_original_path_walks_the_deleted_edges(real_data, real_k2, tmp_path):
    """Every move along one of the deleted edges is an invalid ``deleted_edge`` move, charged
    its shortest-path distance in the scan graph without both edges (networkx, on a sample).
    The deleted edges of a set do not depend on the policy: ``rejoin`` stands for all."""
    d = real_k2["rejoin"]
    entries = orjson.loads((d / "R2R_val_seen.json").read_bytes())
    preds = write_json(tmp_path / "orig.json", [
        {"instr_id": f"{e['path_id']}_{k}", "trajectory": steps(e["original_path"])}
        for e in entries for k in range(len(e["instructions"]))])
    conn = real_data / "connectivity"
    r = evaluate(d, "val_seen", preds, connectivity=conn)
    by_id = {e["path_id"]: e for e in entries}
    total = 0
    for rec in r.episodes:
        e = by_id[rec["path_id"]]
        cut = {frozenset(x) for x in e["perturbation"]["deleted_edges"]}
        p = e["original_path"]
        moves = [{"step": k + 1, "from": a, "to": b, "reason": "deleted_edge"}
                 for k, (a, b) in enumerate(zip(p, p[1:])) if frozenset((a, b)) in cut]
        assert len(moves) >= 2  # both deleted edges are steps of the original path
        assert rec["invalid_moves"] == moves and rec["deleted_edge_moves"] == len(moves)
        assert rec["success"] and rec["nav_error"] == 0.0
        total += len(moves)
    s = r.summary
    assert s["invalid_moves"] == {"total": total, "episodes": len(r.episodes),
                                  "deleted_edge": total, "not_neighbour": 0}
    assert s["deleted_edge_moves"] == total
    store = ConnectivityStore(conn)
    for e in random.Random(0).sample(entries, 60):
        H = store.graph(e["scan"]).copy()
        H.remove_edges_from(e["perturbation"]["deleted_edges"])
        p = e["original_path"]
        tl = sum(H[a][b]["weight"] if H.has_edge(a, b)
                 else nx.dijkstra_path_length(H, a, b, weight="weight") for a, b in zip(p, p[1:]))
        rec = next(x for x in r.episodes if x["path_id"] == e["path_id"])
        assert rec["trajectory_length"] == pytest.approx(tl, abs=1e-9)
        assert rec["shortest_distance"] == pytest.approx(
            nx.dijkstra_path_length(H, p[0], p[-1], weight="weight"), abs=1e-9)
        assert rec["reference_length"] == pytest.approx(e["distance"], abs=1e-6)
    # on the full graph the same walk is valid, and still counted along the deleted edges
    f = evaluate(d, "val_seen", preds, connectivity=conn, graph="full").summary
    assert f["invalid_moves"]["total"] == 0 and f["deleted_edge_moves"] == total
    assert f["metrics"]["SR"] == 100.0
