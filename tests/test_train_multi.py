"""Training with several deleted edges per episode (``--deletions K``) and every ground-truth
policy (``--gt-policy``): the batched environment, the Algorithm 2 pool, whole runs."""

from __future__ import annotations

import networkx as nx
import orjson
import pytest

torch = pytest.importorskip("torch")

from pp_r2r.build import build_dataset  # noqa: E402
from pp_r2r.io.connectivity import ConnectivityStore  # noqa: E402
from pp_r2r.io.annotations import parse_annotation_arg  # noqa: E402
from pp_r2r.io.jsonio import read_entries  # noqa: E402
from pp_r2r.core.perturb import POLICIES  # noqa: E402
from pp_r2r.train.augment import (  # noqa: E402
    PerturbationTable, PerturbedPool, PoolRecord, perturbed_item)
from pp_r2r.train.data import make_items  # noqa: E402
from pp_r2r.train.env import TrainEnv  # noqa: E402
from pp_r2r.train.loop import TrainConfig, train  # noqa: E402
from pp_r2r.train.rollout import greedy_rollout, sample_rollout  # noqa: E402

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_scan  # noqa: E402
from test_train import Prefers, instructions, item, teacher_route  # noqa: E402

# The house of conftest (unit grid, metres):
#
#   a --- b --- c --- d --- t
#   |     |     |
#   e --- f --- g
#
# Path a-b-c-d with steps 0 (a, b) and 1 (b, c) both deleted. In G' (the house less both edges)
# b keeps only f, and the shortest path from a to d is a-e-f-g-c-d (5 m).
#
# rejoin: at a the nearest node of b, c, d is b (a-e-f-b, 3 m; c is 4 m away); the walk
#   goes on along the original path from b, meets the deleted (b, c) and leaves again for the
#   nearest of c, d: c (b-f-g-c, 3 m). Reference a-e-f-b-f-g-c-d.
# replan: one detour from a to the goal, the shortest path in G': a-e-f-g-c-d.
BOTH = [["a", "b"], ["b", "c"]]
ORIGINAL = ["a", "b", "c", "d"]
REJOIN_PATH = ["a", "e", "f", "b", "f", "g", "c", "d"]
REPLAN_PATH = ["a", "e", "f", "g", "c", "d"]


def k2_entry(path, policy="rejoin"):
    return house_entry(1000000001000, path, original_path_id=1, original_path=ORIGINAL,
                       perturbation={"steps": [0, 1], "deleted_edges": BOTH, "policy": policy})


def house_without_both():
    G = nx.Graph()
    for u, v in HOUSE_EDGES:
        G.add_edge(u, v, weight=1.0)
    G.remove_edges_from(BOTH)
    return G


@pytest.fixture
def env(tmp_path):
    write_scan(tmp_path / "conn", "house", HOUSE, HOUSE_EDGES)
    return TrainEnv(ConnectivityStore(tmp_path / "conn"))


def undirected(path):
    return [{u, v} for u, v in zip(path, path[1:])]


# ------------------------------------------------------------------------ the environment


def test_items_of_a_plural_entry_carry_every_step():
    it = item(k2_entry(REJOIN_PATH), k=1)
    assert it.perturbed and it.step == (0, 1) and it.steps == (0, 1)
    assert it.key == (1, 1, (0, 1)) and it.group == 1
    one = item(house_entry(5, ["a", "b"], perturbation={"step": 2, "deleted_edge": ["a", "b"]},
                           original_path_id=1))
    assert one.step == 2 and one.steps == (2,)


def test_both_deleted_edges_are_blocked(env):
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


def test_teacher_avoids_both_edges(env):
    # replan: the teacher's route is the shortest path in G'
    route = teacher_route(env.batch([item(k2_entry(REPLAN_PATH, "replan"))]))
    shortest = nx.shortest_path(house_without_both(), "a", "d", weight="weight")
    assert ["a", *route[:-1]] == REPLAN_PATH == shortest and route[-1] == "stop"
    # rejoin: both detours (each a shortest path in G'), back along the original path between
    route = teacher_route(env.batch([item(k2_entry(REJOIN_PATH))]))
    assert ["a", *route[:-1]] == REJOIN_PATH
    G = house_without_both()
    assert nx.shortest_path_length(G, "a", "b") == 3 == nx.shortest_path_length(G, "b", "c")
    assert not ({"a", "b"} in undirected(REJOIN_PATH) or {"b", "c"} in undirected(REJOIN_PATH))


def test_sampled_rollout_never_takes_either_deleted_edge(env):
    batch = env.batch([item(k2_entry(REJOIN_PATH))] * 40)
    agent = Prefers(batch)  # tries a blocked move whenever it has one
    res = sample_rollout(agent, batch, instructions(40), torch.Generator().manual_seed(0), 14)
    hit = {frozenset(ev.edge) for ev in res.events}
    assert hit == {frozenset(e) for e in BOTH} and not any(ev.planned for ev in res.events)
    for b in range(40):
        path = batch.path(b)
        assert all(pair not in undirected(path) for pair in map(set, BOTH))
        nav = batch.episodes[b].nav
        assert all(nav.is_navigable(u, v) for u, v in zip(path, path[1:]))
    assert torch.isfinite(res.log_probs[res.mask]).all()


def test_greedy_at_both_blocked_moves_takes_the_remaining_one(env):
    # start at b, where both deleted edges meet: the only move left is f
    entry = k2_entry(["b", "f", "g", "c", "d"])
    batch = env.batch([item(entry)])
    res = greedy_rollout(Prefers(batch), batch, instructions(1), 1)
    assert [ev.edge for ev in res.events] == [("b", "a")]  # the first of the two best
    assert batch.path(0) == ["b", "f"]


def test_online_cuts_stay_single_edge(env):
    pool = PerturbedPool()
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


def run_config(data, inputs, **kw):
    conn, files = inputs
    base = dict(iters=3, hidden=8, embed=8, min_count=1, batch_size=6, pool_batch_size=3,
                max_steps=8, data=str(data), r2r=str(files[0].parent), connectivity=str(conn))
    base.update(kw)
    return TrainConfig(**base)


def test_algorithm2_pool_takes_the_datasets_policy(house_inputs, tmp_path):
    data = build(house_inputs, tmp_path, "replan", gt_policy="replan")
    built = {e["path_id"]: e for e in read_entries(data / "R2R_train.json")}
    result = train(run_config(data, house_inputs, variant="progressive", perturb_prob=1.0,
                              iters=4, batch_size=9), tmp_path / "run")
    config = orjson.loads((tmp_path / "run" / "config.json").read_bytes())
    assert config["config"]["gt_policy"] == "replan"  # the manifest's
    assert result.results["config"]["gt_policy"] == "replan"
    assert len(result.pool) > 0
    for it in result.pool.items:
        assert it.entry == built[it.entry["path_id"]]
    # told otherwise, the pool follows the policy given (and the run records it)
    other = train(run_config(data, house_inputs, variant="progressive", perturb_prob=1.0,
                             iters=4, batch_size=9, gt_policy="local-detour"), tmp_path / "b")
    assert other.results["config"]["gt_policy"] == "local-detour"
    assert all(it.entry["perturbation"]["policy"] == "local-detour" for it in other.pool.items)
    with pytest.raises(ValueError, match="gt_policy must be one of"):
        TrainConfig(gt_policy="nearest")


# ------------------------------------------------------------------------- K = 2 runs


@pytest.mark.parametrize("variant", ["non-progressive", "proper"])
def test_k2_dataset_trains_and_evaluates(house_inputs, tmp_path, variant):
    data = build(house_inputs, tmp_path, "k2", deletions=2)
    train_eps = read_entries(data / "R2R_train.json")
    assert [e["perturbation"]["steps"] for e in train_eps] == [[0, 1], [0, 1]]
    result = train(run_config(data, house_inputs, variant=variant, perturb_prob=1.0),
                   tmp_path / "run")
    log = result.log
    assert len(log) == 3
    if variant == "non-progressive":
        # the pool is every K = 2 train episode, each instruction an item with both steps
        assert len(result.pool) == 2 * 3 and all(r["perturbed"] == 3 for r in log)
        assert all(it.step == (0, 1) for it in result.pool.items)
    else:
        # Algorithm 2 cuts one edge per rollout: its pool items delete one step
        assert len(result.pool) > 0
        assert all(isinstance(it.step, int) for it in result.pool.items)
    ev = result.results["eval"]["val_seen"]
    assert ev["per-based"]["num_per_based"] == 3  # f-b-c less (f, b) and (b, c), 3 instructions
    for s in ev.values():
        assert s["invalid_moves"]["total"] == 0 and s["deleted_edge_moves"] == 0
    preds = orjson.loads((tmp_path / "run" / "eval" / "val_seen_per-based_predictions.json")
                         .read_bytes())
    (entry,) = read_entries(data / "R2R_val_seen.json")
    for p in preds:
        path = [v for v, _, _ in p["trajectory"]]
        assert all(set(e) not in undirected(path) for e in entry["perturbation"]["deleted_edges"])
