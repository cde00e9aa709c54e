"""PROPER's pieces: losses by hand, perturbed rollouts with one or several deleted edges
(``--deletions K``), every ground-truth policy, and the pool of Algorithm 2.

Whole runs, checkpoints and the command line are in ``test_train_runs.py``; ``train-report``
in ``test_train_report.py``."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

torch = pytest.importorskip("torch")

from pp_r2r.builder import build_dataset  # noqa: E402
from pp_r2r.core.perturb import POLICIES  # noqa: E402
from pp_r2r.io.annotations import parse_annotation_arg  # noqa: E402
from pp_r2r.io.connectivity import ConnectivityStore  # noqa: E402
from pp_r2r.io.demo import demo_inputs  # noqa: E402
from pp_r2r.io.jsonio import read_entries  # noqa: E402
from pp_r2r.proper.items import make_items  # noqa: E402
from pp_r2r.proper.pool import (  # noqa: E402
    PerturbationTable, PoolRecord, ProgressivePool, gt_matched, perturbed_item,
    plan_perturbations)
from pp_r2r.train.env import STOP, TrainEnv  # noqa: E402
from pp_r2r.train.features import read_features, view_index, write_features  # noqa: E402
from pp_r2r.train.loop import TrainConfig, train  # noqa: E402
from pp_r2r.train.losses import a2c_loss, il_loss  # noqa: E402
from pp_r2r.train.model import Instructions  # noqa: E402
from pp_r2r.train.rollout import greedy_rollout, sample_rollout  # noqa: E402
from pp_r2r.train.vocab import Vocab, tokenize  # noqa: E402

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_scan  # noqa: E402

# The house of conftest (unit grid, metres):
#
#   a --- b --- c --- d --- t
#   |     |     |
#   e --- f --- g
#
# (c, d) and (d, t) are bridges. Path a-b-c-d: step 0 (a, b) and step 1 (b, c) are deletable.
#
# One deletion (K = 1): (a, b) deleted, the perturbation-aware path a-e-f-b-c-d.
# Two deletions (K = 2): steps 0 (a, b) and 1 (b, c) both deleted. In G' (the house less both
# edges) b keeps only f, and the shortest path from a to d is a-e-f-g-c-d (5 m).
#   rejoin: at a the nearest node of b, c, d is b (a-e-f-b, 3 m; c is 4 m away); the walk goes
#   on along the original path from b, meets the deleted (b, c) and leaves again for the nearest
#   of c, d: c (b-f-g-c, 3 m). Reference a-e-f-b-f-g-c-d.
#   replan: one detour from a to the goal, the shortest path in G': a-e-f-g-c-d.
ORIGINAL = ["a", "b", "c", "d"]
PER_FREE = house_entry(1, ORIGINAL)
PER_BASED = house_entry(1000000001000, ["a", "e", "f", "b", "c", "d"],
                        perturbation={"step": 0, "deleted_edge": ["a", "b"]},
                        original_path_id=1, original_path=ORIGINAL)
BOTH = [["a", "b"], ["b", "c"]]
REJOIN_PATH = ["a", "e", "f", "b", "f", "g", "c", "d"]
REPLAN_PATH = ["a", "e", "f", "g", "c", "d"]


def k2_entry(path, policy="rejoin"):
    return house_entry(1000000001000, path, original_path_id=1, original_path=ORIGINAL,
                       perturbation={"steps": [0, 1], "deleted_edges": BOTH, "policy": policy})


K2_REJOIN = k2_entry(REJOIN_PATH)
K2_REPLAN = k2_entry(REPLAN_PATH, "replan")
PERTURBED = {"K=1": (PER_BASED, [["a", "b"]]), "K=2": (K2_REJOIN, BOTH)}
"""A per-based entry of each form, with its deleted edges."""


def undirected(path):
    return [{u, v} for u, v in zip(path, path[1:])]


def house_without(edges):
    G = nx.Graph()
    for u, v in HOUSE_EDGES:
        G.add_edge(u, v, weight=1.0)
    G.remove_edges_from(edges)
    return G


def item(entry, k=0, text="go"):
    return make_items([dict(entry, instructions=[text] * (k + 1))])[k]


def teacher_route(batch) -> list[str]:
    """Where the teacher takes the first episode of ``batch``, step by step, never by a
    blocked move."""
    route = []
    while not batch.done:
        obs = batch.observe()
        a = batch.teacher()
        assert not obs.blocked[0, a[0]]
        route.append("stop" if a[0] == STOP else batch.candidates(0)[a[0] - 1])
        batch.step(a)
    return route


@pytest.fixture
def house(tmp_path):
    write_scan(tmp_path / "conn", "house", HOUSE, HOUSE_EDGES)
    store = ConnectivityStore(tmp_path / "conn")
    return TrainEnv(store), PerturbationTable(store, radius=None)


# --------------------------------------------------------------- the agent's own losses


def test_il_loss_by_hand():
    logits = [torch.tensor([[2.0, 0.0], [0.0, 1.0]]),
              torch.tensor([[0.0, 1.0, float("-inf")], [5.0, 5.0, 5.0]])]
    targets = torch.tensor([[0, 1], [1, 0]])
    mask = torch.tensor([[True, True], [True, False]])  # episode 1 ended after step 0
    by_hand = (-math.log(math.exp(2) / (math.exp(2) + 1)) - math.log(math.e / (1 + math.e))
               - math.log(math.e / (1 + math.e))) / 3
    assert il_loss(logits, targets, mask).item() == pytest.approx(by_hand, rel=1e-6)


def test_a2c_loss_by_hand():
    t = torch.tensor
    out = a2c_loss(log_probs=t([[-1.0], [-2.0]]), entropies=t([[0.1], [0.2]]),
                   values=t([[0.5], [1.0]]), rewards=t([[1.0], [2.0]]),
                   mask=t([[True], [True]]), last_value=t([4.0]), unfinished=t([False]))
    # returns R_1 = 2, R_0 = 1 + 0.9 * 2 = 2.8; advantages 1 and 2.3
    assert out["policy"].item() == pytest.approx((2 * 1 + 1 * 2.3) / 2)
    assert out["critic"].item() == pytest.approx(0.5 * (1 + 2.3**2) / 2)
    assert out["loss"].item() == pytest.approx(2.15 + 1.5725 - 0.01 * 0.15)
    boot = a2c_loss(t([[-1.0]]), t([[0.0]]), t([[0.0]]), t([[1.0]]), t([[True]]),
                    last_value=t([4.0]), unfinished=t([True]))
    assert boot["policy"].item() == pytest.approx(1.0 * (1 + 0.9 * 4))  # bootstrapped


# -------------------------------------------------------------------------- rollouts


class Prefers:
    """Stands in for the agent: a move it is told to prefer (the deleted edge, a planned cut or
    a scripted route) gets logit 10, other moves 1, stop -2 (or 10 once the script ends)."""

    def __init__(self, batch, route=None, hidden=4):
        self.batch, self.route, self.H = batch, route, hidden
        original = batch.observe

        def observe():
            self.obs = original()
            return self.obs

        batch.observe = observe

    def start(self, instr):
        n = instr.h0.shape[0]
        return torch.zeros(n, self.H), torch.zeros(n, self.H), torch.zeros(n, self.H)

    def embed_action(self, features):
        return torch.zeros(features.shape[0], self.H)

    def step(self, instr, h, c, prev, features, valid):
        logits = torch.full(valid.shape, 1.0).masked_fill(~valid, float("-inf"))
        logits[:, STOP] = -2.0
        if self.route is None:
            logits[torch.from_numpy(self.obs.blocked | self.obs.trigger)] = 10.0
        else:
            for b in range(len(self.batch)):
                k = len(self.batch.episodes[b].path)
                cands = self.batch.candidates(b)
                if k >= len(self.route):
                    logits[b, STOP] = 10.0
                elif self.route[k] in cands:  # once off the route, any move
                    logits[b, 1 + cands.index(self.route[k])] = 10.0
        return logits, h, c, torch.zeros(valid.shape[0])


def instructions(n):
    return Instructions(torch.zeros(n, 1, 4), torch.ones(n, 1, dtype=torch.bool),
                        torch.zeros(n, 4), torch.zeros(n, 4))


def walks_only_navigable_edges(batch, b):
    path = batch.path(b)
    nav = batch.episodes[b].nav
    return all(nav.is_navigable(u, v) for u, v in zip(path, path[1:]) if u != v)


class TestRolloutPerturbation:
    @pytest.mark.parametrize("form", PERTURBED)
    def test_sampled_rollout_never_takes_a_deleted_edge(self, house, form):
        env, _ = house
        entry, deleted = PERTURBED[form]
        batch = env.batch([item(entry)] * 40)
        agent = Prefers(batch)  # tries a blocked move whenever it has one
        res = sample_rollout(agent, batch, instructions(40), torch.Generator().manual_seed(0), 14)
        assert len(res.events) >= 40 and not any(ev.planned for ev in res.events)
        assert {frozenset(ev.edge) for ev in res.events} == {frozenset(e) for e in deleted}
        for b in range(40):
            path = batch.path(b)
            assert all(set(e) not in undirected(path) for e in deleted)
            assert walks_only_navigable_edges(batch, b)
        assert torch.isfinite(res.log_probs[res.mask]).all()

    def test_the_masked_action_is_never_sampled(self, house):
        env, _ = house
        batch = env.batch([item(PER_BASED)] * 40)
        agent = Prefers(batch)
        res = sample_rollout(agent, batch, instructions(40), torch.Generator().manual_seed(1), 12)
        for ev in res.events:
            path = batch.path(ev.index)
            assert path[ev.decision] == ev.edge[0]
            assert len(path) == ev.decision + 1 or path[ev.decision + 1] != ev.edge[1]
        # the log-probabilities are those of the masked distribution: never -inf
        assert torch.isfinite(res.log_probs[res.mask]).all()

    @pytest.mark.parametrize("entry, blocked, first", [
        (PER_BASED, [("a", "b")], "e"),  # a's only other neighbour
        # K = 2, starting at b, where both deleted edges meet: the only move left is f
        (k2_entry(["b", "f", "g", "c", "d"]), [("b", "a")], "f"),  # the first of the two best
    ], ids=["K=1", "K=2"])
    def test_greedy_takes_the_best_remaining_action(self, house, entry, blocked, first):
        env, _ = house
        batch = env.batch([item(entry)] * 3)
        res = greedy_rollout(Prefers(batch), batch, instructions(3), 1)
        assert [ev.edge for ev in res.events] == blocked * 3
        assert all(batch.path(b)[1] == first for b in range(3))
        assert all(walks_only_navigable_edges(batch, b) for b in range(3))

    def test_planned_cut_on_a_gt_matched_trajectory(self, house):
        env, table = house
        plan = table.step(PER_FREE, 1)  # delete (b, c)
        batch = env.batch([item(PER_FREE)], [plan])
        res = sample_rollout(Prefers(batch, route=PER_FREE["path"]), batch, instructions(1),
                             torch.Generator().manual_seed(0), 10)
        ev = res.events[0]
        assert ev.planned and ev.decision == 1 and ev.edge == ("b", "c")
        assert res.paths[0] == ["a", "b"]  # followed the ground truth up to c_t
        assert gt_matched(res.paths[0], PER_FREE["path"], 1, "c")
        assert batch.entry(0)["perturbation"]["deleted_edge"] == ["b", "c"]
        path = batch.path(0)
        assert {"b", "c"} not in [{u, v} for u, v in zip(path, path[1:])]
        assert walks_only_navigable_edges(batch, 0)

    def test_no_cut_once_the_trajectory_left_the_ground_truth(self, house):
        env, table = house
        plan = table.step(PER_FREE, 1)
        batch = env.batch([item(PER_FREE)], [plan])
        # a-e-f-b-c-d reaches b off the ground truth: the plan never triggers
        res = sample_rollout(Prefers(batch, route=["a", "e", "f", "b", "c", "d"]), batch,
                             instructions(1), torch.Generator().manual_seed(0), 10)
        assert res.events == [] and batch.path(0) == ["a", "e", "f", "b", "c", "d"]
        assert "perturbation" not in batch.entry(0)

    @pytest.mark.parametrize("entry, deleted", [
        (PER_BASED, [["a", "b"]]), (K2_REJOIN, BOTH), (K2_REPLAN, BOTH),
    ], ids=["K=1", "K=2 rejoin", "K=2 replan"])
    def test_teacher_follows_the_perturbation_aware_path(self, house, entry, deleted):
        env, _ = house
        route = teacher_route(env.batch([item(entry)]))
        assert ["a", *route[:-1]] == entry["path"] and route[-1] == "stop"
        assert all(set(e) not in undirected(entry["path"]) for e in deleted)

    def test_teacher_routes_are_shortest_detours(self):
        # replan: the shortest path in G'; rejoin: both detours shortest paths in G'
        G = house_without(BOTH)
        assert nx.shortest_path(G, "a", "d", weight="weight") == REPLAN_PATH
        assert nx.shortest_path_length(G, "a", "b") == 3 == nx.shortest_path_length(G, "b", "c")
        G1 = house_without([("a", "b")])
        assert nx.shortest_path(G1, "a", "b", weight="weight") == PER_BASED["path"][:4]

    def test_candidate_features(self, house):
        env, _ = house
        batch = env.batch([item(dict(PER_FREE, heading=0.0))])
        obs = batch.observe()
        cands = batch.candidates(0)  # a's neighbours b (east, +x) and e (south, -y)
        assert cands == ["b", "e"]
        f = obs.features[0]
        assert f[0].tolist() == [0, 0, 0, 0, 0, 1]  # stop
        assert f[1, :2] == pytest.approx([1.0, 0.0], abs=1e-6)  # b: a quarter turn right
        assert f[2, :2] == pytest.approx([0.0, -1.0], abs=1e-6)  # e: behind
        assert f[1, 2:5] == pytest.approx([0.0, 1.0, 1 / 3])
        assert obs.valid[0].tolist() == [True, True, True] and not obs.blocked.any()
        per_based = env.batch([item(PER_BASED)]).observe()
        assert per_based.blocked[0].tolist() == [False, True, False]  # b is seen, but blocked


# ------------------------------------------------------------------------- Algorithm 2


def test_pool_item_of_an_entry_without_distance_measures_the_original(house):
    """As the build does: original_distance is the input path's length (3 m on the grid)."""
    env, table = house
    bare = {k: v for k, v in PER_FREE.items() if k != "distance"}
    new = table.item(item(bare), table.step(bare, 1))
    assert new.entry["original_distance"] == 3.0 and "distance" in new.entry


def test_pool_grows_only_from_gt_matched_trajectories(house):
    env, table = house
    pool = ProgressivePool()
    free = item(PER_FREE)
    new = perturbed_item(free, table.step(PER_FREE, 1), None)
    with pytest.raises(ValueError, match="does not match"):
        pool.offer(new, PoolRecord(1, free.instr_id, ("a", "e"), "c"))
    pool.offer(new, PoolRecord(1, free.instr_id, ("a", "b"), "c"))
    pool.offer(new, PoolRecord(1, free.instr_id, ("a", "b"), "c"))
    assert len(pool) == 0  # not before the iteration ends (Algorithm 2, line 8)
    assert pool.commit() == 1 and len(pool) == 1 and new in pool
    with pytest.raises(ValueError, match="only perturbed"):
        ProgressivePool([free])


@pytest.mark.slow  # make test-fast leaves it out
def test_perturbed_entries_are_the_built_benchmark(tmp_path):
    result = train(TrainConfig(variant="progressive", iters=12, perturb_prob=1.0, min_count=1,
                               batch_size=8), tmp_path / "run", build=build_dataset)
    pool = result.pool
    assert len(pool) > 0
    built = {e["path_id"]: e for e in read_entries(
        tmp_path / "run" / "data" / "pp_r2r_demo" / "1.0.0" / "R2R_train.json")}
    r2r = {e["path_id"]: e for e in read_entries(demo_inputs()[1][1].path)}
    for it, rec in zip(pool.items, pool.records):
        original = r2r[it.group]
        assert gt_matched(rec.path, original["path"], it.step, rec.chosen)
        assert list(rec.path) == original["path"][: it.step + 1]
        assert it.entry == built[it.entry["path_id"]]
    cuts = sum(r["planned_cuts"] for r in result.log)
    added = sum(r["pool_added"] for r in result.log)
    assert added == len(pool) <= cuts
    assert [r["pool"] for r in result.log] == sorted(r["pool"] for r in result.log)


def test_plans_are_deletable_steps(house):
    _, table = house
    items = [item(PER_FREE), item(house_entry(3, ["d", "t"])), item(PER_BASED)]
    plans = plan_perturbations(items, table, np.random.default_rng(0), 1.0)
    assert plans[0].step in (0, 1) and plans[1] is None and plans[2] is None
    assert plan_perturbations(items, table, np.random.default_rng(0), 0.0) == [None] * 3


# ------------------------------------------------- several deleted edges, every policy


def test_items_of_a_plural_entry_carry_every_step():
    it = item(k2_entry(REJOIN_PATH), k=1)
    assert it.perturbed and it.step == (0, 1) and it.steps == (0, 1)
    assert it.key == (1, 1, (0, 1)) and it.group == 1
    one = item(house_entry(5, ["a", "b"], perturbation={"step": 2, "deleted_edge": ["a", "b"]},
                           original_path_id=1))
    assert one.step == 2 and one.steps == (2,)


def test_both_deleted_edges_are_blocked(house):
    env, _ = house
    batch = env.batch([item(k2_entry(REJOIN_PATH))])
    obs = batch.observe()
    assert batch.candidates(0) == ["b", "e"]
    assert obs.blocked[0].tolist() == [False, True, False]  # (a, b)
    assert batch.goal_distance(0) == 5.0  # a-e-f-g-c-d: both edges gone
    for node in ("e", "f", "b"):  # walk to b, where both deleted edges meet
        batch.step([1 + batch.candidates(0).index(node)])
        obs = batch.observe()
    assert batch.candidates(0) == ["a", "c", "f"]
    assert obs.blocked[0].tolist() == [False, True, True, False]  # (b, a) and (b, c)
    assert obs.valid[0].all()  # seen, but blocked
    for target in ("a", "c"):
        with pytest.raises(RuntimeError, match="deleted edge"):
            batch.step([1 + batch.candidates(0).index(target)])
    ev = batch.cut(0, 1 + batch.candidates(0).index("c"))
    assert ev.edge == ("b", "c") and not ev.planned and ev.decision == 3
    ev = batch.cut(0, 1 + batch.candidates(0).index("a"))
    assert ev.edge == ("b", "a") and not ev.planned
    with pytest.raises(ValueError, match="cuts nothing"):
        batch.cut(0, 1 + batch.candidates(0).index("f"))
    # the reward of a move is measured in G': b-f brings the agent closer (4 m -> 3 m)
    assert batch.step([1 + batch.candidates(0).index("f")]).tolist() == [1.0]


def test_online_cuts_stay_single_edge(house):
    pool = ProgressivePool()
    k2 = item(k2_entry(REJOIN_PATH))
    with pytest.raises(ValueError, match="deletes one step"):
        pool.offer(k2, PoolRecord(1, "1_0", ("a",), "b"))
    with pytest.raises(ValueError, match="perturbed already"):
        perturbed_item(k2, None, None)


# --------------------------------------------------------------------------- policies


def build(inputs, tmp_path, name, **kw):
    conn, files = inputs
    return build_dataset(conn, [parse_annotation_arg(str(f)) for f in files], tmp_path / "out",
                         name=name, radius="none", **kw).directory


# Hand-worked perturbation-aware paths where the policies differ (house, radius none):
# e-f-g without (e, f): rejoin/local-detour rejoin at f (e-a-b-f), replan goes to g (e-a-b-c-g);
# f-b-c without (f, b): rejoin/replan reach c (f-g-c), local-detour must reach b (f-e-a-b).
EXPECTED = {
    "rejoin": {1000000002000: ["e", "a", "b", "f", "g"], 1000000007000: ["f", "g", "c"]},
    "local-detour": {1000000002000: ["e", "a", "b", "f", "g"],
                     1000000007000: ["f", "e", "a", "b", "c"]},
    "replan": {1000000002000: ["e", "a", "b", "c", "g"], 1000000007000: ["f", "g", "c"]},
}


@pytest.mark.parametrize("policy", POLICIES)
def test_pool_items_are_the_build_entries_of_each_policy(house_inputs, tmp_path, policy):
    conn, files = house_inputs
    data = build(house_inputs, tmp_path, policy, gt_policy=policy)
    table = PerturbationTable(conn, radius=None, policy=policy)
    for f in files:
        built = {e["path_id"]: e for e in read_entries(data / f.name)}
        made = {}
        for entry in read_entries(f):
            for p in table.of(entry):
                for it in make_items([entry]):
                    new = table.item(it, p)
                    assert new.step == p.step and new.key == (it.group, it.key[1], p.step)
                    made[new.entry["path_id"]] = new.entry
        assert made == built  # every built episode, and nothing else
        for pid, path in EXPECTED[policy].items():
            if pid in made:
                assert made[pid]["path"] == path
                assert made[pid]["perturbation"]["policy"] == policy
    assert table.policy == policy


