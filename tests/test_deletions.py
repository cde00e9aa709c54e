"""Several deleted edges per episode (``--deletions K``): hand-worked cases, properties, builds.

Two small scans (positions in metres, every edge the Euclidean distance):

``loop`` (as in ``test_policies.py``)::

    a(0,0) --- b(1,0) --- c(2,0) --- d(3,0)
        \\                /         /
         x(1,-1) -------'---------'        edges a-b, b-c, c-d, a-x, x-c, x-d

    a-b = b-c = c-d = 1, a-x = x-c = sqrt 2, x-d = sqrt 5

``jump``, where a detour passes a later deleted step::

                                  y(3,1)
                                 /      \\
    a(0,0) -- b(1,0) -- c(2,0) -- d(3,0) -- e(4,0)        c-y, y-e: sqrt 2
        \\                          /
         `------- x(1.5,-1) ------'                        a-x, x-d: sqrt 3.25

    (c-y is an edge; d-y is not.)
"""

from __future__ import annotations

import math

import networkx as nx
import orjson
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from pp_r2r.builder import build_dataset
from pp_r2r.core.ids import new_id, set_rank
from pp_r2r.cli import cli
from pp_r2r.core.entry import cuts_of, splice
from pp_r2r.core.perturb import GOAL_UNREACHABLE, POLICIES, Perturber
from pp_r2r.core.sets import deletion_sets

from conftest import sources, write_json, write_scan

from test_perturb import graph_and_path
from test_policies import LOOP, LOOP_EDGES, graph, load

S2, S5, SX = math.sqrt(2), math.sqrt(5), math.sqrt(3.25)
JUMP = {"a": (0, 0), "b": (1, 0), "c": (2, 0), "d": (3, 0), "e": (4, 0), "x": (1.5, -1),
        "y": (3, 1)}
JUMP_EDGES = [("a", "b"), ("b", "c"), ("c", "d"), ("d", "e"), ("a", "x"), ("x", "d"),
              ("c", "y"), ("y", "e")]


def sets_of(G, path, k, policy, consecutive=False):
    _, sets = Perturber(G, policy=policy).evaluate_sets(path, k, consecutive)
    return {steps: (reason, r) for steps, reason, r in sets}


# --- hand-worked ---------------------------------------------------------------------------------

# loop, path a-b-c-d, K = 2: all three steps are deletable alone; the sets are (0,1), (0,2), (1,2).
# (0,1) cuts a-b and b-c: b (the cut point of step 1) is left with no edge -> rejected.
# (0,2) cuts a-b and c-d. From a: x sqrt2, c 2 sqrt2, d sqrt2 + sqrt5, b 2 sqrt2 + 1.
#   rejoin: at a, candidates b, c, d -> c (2 sqrt2); on from c, step 2 is cut: c-x-d.
#           a-x-c-x-d, 3 sqrt2 + sqrt5, two detours.
#   local-detour: a to b: a-x-c-b; on along b-c; at c, to d: c-x-d.
#           a-x-c-b-c-x-d, 3 sqrt2 + 2 + sqrt5.
#   replan: a to d: a-x-d, sqrt2 + sqrt5, one detour.
# (1,2) cuts b-c and c-d. From b: a 1, x 1 + sqrt2, c 1 + 2 sqrt2, d 1 + sqrt2 + sqrt5.
#   rejoin: at b, c (3.83) beats d (4.65): b-a-x-c; at c, c-x-d. a-b-a-x-c-x-d, 2 + 3 sqrt2 + sqrt5.
#   local-detour: the same detours (c is v_2, d is v_3).
#   replan: b-a-x-d: a-b-a-x-d, 2 + sqrt2 + sqrt5.
LOOP_K2 = {
    "rejoin": {
        (0, 2): (("a", "x", "c", "x", "d"), [(0, 2, ("a", "x", "c")), (2, 3, ("c", "x", "d"))],
                 3 * S2 + S5),
        (1, 2): (("a", "b", "a", "x", "c", "x", "d"),
                 [(1, 2, ("b", "a", "x", "c")), (2, 3, ("c", "x", "d"))], 2 + 3 * S2 + S5),
    },
    "local-detour": {
        (0, 2): (("a", "x", "c", "b", "c", "x", "d"),
                 [(0, 1, ("a", "x", "c", "b")), (2, 3, ("c", "x", "d"))], 3 * S2 + 2 + S5),
        (1, 2): (("a", "b", "a", "x", "c", "x", "d"),
                 [(1, 2, ("b", "a", "x", "c")), (2, 3, ("c", "x", "d"))], 2 + 3 * S2 + S5),
    },
    "replan": {
        (0, 2): (("a", "x", "d"), [(0, 3, ("a", "x", "d"))], S2 + S5),
        (1, 2): (("a", "b", "a", "x", "d"), [(1, 3, ("b", "a", "x", "d"))], 2 + S2 + S5),
    },
}


@pytest.mark.parametrize("policy", POLICIES)
def test_loop_two_deletions_by_hand(policy):
    got = sets_of(graph(LOOP, LOOP_EDGES), ["a", "b", "c", "d"], 2, policy)
    assert list(got) == [(0, 1), (0, 2), (1, 2)]
    assert got[0, 1] == (GOAL_UNREACHABLE, None)
    for steps, (path, detours, length) in LOOP_K2[policy].items():
        reason, r = got[steps]
        assert reason is None and r.steps == steps
        assert r.path == path and r.length == pytest.approx(length)
        assert [(d.step, d.rejoin_index, d.path) for d in r.detours] == detours
        assert r.deleted_edges == tuple((("a", "b"), ("b", "c"), ("c", "d"))[t] for t in steps)


def test_loop_consecutive_and_three_deletions():
    G = graph(LOOP, LOOP_EDGES)
    # runs of two: (0,1) (rejected) and (1,2); (0,2) is not a run
    assert list(sets_of(G, ["a", "b", "c", "d"], 2, "rejoin", consecutive=True)) == [(0, 1), (1, 2)]
    # all three edges of the path cut: b is isolated
    assert sets_of(G, ["a", "b", "c", "d"], 3, "rejoin") == {(0, 1, 2): (GOAL_UNREACHABLE, None)}


# jump, path a-b-c-d-e, K = 2, set (0, 2): a-b and c-d cut.
#   Alone, step 0 leaves a-x-d, step 2 leaves c-y-e: both deletable; jointly a and c still reach e.
#   rejoin: from a, b is 2 SX + 1 + 2 sqrt2 + 1 away (round by e, y, c), c 2 SX + 1 + 2 sqrt2,
#     d 2 SX, e 2 SX + 1 -> d: a-x-d, and d-e is not cut: a-x-d-e, ONE detour for two cuts.
#   replan: a to e: a-x-d-e as well (2 SX + 1 < any way round by y).
#   local-detour: a to b: a-x-d-e-y-c-b (2 SX + 2 + 2 sqrt2); on along b-c; at c to d:
#     c-y-e-d (2 sqrt2 + 1); then d-e. a-x-d-e-y-c-b-c-y-e-d-e.
def test_a_rejoin_detour_passes_a_later_cut():
    G = graph(JUMP, JUMP_EDGES)
    path = ["a", "b", "c", "d", "e"]
    for policy in ("rejoin", "replan"):
        reason, r = sets_of(G, path, 2, policy)[0, 2]
        assert reason is None and r.path == ("a", "x", "d", "e")
        assert [(d.step, d.rejoin_index) for d in r.detours] == [(0, 3 if policy == "rejoin" else 4)]
        assert r.length == pytest.approx(2 * SX + 1)
    reason, r = sets_of(G, path, 2, "local-detour")[0, 2]
    assert r.path == ("a", "x", "d", "e", "y", "c", "b", "c", "y", "e", "d", "e")
    assert [(d.step, d.rejoin_index, d.length) for d in r.detours] == [
        (0, 1, pytest.approx(2 * SX + 2 + 2 * S2)), (2, 3, pytest.approx(2 * S2 + 1))]
    assert r.length == pytest.approx(2 * SX + 2 + 2 * S2 + 1 + 2 * S2 + 1 + 1)


def test_deletion_sets_rule():
    assert deletion_sets([0, 2, 3, 5], 3) == [(0, 2, 3), (0, 2, 5), (0, 3, 5), (2, 3, 5)]
    assert deletion_sets([0, 2, 3, 4, 6], 3, consecutive=True) == [(2, 3, 4)]
    assert deletion_sets([1], 2) == []
    with pytest.raises(ValueError, match="at least 1"):
        deletion_sets([0, 1], 0)


def test_ids_for_sets():
    # colex rank: (0,1) 0, (0,2) 1, (1,2) 2, (0,3) 3, (1,3) 4, (2,3) 5: consecutive integers
    ranks = [set_rank(s) for s in deletion_sets(range(5), 2)]
    assert sorted(ranks) == list(range(10))
    assert [set_rank(s) for s in deletion_sets(range(4), 3)] == [0, 1, 2, 3]
    assert new_id(7, (0, 2)) == 10**12 + 7 * 10**6 + 1
    # the largest original id with the largest rank stays exact as a JavaScript number
    assert new_id(10**9 - 1, (1412, 1413)) == 10**12 + (10**9 - 1) * 10**6 + 998_990 < 2**53
    with pytest.raises(ValueError, match="rank 1000404"):
        new_id(7, (1413, 1414))
    assert new_id("x_1", (0, 2, 5)) == "x_1-p0-2-5" and new_id(7, (4,)) == new_id(7, 4)


# --- properties ----------------------------------------------------------------------------------


@pytest.mark.slow  # many random graphs against networkx: make test-fast leaves it out
@settings(max_examples=200, deadline=None)
@given(graph_and_path(), st.integers(2, 3), st.booleans())
def test_set_properties(case, k, consecutive):
    G, path = case
    singles_by_policy = {}
    for policy in POLICIES:
        singles, sets = Perturber(G, policy=policy).evaluate_sets(path, k, consecutive)
        deletable = [t for t, (_, p) in enumerate(singles) if p is not None]
        assert [s for s, _, _ in sets] == deletion_sets(deletable, k, consecutive)
        singles_by_policy[policy] = deletable
        for steps, reason, r in sets:
            cut = [(path[t], path[t + 1]) for t in steps]
            H = G.copy()
            H.remove_edges_from(cut)
            jointly = all(nx.has_path(H, path[t], path[-1]) for t in steps)
            assert (reason is None) == jointly
            if r is None:
                continue
            new = r.path
            assert new[0] == path[0] and new[-1] == path[-1]
            assert all(H.has_edge(a, b) for a, b in zip(new, new[1:])), "uses a cut edge"
            assert r.length == pytest.approx(nx.path_weight(G, new, "weight"))
            assert list(new) == splice(path, r.detours)
            assert 1 <= len(r.detours) <= k
            assert r.detours[0].step == steps[0]
            for d in r.detours:
                assert d.path[0] == path[d.step] and d.path[-1] == path[d.rejoin_index]
                assert d.length == pytest.approx(
                    nx.dijkstra_path_length(H, path[d.step], path[d.rejoin_index]))
                if policy == "replan":
                    assert d.rejoin_index == len(path) - 1
                if policy == "local-detour":
                    assert d.rejoin_index == d.step + 1
                if policy == "rejoin":  # no node of the rest of p is nearer
                    near = nx.single_source_dijkstra_path_length(H, path[d.step])
                    assert all(near.get(x, math.inf) >= d.length - 1e-9
                               for x in path[d.step + 1:])
    # deletability does not depend on the policy
    assert len({tuple(v) for v in singles_by_policy.values()}) == 1


@settings(max_examples=200, deadline=None)
@given(graph_and_path())
def test_one_deletion_as_a_set_is_the_paper_rule(case):
    G, path = case
    for policy in POLICIES:
        p = Perturber(G, policy=policy)
        singles, sets = p.evaluate_sets(path, 1)
        assert [s for s, _, _ in sets] == [(t,) for t, (_, r) in enumerate(singles) if r]
        for (t,), reason, r in sets:
            one = singles[t][1]
            assert reason is None and r.path == one.path and r.length == one.length
            assert [(d.rejoin_index, d.path) for d in r.detours] == [(one.rejoin_index,
                                                                      one.detour)]


# --- builds --------------------------------------------------------------------------------------


@pytest.fixture
def loop_inputs(tmp_path):
    conn = tmp_path / "connectivity"
    write_scan(conn, "loop", LOOP, LOOP_EDGES)
    write_scan(conn, "jump", JUMP, JUMP_EDGES)
    entry = {"scan": "loop", "heading": 0.5, "instructions": ["go"], "extra": [1]}
    train = write_json(tmp_path / "R2R_train.json", [
        {**entry, "path_id": 1, "path": ["a", "b", "c", "d"], "distance": 3.0},
        {**entry, "path_id": 2, "path": ["a", "b"], "distance": 1.0},  # one step: no pair
        {**entry, "scan": "jump", "path_id": 3, "path": ["a", "b", "c", "d", "e"]},
    ])
    return conn, [train]


def test_build_two_deletions(loop_inputs, tmp_path):
    conn, files = loop_inputs
    result = build_dataset(conn, sources(files), tmp_path / "out", radius="none", deletions=2)
    m = result.manifest
    assert (m["config"]["deletions"], m["config"]["consecutive"]) == (2, False)
    assert m["config"]["id_scheme"]["name"] == "offset-stride-colex"
    entries = load(result.directory / "R2R_train.json")
    ids = [e["path_id"] for e in entries]
    # path 1: (0,2) and (1,2), ranks 1 and 2 (its (0,1) is rejected, see the hand-worked loop)
    assert ids[:2] == [new_id(1, (0, 2)), new_id(1, (1, 2))] and len(set(ids)) == len(ids)
    first = entries[0]
    assert first["path"] == ["a", "x", "c", "x", "d"] and first["extra"] == [1]
    assert first["original_path"] == ["a", "b", "c", "d"] and first["original_distance"] == 3.0
    assert first["distance"] == pytest.approx(3 * S2 + S5)
    c = cuts_of(first["perturbation"])
    assert c.steps == (0, 2) and c.deleted_edges == (("a", "b"), ("c", "d"))
    assert c.policy == "rejoin" and c.radius is None and len(c.detours) == 2
    split = m["splits"][0]
    table = load(result.directory / "deletable_edges" / "R2R_train.json")
    sets = [s for rec in table for s in rec["sets"]]
    # every per-step record of a K = 2 build has no episode of its own
    assert all(s["new_path_id"] is None for rec in table for s in rec["steps"])
    assert [s["new_path_id"] for s in sets if s["reason"] is None] == ids
    assert split["sets_rejected"] == {"goal_unreachable": sum(s["reason"] is not None for s in sets)}
    assert split["num_examples"] == len(entries) and split["num_input_paths"] == 3
    # path 2 has one deletable step and so no pair
    assert split["paths_skipped"] == {"no_deletion_set": 1}
    assert table[1]["sets"] == []


def test_build_is_deterministic_across_workers(loop_inputs, tmp_path):
    conn, files = loop_inputs
    outs = []
    for workers in (1, 2):
        r = build_dataset(conn, sources(files), tmp_path / f"w{workers}", radius="none",
                          deletions=2, gt_policy="local-detour", consecutive=True,
                          workers=workers)
        outs.append({p.name: p.read_bytes() for p in sorted(r.directory.rglob("*.json"))})
    assert outs[0] == outs[1]


def test_cli_deletions(loop_inputs, tmp_path):
    conn, files = loop_inputs
    run = CliRunner().invoke(cli, ["build", "-q", "--connectivity", str(conn), str(files[0]),
                                   "--radius", "none", "-k", "2", "--consecutive",
                                   "--gt-policy", "replan", "--out", str(tmp_path / "o")])
    assert run.exit_code == 0, run.output
    m = orjson.loads((tmp_path / "o" / "pp_r2r" / "1.0.0" / "manifest.json").read_bytes())
    assert (m["config"]["deletions"], m["config"]["consecutive"], m["config"]["gt_policy"]) == (
        2, True, "replan")
    bad = CliRunner().invoke(cli, ["build", "--connectivity", str(conn), str(files[0]),
                                   "-k", "0", "--out", str(tmp_path / "o2")])
    assert bad.exit_code == 2 and "0 is not in the range x>=1" in bad.output
    assert not (tmp_path / "o2").exists()


def test_string_ids_list_the_steps(tmp_path):
    conn = tmp_path / "connectivity"
    write_scan(conn, "loop", LOOP, LOOP_EDGES)
    f = write_json(tmp_path / "R2R_val.json", [
        {"scan": "loop", "instr_id": "p_1", "path": ["a", "b", "c", "d"]}])
    r = build_dataset(conn, sources([f]), tmp_path / "out", radius="none", deletions=2,
                      id_field="instr_id")
    assert [e["instr_id"] for e in load(r.directory / "R2R_val.json")] == ["p_1-p0-2", "p_1-p1-2"]


def test_cli_summary_counts_rejected_sets(loop_inputs, tmp_path):
    conn, files = loop_inputs
    run = CliRunner().invoke(cli, ["build", "--connectivity", str(conn), str(files[0]),
                                   "--radius", "none", "-k", "2", "--out", str(tmp_path / "o")])
    assert run.exit_code == 0, run.output
    m = orjson.loads((tmp_path / "o" / "pp_r2r" / "1.0.0" / "manifest.json").read_bytes())
    split = m["splits"][0]
    assert split["sets_rejected"]["goal_unreachable"] >= 1  # loop's (0, 1) at least
    assert (f"train: {split['num_perturbable_paths']} of 3 paths perturbable, "
            f"{split['num_examples']} episodes (skipped: no_deletion_set 1) (candidate sets "
            f"rejected: goal_unreachable {split['sets_rejected']['goal_unreachable']})"
            ) in run.stderr
