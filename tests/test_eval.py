"""``pp_r2r.evaluate.evaluate`` and ``pp_r2r.core.scoring`` on the hand-drawn house: scores
worked out by hand for a per-free entry and for entries with one and with two deleted edges
(``K = 1``, the paper's PP-R2R, is the general case's first value), invalid moves, groups,
baselines and malformed entries.

The house of ``conftest.py`` plus ``z``, an included viewpoint without neighbours (unit grid,
metres)::

                          z
    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

Path 1 = a-b-c-d (3 m).

* ``PER_FREE``: path 1 itself.
* ``ONE`` (``K = 1``): step 0, (a, b), deleted; the perturbation-aware path is a-e-f-b-c-d (5 m).
* ``REJOIN`` (``K = 2``, ``rejoin``): steps 0 (a, b) and 1 (b, c) deleted. The graph left is the
  tree a-e-f-b, f-g-c-d(-t): from a, e 1, f 2, b 3, g 3, c 4, d 5. At a the nearest of b, c, d
  is b (a-e-f-b, 3 m); at b the nearest of c, d is c (b-f-g-c, 3 m): a-e-f-b-f-g-c-d, 7 m, 2
  detours (``local-detour`` gives the same here).
* ``REPLAN`` (``K = 2``, ``replan``): a-e-f-g-c-d to the goal, 5 m, one detour that passes the
  cut at step 1.

The shortest start-goal distance is 5 m with either deletion (a-e-f-g-c-d), 3 m on the full
graph (a-b-c-d).

``CASES`` holds the scores of ``--invalid-moves count`` (a move along a deleted edge charged its
detour); ``REFUSED`` those that differ under ``refuse``, where such a move ends the trajectory.
"""

from __future__ import annotations

import math

import orjson
import pytest

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan
from pp_r2r.builder import build_dataset
from pp_r2r.core.entry import cuts_of
from pp_r2r.core.scoring import METRICS, Scorer, summarize
from pp_r2r.evaluate import evaluate, render_table
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.io.schemas import first_problem

E = math.exp
POSITIONS = dict(HOUSE, z=(3, 1))
ORIGINAL = ["a", "b", "c", "d"]
REJOIN_PATH = ["a", "e", "f", "b", "f", "g", "c", "d"]
REPLAN_PATH = ["a", "e", "f", "g", "c", "d"]
FIVE = ["one", "two", "three", "four", "five"]

PER_FREE = house_entry(1, ORIGINAL)
ONE = house_entry(
    1000000001000, ["a", "e", "f", "b", "c", "d"], distance=5.0, original_path_id=1,
    original_path=ORIGINAL, original_distance=3.0,
    perturbation={"step": 0, "deleted_edge": ["a", "b"], "rejoin_index": 1, "rejoin_node": "b",
                  "detour": ["a", "e", "f", "b"], "detour_length": 3.0, "radius": None,
                  "nearest_alternative": math.sqrt(2)},
)


def plural(policy, detours):
    return {"steps": [0, 1], "deleted_edges": [["a", "b"], ["b", "c"]],
            "nearest_alternatives": [math.sqrt(2), math.sqrt(2)], "radius": None,
            "policy": policy, "detours": detours}


REJOIN = house_entry(
    1000001000000, REJOIN_PATH, distance=7.0, original_path_id=1, original_path=ORIGINAL,
    original_distance=3.0, instructions=FIVE,
    perturbation=plural("rejoin", [
        {"step": 0, "rejoin_index": 1, "rejoin_node": "b", "path": ["a", "e", "f", "b"],
         "length": 3.0},
        {"step": 1, "rejoin_index": 2, "rejoin_node": "c", "path": ["b", "f", "g", "c"],
         "length": 3.0},
    ]),
)
REPLAN = house_entry(
    1000001000000, REPLAN_PATH, distance=5.0, original_path_id=1, original_path=ORIGINAL,
    original_distance=3.0, instructions=FIVE,
    perturbation=plural("replan", [
        {"step": 0, "rejoin_index": 3, "rejoin_node": "d", "path": REPLAN_PATH, "length": 5.0},
    ]),
)

TRAJECTORIES = {
    "detour": ["a", "e", "f", "g", "c"],   # valid everywhere; stops 1 m short of d
    "original": ORIGINAL,                  # along every deleted edge
    "stop": ["a"],
    "gt": REJOIN_PATH,                     # the rejoin ground truth of K = 2
    "short": REPLAN_PATH,                  # the shortest path without the deleted edges
    "second": ["a", "e", "f", "b", "c", "d"],  # ONE's path: along K = 2's second deleted edge
}


def cls_value(pc, ref_length, length):
    epl = pc * ref_length
    return pc * epl / (epl + abs(epl - length))


# Path coverage: a node of R that P visits counts 1, one 1 m from P e^(-1/3).
PC_DETOUR = (4 + 2 * E(-1 / 3)) / 6  # against a-e-f-b-c-d: b, d 1 m off (and e, f for original)
PC_ORIGINAL_K2 = (4 + 4 * E(-1 / 3)) / 8  # e, f, f, g are 1 m off a-b-c-d
PC_ONE_OFF_K2 = (7 + E(-1 / 3)) / 8  # short misses b (1 m from f), second misses g (1 m from c)
PC_STOP_K2 = (1 + E(-1 / 3) + 2 * E(-2 / 3) + 2 * E(-1) + E(-4 / 3) + E(-5 / 3)) / 8

# DTW values by hand: the cheapest warping matches each node of P with nodes of R in order.
CASES = {
    ("per-free", "episode"): (PER_FREE, {
        # R = a-b-c-d: DTW = 4 (a-a 0, e-a 1, f-b 1, g-c 1, c-c 0, c-d 1); coverage: a, c
        # visited, b and d 1 m off.
        "detour": dict(trajectory_length=4.0, nav_error=1.0, oracle_error=1.0, success=True,
                       oracle_success=True, spl=0.75, spl_gt=0.75, ndtw=E(-4 / 12),
                       sdtw=E(-4 / 12), cls=cls_value((2 + 2 * E(-1 / 3)) / 4, 3, 4),
                       num_invalid_moves=0, deleted_edge_moves=0),
        "original": dict(trajectory_length=3.0, nav_error=0.0, oracle_error=0.0, success=True,
                         oracle_success=True, spl=1.0, spl_gt=1.0, ndtw=1.0, sdtw=1.0, cls=1.0,
                         num_invalid_moves=0, deleted_edge_moves=0),
        "stop": dict(trajectory_length=0.0, nav_error=3.0, oracle_error=3.0, success=False,
                     oracle_success=False, spl=0.0, spl_gt=0.0, ndtw=E(-6 / 12), sdtw=0.0,
                     cls=(1 + E(-1 / 3) + E(-2 / 3) + E(-1)) / 4 / 2, num_invalid_moves=0,
                     deleted_edge_moves=0),
    }),
    ("K1", "episode"): (ONE, {
        # TL 4; NE d(c, d) = 1; d_sg = d(a, d) without (a, b) = 5; DTW = 3 (f-b, g-c, c-d).
        "detour": dict(trajectory_length=4.0, nav_error=1.0, oracle_error=1.0, success=True,
                       oracle_success=True, spl=1.0, spl_gt=1.0, ndtw=E(-3 / 18),
                       sdtw=E(-3 / 18), cls=cls_value(PC_DETOUR, 5, 4), num_invalid_moves=0,
                       deleted_edge_moves=0),
        # the jump a -> b is charged its detour, 3 m: TL 5; DTW = 2 (a-e, b-f).
        "original": dict(trajectory_length=5.0, nav_error=0.0, oracle_error=0.0, success=True,
                         oracle_success=True, spl=1.0, spl_gt=1.0, ndtw=E(-2 / 18),
                         sdtw=E(-2 / 18), cls=PC_DETOUR * PC_DETOUR, num_invalid_moves=1,
                         deleted_edge_moves=1),
        # NE 5; DTW = 0 + 1 + 2 + 3 + 4 + 5 = 15; LS = EPL / 2 EPL.
        "stop": dict(trajectory_length=0.0, nav_error=5.0, oracle_error=5.0, success=False,
                     oracle_success=False, spl=0.0, spl_gt=0.0, ndtw=E(-15 / 18), sdtw=0.0,
                     cls=sum(E(-k / 3) for k in range(6)) / 6 / 2, num_invalid_moves=0,
                     deleted_edge_moves=0),
    }),
    ("K1", "full"): (ONE, {
        # d_sg = 3 on the full graph: SPL = 3 / 4; SPL_gt keeps the 5 m reference path.
        "detour": dict(trajectory_length=4.0, nav_error=1.0, oracle_error=1.0, success=True,
                       oracle_success=True, spl=0.75, spl_gt=1.0, ndtw=E(-3 / 18),
                       sdtw=E(-3 / 18), cls=cls_value(PC_DETOUR, 5, 4), num_invalid_moves=0,
                       deleted_edge_moves=0),
        # a -> b is a valid 1 m move here: TL 3, still counted as a deleted-edge move.
        "original": dict(trajectory_length=3.0, nav_error=0.0, oracle_error=0.0, success=True,
                         oracle_success=True, spl=1.0, spl_gt=1.0, ndtw=E(-2 / 18),
                         sdtw=E(-2 / 18), cls=cls_value(PC_DETOUR, 5, 3), num_invalid_moves=0,
                         deleted_edge_moves=1),
        # NE = d(a, d) = 3 exactly: not a success (strictly below 3 m). DTW = 0+1+2+1+2+3.
        "stop": dict(trajectory_length=0.0, nav_error=3.0, oracle_error=3.0, success=False,
                     oracle_success=False, spl=0.0, spl_gt=0.0, ndtw=E(-9 / 18), sdtw=0.0,
                     cls=(1 + 2 * E(-1 / 3) + 2 * E(-2 / 3) + E(-1)) / 6 / 2,
                     num_invalid_moves=0, deleted_edge_moves=0),
    }),
    ("K2-rejoin", "episode"): (REJOIN, {
        # the reference itself: 7 m against the 5 m shortest path.
        "gt": dict(trajectory_length=7.0, nav_error=0.0, oracle_error=0.0, success=True,
                   oracle_success=True, spl=5 / 7, spl_gt=1.0, ndtw=1.0, sdtw=1.0, cls=1.0,
                   num_invalid_moves=0, deleted_edge_moves=0),
        # a -> b and b -> c are invalid, each charged its distance without them, 3 m; c -> d
        # 1 m: TL 7. DTW = 4: a-a 0, a-e 1, b-f 1, b-b 0, b-f 1, c-g 1, c-c 0, d-d 0; |R| = 8.
        "original": dict(trajectory_length=7.0, nav_error=0.0, oracle_error=0.0, success=True,
                         oracle_success=True, spl=5 / 7, spl_gt=1.0, ndtw=E(-4 / 24),
                         sdtw=E(-4 / 24), cls=cls_value(PC_ORIGINAL_K2, 7, 7),
                         num_invalid_moves=2, deleted_edge_moves=2),
        # TL 5 = d_sg: SPL 1; SPL_gt = 7 / max(5, 7) = 1. DTW = 1 (b matched with f).
        "short": dict(trajectory_length=5.0, nav_error=0.0, oracle_error=0.0, success=True,
                      oracle_success=True, spl=1.0, spl_gt=1.0, ndtw=E(-1 / 24),
                      sdtw=E(-1 / 24), cls=cls_value(PC_ONE_OFF_K2, 7, 5), num_invalid_moves=0,
                      deleted_edge_moves=0),
        # a-e-f-b valid (3 m), b -> c invalid (3 m), c -> d: TL 7. DTW = 2 (b-f, c-g).
        "second": dict(trajectory_length=7.0, nav_error=0.0, oracle_error=0.0, success=True,
                       oracle_success=True, spl=5 / 7, spl_gt=1.0, ndtw=E(-2 / 24),
                       sdtw=E(-2 / 24), cls=cls_value(PC_ONE_OFF_K2, 7, 7),
                       num_invalid_moves=1, deleted_edge_moves=1),
        # NE = d'(a, d) = 5; DTW = 0 + 1 + 2 + 3 + 2 + 3 + 4 + 5 = 20; LS = EPL / 2 EPL.
        "stop": dict(trajectory_length=0.0, nav_error=5.0, oracle_error=5.0, success=False,
                     oracle_success=False, spl=0.0, spl_gt=0.0, ndtw=E(-20 / 24), sdtw=0.0,
                     cls=PC_STOP_K2 / 2, num_invalid_moves=0, deleted_edge_moves=0),
    }),
    ("K2-rejoin", "full"): (REJOIN, {
        # the deleted edges are walkable (1 m each) and d_sg = 3.
        "gt": dict(trajectory_length=7.0, nav_error=0.0, success=True, spl=3 / 7, spl_gt=1.0,
                   num_invalid_moves=0, deleted_edge_moves=0),
        "original": dict(trajectory_length=3.0, nav_error=0.0, success=True, spl=1.0,
                         spl_gt=1.0, num_invalid_moves=0, deleted_edge_moves=2),
        "short": dict(trajectory_length=5.0, nav_error=0.0, success=True, spl=3 / 5, spl_gt=1.0,
                      num_invalid_moves=0, deleted_edge_moves=0),
        "second": dict(trajectory_length=5.0, nav_error=0.0, success=True, spl=3 / 5,
                       spl_gt=1.0, num_invalid_moves=0, deleted_edge_moves=1),
        # NE = 3 exactly: not below 3 m.
        "stop": dict(trajectory_length=0.0, nav_error=3.0, success=False, spl=0.0, spl_gt=0.0,
                     num_invalid_moves=0, deleted_edge_moves=0),
    }),
    ("K2-replan", "episode"): (REPLAN, {
        # R = a-e-f-g-c-d (5 m) on the same graph as K2-rejoin; only the reference changes.
        "gt": dict(trajectory_length=7.0, spl=5 / 7, spl_gt=5 / 7, num_invalid_moves=0,
                   deleted_edge_moves=0),
        # TL 7 as above; DTW against a-e-f-g-c-d = 3 (a-e, b-f, c-g); |R| = 6.
        "original": dict(trajectory_length=7.0, spl=5 / 7, spl_gt=5 / 7, ndtw=E(-3 / 18),
                         num_invalid_moves=2, deleted_edge_moves=2),
        "short": dict(trajectory_length=5.0, spl=1.0, spl_gt=1.0, ndtw=1.0, cls=1.0,
                      num_invalid_moves=0, deleted_edge_moves=0),
        "second": dict(trajectory_length=7.0, spl=5 / 7, spl_gt=5 / 7, num_invalid_moves=1,
                       deleted_edge_moves=1),
        "stop": dict(nav_error=5.0, success=False, ndtw=E(-15 / 18), num_invalid_moves=0,
                     deleted_edge_moves=0),  # DTW 0+1+2+3+4+5
    }),
}
# Under refuse (and fail) a move along a deleted edge ends the walk where it began: the
# trajectory scores as the walk up to there.
REFUSED = {
    # a -> b refused at a: the stop's scores
    "K1": {"original": dict(CASES["K1", "episode"][1]["stop"], num_invalid_moves=1,
                            deleted_edge_moves=1, refused_moves=1)},
    "K2-rejoin": {
        "original": dict(CASES["K2-rejoin", "episode"][1]["stop"], num_invalid_moves=2,
                         deleted_edge_moves=2, refused_moves=1),
        # b -> c refused at b: P = a-e-f-b, 3 m. NE d'(b, d) = 4 (b-f-g-c-d); the oracle error
        # 3 at f (f-g-c-d): neither is below 3 m. DTW: a, e matched exactly, f with f-b-f-g-c
        # (0 + 1 + 0 + 1 + 2), the last b with d (4): 8 (b matched with b would leave it f, g,
        # c, d: 10). Coverage: g, c, d are 1, 2, 3 m from P.
        "second": dict(trajectory_length=3.0, nav_error=4.0, oracle_error=3.0, success=False,
                       oracle_success=False, spl=0.0, spl_gt=0.0, ndtw=E(-8 / 24), sdtw=0.0,
                       cls=cls_value((5 + E(-1 / 3) + E(-2 / 3) + E(-1)) / 8, 7, 3),
                       num_invalid_moves=1, deleted_edge_moves=1, refused_moves=1),
    },
    "K2-replan": {
        "original": dict(CASES["K2-replan", "episode"][1]["stop"], num_invalid_moves=2,
                         deleted_edge_moves=2, refused_moves=1),
        "second": dict(trajectory_length=3.0, nav_error=4.0, success=False, spl=0.0,
                       num_invalid_moves=1, deleted_edge_moves=1, refused_moves=1),
    },
}
RATES = {"SR": "success", "OSR": "oracle_success", "SPL": "spl", "SPL_gt": "spl_gt",
         "nDTW": "ndtw", "SDTW": "sdtw", "CLS": "cls"}


def steps(vps):
    return [[v, 0.0, 0.0] for v in vps]


def parse_table(text):
    """``(header cells, {row label: cells})`` of a Markdown table as ``render_table`` writes
    it; every line is checked to be as wide as the others, its cells padded alike."""
    lines = text.splitlines()
    assert len({len(line) for line in lines}) == 1
    bars = {tuple(i for i, ch in enumerate(line) if ch == "|") for line in lines}
    assert len(bars) == 1  # the columns line up
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    return cells[0], {row[0]: row[1:] for row in cells[2:]}


def predictions(entry, names):
    return [{"instr_id": f"{entry['path_id']}_{k}", "trajectory": steps(TRAJECTORIES[n])}
            for k, n in enumerate(names)]


@pytest.fixture
def conn(tmp_path):
    folder = tmp_path / "connectivity"
    write_scan(folder, "house", POSITIONS, HOUSE_EDGES)
    return folder


def split_of(tmp_path, *entries, name="PP_val_seen.json"):
    return write_json(tmp_path / name, list(entries))


def expected_scores(case, graph, policy):
    entry, expected = CASES[case, graph]
    if policy == "count" or graph == "full":
        return entry, {n: dict(x, refused_moves=0) for n, x in expected.items()}
    out = {n: dict(x, refused_moves=0) for n, x in expected.items()}
    out.update(REFUSED.get(case, {}))
    if policy == "fail":  # every rate of a refused trajectory is zero
        for x in out.values():
            if x["refused_moves"]:
                x.update({k: 0.0 for k in x if k in RATES.values()})
    return entry, out


@pytest.mark.parametrize("policy", ["refuse", "fail", "count"])
@pytest.mark.parametrize("case, graph", sorted(CASES))
def test_hand_worked_values(conn, tmp_path, case, graph, policy):
    entry, expected = expected_scores(case, graph, policy)
    r = evaluate(split_of(tmp_path, entry), results=predictions(entry, expected),
                 connectivity=conn, graph=graph, invalid_moves=policy)
    p = entry.get("perturbation")
    k = 0 if p is None else len(p.get("deleted_edges", [p.get("deleted_edge")]))
    for name, rec in zip(expected, r.episodes):
        assert rec["setting"] == ("per-based" if k else "per-free")
        for key, value in expected[name].items():
            assert rec[key] == pytest.approx(value, abs=1e-12), (name, key)
        if k >= 2:  # records of several deletions say how many, and the detours
            assert (rec["deletions"], rec["detours"]) == (k, len(entry["perturbation"]["detours"]))
        else:
            assert "deletions" not in rec and "detours" not in rec
    s = r.summary

    def mean(field):
        return sum(float(x[field]) for x in expected.values()) / len(expected)

    for metric, field in [("TL", "trajectory_length"), ("NE", "nav_error"), *RATES.items()]:
        if all(field in x for x in expected.values()):  # every value is given
            scale = 1 if metric in ("TL", "NE") else 100
            assert s["metrics"][metric] == pytest.approx(scale * mean(field), abs=1e-10), metric
    invalid = sum(x["num_invalid_moves"] for x in expected.values())
    refused = sum(x["refused_moves"] for x in expected.values())
    assert s["invalid_moves"] == {
        "total": invalid, "episodes": sum(x["num_invalid_moves"] > 0 for x in expected.values()),
        "deleted_edge": invalid, "not_neighbour": 0, "refused": refused, "policy": policy}
    assert s["deleted_edge_moves"] == sum(x["deleted_edge_moves"] for x in expected.values())
    assert s["deleted_edge_trajectories"] == sum(
        x["deleted_edge_moves"] > 0 for x in expected.values())
    if k >= 2:
        (group,) = s["groups"]
        assert (group["deletions"], group["detours"], group["num_episodes"]) == (
            k, len(entry["perturbation"]["detours"]), len(expected))
        assert group["metrics"] == s["metrics"]
        assert group["invalid_moves"] == s["invalid_moves"]["total"]
        assert group["refused_moves"] == refused
        assert group["deleted_edge_moves"] == s["deleted_edge_moves"]
    else:
        assert "groups" not in s
        assert parse_table(render_table(s))[0] == ["val_seen", s["setting"]]


REFUSED_MOVE = {"refused": True}


def move(trajectory_step, path_step, a, b, reason="deleted_edge"):
    """An invalid move's record: from ``trajectory[trajectory_step]`` (``a``) to the next
    (``b``), along the deleted step ``path_step`` of the original path."""
    return {"trajectory_step": trajectory_step, "path_step": path_step, "from": a, "to": b,
            "reason": reason}


@pytest.mark.parametrize("entry, vps, moves, tl_count, tl_refused", [
    (ONE, ORIGINAL, [move(0, 0, "a", "b")], 5.0, 0.0),
    # e -> b is charged d(e, b) = 2 (e-f-b) by every policy: it is no move along a deleted edge
    (ONE, ["a", "e", "e", "b"], [move(2, None, "e", "b", "not_neighbour")], 1 + 2.0, 1 + 2.0),
    (REJOIN, ORIGINAL, [move(0, 0, "a", "b"), move(1, 1, "b", "c")], 7.0, 0.0),
    (REJOIN, TRAJECTORIES["second"], [move(3, 1, "b", "c")], 7.0, 3.0),
    # 6 m along R to c, then c -> b (edge 1, reversed) and b -> c charged 3 m each, c -> d 1 m;
    # refused at c after 6 m
    (REJOIN, ["a", "e", "f", "b", "f", "g", "c", "b", "c", "d"],
     [move(6, 1, "c", "b"), move(7, 1, "b", "c")], 13.0, 6.0),
], ids=["K1-along", "K1-jump", "K2-both", "K2-second", "K2-back-and-forth"])
@pytest.mark.parametrize("policy", ["refuse", "fail", "count"])
def test_invalid_move_records(conn, tmp_path, entry, vps, moves, tl_count, tl_refused, policy):
    preds = [{"instr_id": f"{entry['path_id']}_{k}", "trajectory": steps(vps if k == 0 else
                                                                          entry["path"])}
             for k in range(len(entry["instructions"]))]
    r = evaluate(split_of(tmp_path, entry), results=preds, connectivity=conn,
                 invalid_moves=policy)
    rec = r.episodes[0]
    along = sum(m["reason"] == "deleted_edge" for m in moves)
    refused = int(along > 0 and policy != "count")
    if refused:  # the first move along a deleted edge is the one refused
        first = next(i for i, m in enumerate(moves) if m["reason"] == "deleted_edge")
        moves = [dict(m, **REFUSED_MOVE) if i == first else m for i, m in enumerate(moves)]
    assert rec["invalid_moves"] == moves and rec["num_invalid_moves"] == len(moves)
    assert rec["deleted_edge_moves"] == along and rec["refused_moves"] == refused
    # steps and moves describe the trajectory submitted, whatever was scored of it
    assert rec["steps"] == len(vps) - 1
    assert rec["moves"] == sum(a != b for a, b in zip(vps, vps[1:]))
    tl = tl_refused if policy != "count" else tl_count
    assert rec["trajectory_length"] == pytest.approx(tl, abs=1e-12)
    if policy == "fail" and refused:
        assert rec["success"] is False and rec["ndtw"] == rec["cls"] == rec["spl"] == 0.0
    assert r.summary["invalid_moves"] == {
        "total": len(moves), "episodes": 1, "deleted_edge": along,
        "not_neighbour": len(moves) - along, "refused": refused, "policy": policy}
    assert all(x["num_invalid_moves"] == 0 for x in r.episodes[1:])


def test_a_refused_trajectory_scores_as_the_walk_up_to_the_refusal(conn, tmp_path):
    """Whatever follows a refused move is not scored: a trajectory that walks the deleted edge
    and then on to the goal scores what one that stops there scores (K = 1 and K = 2)."""
    for entry, cut, before in ((ONE, ["a", "b", "c", "d"], ["a"]),
                               (REJOIN, TRAJECTORIES["second"], ["a", "e", "f", "b"])):
        preds = [{"instr_id": f"{entry['path_id']}_{k}", "trajectory": steps(t)}
                 for k, t in enumerate([cut, before] + [entry["path"]] * 3)][
            :len(entry["instructions"])]
        r = evaluate(split_of(tmp_path, entry), results=preds, connectivity=conn)
        a, b = r.episodes[0], r.episodes[1]
        for key in ("trajectory_length", "nav_error", "oracle_error", "success", "spl", "spl_gt",
                    "ndtw", "sdtw", "cls", "goal_reachable"):
            assert a[key] == b[key], key
        assert (a["refused_moves"], b["refused_moves"]) == (1, 0)


@pytest.mark.parametrize("entry", [ONE, REJOIN], ids=["K1", "K2"])
def test_stays_do_not_change_the_path_metrics(conn, tmp_path, entry):
    turning = ["a", "a", "e", "f", "f", "f", "g", "c", "c"]
    preds = predictions(entry, ["detour"] * len(entry["instructions"]))
    preds[1]["trajectory"] = steps(turning)
    r = evaluate(split_of(tmp_path, entry), results=preds, connectivity=conn)
    a, b = r.episodes[0], r.episodes[1]
    assert (a["steps"], b["steps"]) == (4, 8) and a["moves"] == b["moves"] == 4
    for key in ("trajectory_length", "nav_error", "spl", "ndtw", "cls"):
        assert a[key] == b[key]


def test_unreachable_viewpoint_is_finite(conn, tmp_path):
    # c -> z is a jump to a viewpoint with no path to anything: charged the straight-line
    # distance sqrt(2); NE is |z - d| = 1, but the goal cannot be reached from z: no success.
    free = split_of(tmp_path, PER_FREE, name="R2R_val_seen.json")
    preds = predictions(PER_FREE, ["original"] * 3)
    preds[0]["trajectory"] = steps(["a", "b", "c", "z"])
    r = evaluate(free, results=preds, connectivity=conn)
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


@pytest.mark.parametrize("graph", ["episode", "full"])
@pytest.mark.parametrize("entry", [PER_FREE, ONE, REJOIN, REPLAN],
                         ids=["per-free", "K1", "K2-rejoin", "K2-replan"])
def test_oracle_and_stop_baselines(conn, tmp_path, graph, entry):
    split = split_of(tmp_path, entry)
    o = evaluate(split, baseline="oracle", connectivity=conn, graph=graph).summary
    assert o["metrics"]["SR"] == 100.0 and o["metrics"]["NE"] == 0.0
    assert o["metrics"]["SPL_gt"] == 100.0 and o["metrics"]["nDTW"] == 100.0
    assert o["metrics"]["CLS"] == pytest.approx(100.0, abs=1e-12)
    assert o["invalid_moves"]["total"] == 0 and o["deleted_edge_moves"] == 0
    s = evaluate(split, baseline="stop", connectivity=conn, graph=graph).summary
    assert s["metrics"]["TL"] == 0.0 and s["metrics"]["SR"] == 0.0
    assert s["num_episodes"] == len(entry["instructions"]) and s["num_paths"] == 1


def test_groups_split_a_mixed_split_by_k_and_detours(conn, tmp_path):
    three = ONE["instructions"]
    entries = [dict(ONE, path_id=1000000011000), dict(REJOIN, path_id=1000012000000,
                                                       instructions=three),
               dict(REPLAN, path_id=1000013000000, instructions=three)]
    preds = [p for e in entries for p in predictions(e, ["original", "short", "stop"])]
    r = evaluate(split_of(tmp_path, *entries), results=preds, connectivity=conn)
    assert "deletions" not in r.episodes[0]  # the one-deletion entry's records are as before
    groups = r.summary["groups"]
    assert [(g["deletions"], g["detours"], g["num_episodes"]) for g in groups] == [
        (1, 1, 3), (2, 1, 3), (2, 2, 3)]
    # the original path walks the single deleted edge once, the two deleted edges twice
    assert [g["deleted_edge_moves"] for g in groups] == [1, 2, 2]
    for g, pid in zip(groups, (1000000011000, 1000013000000, 1000012000000)):
        recs = [x for x in r.episodes if x["path_id"] == pid]
        assert g["metrics"]["TL"] == pytest.approx(
            sum(x["trajectory_length"] for x in recs) / 3, abs=1e-12)
        assert g["metrics"]["SPL_gt"] == pytest.approx(
            100 * sum(x["spl_gt"] for x in recs) / 3, abs=1e-10)
    head, rows = parse_table(render_table(r.summary))
    assert head == ["val_seen", "per-based", "K 1, 1 detour", "K 2, 1 detour", "K 2, 2 detours"]
    assert rows["paths"] == ["3", "1", "1", "1"] and rows["instructions"] == ["9", "3", "3", "3"]
    assert rows["invalid moves"] == ["5", "1", "2", "2"]
    assert rows["refused moves"] == ["3", "1", "1", "1"]
    assert rows["TL (m)"][1:] == [f"{g['metrics']['TL']:.2f}" for g in groups]


@pytest.mark.parametrize("deletions", [1, 2])
@pytest.mark.parametrize("policy", ["rejoin", "local-detour", "replan"])
def test_every_policy_of_a_house_build(house_inputs, tmp_path, deletions, policy):
    """Built with --deletions K: the oracle scores 100 % with no invalid move, and walking the
    original path meets every deleted edge once (for K = 2, path 1's ground truth is the
    hand-derived one)."""
    conn, files = house_inputs
    d = build_dataset(conn, [parse_annotation_arg(str(f)) for f in files], tmp_path / "out",
                      radius="none", deletions=deletions, gt_policy=policy).directory
    entries = orjson.loads((d / "R2R_train.json").read_bytes())
    if deletions == 2:
        (one,) = [e for e in entries if e["original_path_id"] == 1]
        assert one["path"] == (REPLAN_PATH if policy == "replan" else REJOIN_PATH)
    for graph in ("episode", "full"):
        s = evaluate(d, "train", baseline="oracle", connectivity=conn, graph=graph).summary
        assert (s["metrics"]["SR"], s["metrics"]["NE"], s["metrics"]["SPL_gt"]) == (
            100.0, 0.0, 100.0)
        assert s["invalid_moves"]["total"] == 0 and s["deleted_edge_moves"] == 0
        if deletions == 2:
            assert sum(g["num_episodes"] for g in s["groups"]) == s["num_episodes"]
        else:
            assert "groups" not in s
    preds = [{"instr_id": f"{e['path_id']}_{k}", "trajectory": steps(e["original_path"])}
             for e in entries for k in range(len(e["instructions"]))]
    r = evaluate(d, "train", results=preds, connectivity=conn)
    for rec in r.episodes:
        e = next(x for x in entries if x["path_id"] == rec["path_id"])
        p = e["perturbation"]
        cut = [frozenset(x) for x in p.get("deleted_edges", [p.get("deleted_edge")])]
        walked = sum(frozenset(s) in cut for s in zip(e["original_path"], e["original_path"][1:]))
        assert walked == deletions
        assert rec["num_invalid_moves"] == rec["deleted_edge_moves"] == deletions
        assert {m["reason"] for m in rec["invalid_moves"]} == {"deleted_edge"}
        # refused where the first deleted edge begins: never at the goal
        assert rec["refused_moves"] == 1 and not rec["success"] and rec["nav_error"] > 0
    counted = evaluate(d, "train", results=preds, connectivity=conn, invalid_moves="count")
    for rec in counted.episodes:
        assert rec["refused_moves"] == 0 and rec["success"] and rec["nav_error"] == 0.0


def test_scoring_needs_no_files(conn):
    """``Scorer`` and ``summarize`` are the whole of the scoring: records of two episodes of
    different K summarised as ``evaluate`` summarises them."""
    from pp_r2r.core.navigation import NavEnv
    from pp_r2r.io.connectivity import ConnectivityStore

    env = NavEnv(ConnectivityStore(conn))
    records = []
    for entry in (ONE, REJOIN):
        scorer = Scorer(env.episode(entry), cuts_of(entry["perturbation"]))
        records += [scorer.record(f"{entry['path_id']}_{k}", steps(TRAJECTORIES[n]))
                    for k, n in enumerate(["original", "stop"])]
    s = summarize(records)
    assert (s["num_episodes"], s["num_paths"], s["setting"]) == (4, 2, "per-based")
    assert s["invalid_moves"]["deleted_edge"] == 3 and s["deleted_edge_moves"] == 3
    assert s["invalid_moves"]["refused"] == 2 and s["invalid_moves"]["policy"] == "refuse"
    assert s["deleted_edge_trajectories"] == 2
    assert [m["path_step"] for m in records[2]["invalid_moves"]] == [0, 1]  # REJOIN's steps
    bare = Scorer(env.episode(dict(ONE, perturbation={"deleted_edge": ["a", "b"]})))
    assert bare.score(steps(ORIGINAL))["invalid_moves"][0]["path_step"] is None
    assert [(g["deletions"], g["num_episodes"]) for g in s["groups"]] == [(1, 2), (2, 2)]
    assert list(s["metrics"]) == list(METRICS)
    assert s["metrics"]["SR"] == 0.0  # the originals are refused at the start, like the stops
    assert [g["num_paths"] for g in s["groups"]] == [1, 1]
    with pytest.raises(ValueError, match="no records"):
        summarize([])
    with pytest.raises(ValueError, match="invalid_moves must be one of"):
        Scorer(env.episode(ONE), invalid_moves="ignore")


# ------------------------------------------------------------------------ malformed entries


def schema_message(entry):
    """What ``eval`` says of an entry that breaks ``schemas/entry.schema.json``: the schema's
    first problem, with its field."""
    p = first_problem("entry", entry)
    text = p.message if len(p.message) <= 200 else p.message[:197] + "..."
    return p.path, f"field '{p.path}': {text}"


def with_perturbation(entry, **change):
    return dict(entry, perturbation=dict(entry["perturbation"], **change))


BAD_ENTRIES = [
    # found by the checks of eval itself
    (with_perturbation(ONE, deleted_edge=["a", "c"]),
     "field 'perturbation.deleted_edge': (a, c) is not an edge of scan house"),
    (with_perturbation(REJOIN, deleted_edges=[["a", "b"], ["b", "zz"]]),
     "field 'perturbation.deleted_edges[1][1]': zz is not a viewpoint of scan house"),
    (with_perturbation(REJOIN, deleted_edges=[["a", "b"], ["a", "c"]]),
     "field 'perturbation.deleted_edges[1]': (a, c) is not an edge of scan house"),
    (with_perturbation(REJOIN, deleted_edges=[["a", "b"], ["b", "a"]]),
     "field 'perturbation.deleted_edges[1]': (b, a) repeats perturbation.deleted_edges[0]"),
    (dict(ONE, path=ORIGINAL),
     "field 'path[1]': b is not a navigable neighbour of a in the episode's graph of scan "
     "house: it is the deleted edge perturbation.deleted_edge"),
    (dict(REJOIN, path=TRAJECTORIES["second"]),  # walks edge 1 (b, c)
     "field 'path[4]': c is not a navigable neighbour of b in the episode's graph of scan "
     "house: it is the deleted edge perturbation.deleted_edges[1]"),
    (dict(ONE, path=["a", "q"]), "field 'path[1]': q is not a viewpoint of scan house"),
    (dict(PER_FREE, path=["a", "c"]),
     "field 'path[1]': c is not a navigable neighbour of a in scan house"),
    (dict(PER_FREE, instructions="go"), "field 'instructions' is missing or not a list"),
    (dict(ONE, path_id=None), "field 'path_id' is missing or not an integer or string id"),
    (dict(PER_FREE, scan=7), "field 'scan' is missing or not a string"),
]
# found by the entry schema (both forms of the perturbation)
SCHEMA_BROKEN = [
    ("perturbation.deleted_edge", with_perturbation(ONE, deleted_edge=["a"])),
    ("perturbation.deleted_edges[1]", with_perturbation(REJOIN, deleted_edges=[["a", "b"], ["b"]])),
    ("perturbation.deleted_edges", with_perturbation(REJOIN, deleted_edges=[])),
    ("perturbation.detours", with_perturbation(REJOIN, detours=None)),
    ("instructions", dict(ONE, instructions="go")),
    ("heading", dict(REJOIN, heading="north")),
]


@pytest.mark.parametrize("entry, message", BAD_ENTRIES + [
    (e, schema_message(e)[1]) for _, e in SCHEMA_BROKEN])
def test_malformed_entries_name_file_entry_and_field(conn, tmp_path, entry, message):
    split = split_of(tmp_path, entry, name="bad_val_seen.json")
    with pytest.raises(Exception) as info:
        evaluate(split, baseline="oracle", connectivity=conn)
    pid = f" (path_id {entry['path_id']})" if entry.get("path_id") is not None else ""
    assert str(info.value) == f"{split}: entry 0{pid}: {message}"
    assert type(info.value).__name__ == "AnnotationError"


@pytest.mark.parametrize("field, entry", SCHEMA_BROKEN)
def test_the_schema_names_the_field(field, entry):
    assert schema_message(entry)[0] == field


def test_a_repeated_path_id(conn, tmp_path):
    split = split_of(tmp_path, ONE, ONE)
    with pytest.raises(Exception, match=r"entry 1 \(path_id 1000000001000\): field 'path_id' "
                                        r"repeats the path_id of entry 0$"):
        evaluate(split, baseline="oracle", connectivity=conn)


def test_string_path_ids(conn, tmp_path):
    """A build of string ids writes ``"{id}-p{step}"``: the instruction ids follow it."""
    entry = dict(ONE, path_id="house1-p0")
    r = evaluate(split_of(tmp_path, entry), baseline="oracle", connectivity=conn)
    assert [x["instr_id"] for x in r.episodes] == ["house1-p0_0", "house1-p0_1", "house1-p0_2"]


def test_the_table_is_transposed_padded_and_narrow():
    """Every metric, one column per group: even a K = 3 split with three groups of detours and
    numbers of five digits stays under 100 characters."""
    m = dict.fromkeys(METRICS, 100.0) | {"TL": 12345.678, "NE": 0.0}
    s = {"split": "val_unseen", "setting": "per-based", "graph": "episode", "num_paths": 12345,
         "num_episodes": 37035, "metrics": m, "invalid_moves": {"total": 10, "refused": 2},
         "groups": [{"deletions": 3, "detours": d, "num_paths": 4115, "num_episodes": 12345,
                     "metrics": m, "invalid_moves": 3, "refused_moves": 1} for d in (1, 2, 3)]}
    text = render_table(s)
    head, rows = parse_table(text)
    assert max(map(len, text.splitlines())) < 100
    assert head == ["val_unseen", "per-based", "K 3, 1 detour", "K 3, 2 detours",
                    "K 3, 3 detours"]
    assert list(rows) == ["graph", "paths", "instructions", "TL (m)", "NE (m)", "SR (%)",
                          "OSR (%)", "SPL (%)", "SPL_gt (%)", "nDTW (%)", "SDTW (%)", "CLS (%)",
                          "invalid moves", "refused moves"]
    assert rows["TL (m)"] == ["12345.68"] * 4 and rows["graph"] == ["episode"] * 4
    assert text.splitlines()[1] == (
        "| :------------ | --------: | ------------: | -------------: | -------------: |")
