"""The PROPER training module: losses by hand, perturbed rollouts, Algorithm 2, seeded runs, CLI."""

from __future__ import annotations

import math

import numpy as np
import orjson
import pytest

torch = pytest.importorskip("torch")

from click.testing import CliRunner  # noqa: E402

from pp_r2r.cli import cli  # noqa: E402
from pp_r2r.io.connectivity import ConnectivityStore  # noqa: E402
from pp_r2r.io.demo import demo_inputs  # noqa: E402
from pp_r2r.io.jsonio import read_entries  # noqa: E402
from pp_r2r.train.augment import (  # noqa: E402
    PerturbationTable, PerturbedPool, PoolRecord, gt_matched, perturbed_item,
    plan_perturbations)
from pp_r2r.train.data import make_items  # noqa: E402
from pp_r2r.train.env import STOP, TrainEnv  # noqa: E402
from pp_r2r.train.features import read_features, view_index, write_features  # noqa: E402
from pp_r2r.train.loop import TrainConfig, load_agent, train  # noqa: E402
from pp_r2r.train.losses import (  # noqa: E402
    a2c_loss, contrastive_free, contrastive_perturbed, il_loss, info_nce, total_loss)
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
PER_FREE = house_entry(1, ["a", "b", "c", "d"])
PER_BASED = house_entry(1000000001000, ["a", "e", "f", "b", "c", "d"],
                        perturbation={"step": 0, "deleted_edge": ["a", "b"]},
                        original_path_id=1, original_path=["a", "b", "c", "d"])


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


def cos(a, b):
    return sum(x * y for x, y in zip(a, b)) / math.hypot(*a) / math.hypot(*b)


def nce(pos, negs):
    """-log(e^pos / (e^pos + sum e^neg)), by hand."""
    return -math.log(math.exp(pos) / (math.exp(pos) + sum(math.exp(n) for n in negs)))


# --------------------------------------------------------------------------------- losses


class TestContrastiveLosses:
    # Two anchors of different trajectories (groups 10 and 11), tau = 0.5.
    f = [(1.0, 0.0), (0.0, 2.0)]
    g = [(1.0, 1.0), (0.0, 1.0)]
    og = [[(1.0, -1.0), (0.0, 1.0)], [(1.0, 0.0), (9.0, 9.0)]]  # anchor 1's second is padding
    og_mask = [[True, True], [True, False]]
    tau = 0.5

    def expected(self, groups_differ=True):
        total = 0.0
        for i in range(2):
            s_pos = cos(self.f[i], self.g[i]) / self.tau
            intra = [cos(self.f[i], x) / self.tau
                     for x, m in zip(self.og[i], self.og_mask[i]) if m]
            inter = [cos(self.f[i], self.g[1 - i]) / self.tau] if groups_differ else []
            total += nce(s_pos, intra) + nce(s_pos, inter)
        return total / 2

    def test_l_f_equals_eq4_by_hand(self):
        t = torch.tensor
        got = contrastive_free(t(self.f), t(self.g), t(self.og), t(self.og_mask),
                               t([10, 11]), self.tau)
        assert got.item() == pytest.approx(self.expected(), rel=1e-6)
        # the numbers themselves: anchor 0 has cos sqrt(1/2) with its positive and one og
        a = math.sqrt(2)
        by_hand = (nce(a, [a, 0.0]) + nce(a, [0.0]) + nce(2.0, [0.0]) + nce(2.0, [a])) / 2
        assert got.item() == pytest.approx(by_hand, rel=1e-6)

    def test_l_p_equals_eq5_by_hand(self):
        # Eq. 5 has the form of Eq. 4 with (e_p, e_og, e_og') for (e_f, e_g, e_og).
        t = torch.tensor
        got = contrastive_perturbed(t(self.f), t(self.g), t(self.og), t(self.og_mask),
                                    t([10, 11]), self.tau)
        assert got.item() == pytest.approx(self.expected(), rel=1e-6)

    def test_same_trajectory_is_no_inter_negative(self):
        t = torch.tensor
        got = contrastive_free(t(self.f), t(self.g), t(self.og), t(self.og_mask),
                               t([10, 10]), self.tau)
        assert got.item() == pytest.approx(self.expected(groups_differ=False), rel=1e-6)

    def test_no_negatives_gives_zero(self):
        a = torch.tensor([[1.0, 2.0]])
        assert info_nce(a, a, torch.zeros((1, 0, 2))).item() == 0.0

    def test_gradient_flows_to_both_sides(self):
        f = torch.tensor(self.f, requires_grad=True)
        g = torch.tensor(self.g, requires_grad=True)
        contrastive_free(f, g, torch.tensor(self.og), torch.tensor(self.og_mask),
                         torch.tensor([10, 11]), self.tau).backward()
        assert f.grad.abs().sum() > 0 and g.grad.abs().sum() > 0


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


def test_total_loss_is_eq8():
    got = total_loss(torch.tensor(1.0), torch.tensor(10.0), torch.tensor(100.0),
                     torch.tensor(1000.0))
    assert got.item() == pytest.approx(1 + 0.2 * 10 + 100 + 1000)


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
    def test_sampled_rollout_never_traverses_the_deleted_edge(self, house):
        env, _ = house
        batch = env.batch([item(PER_BASED)] * 40)
        agent = Prefers(batch)  # always tries the deleted edge first when it stands at a or b
        res = sample_rollout(agent, batch, instructions(40), torch.Generator().manual_seed(0), 12)
        assert len(res.events) >= 40 and not any(ev.planned for ev in res.events)
        for b in range(40):
            path = batch.path(b)
            assert {"a", "b"} not in [{u, v} for u, v in zip(path, path[1:])]
            assert walks_only_navigable_edges(batch, b)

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

    def test_greedy_takes_the_best_remaining_action(self, house):
        env, _ = house
        batch = env.batch([item(PER_BASED)] * 3)
        res = greedy_rollout(Prefers(batch), batch, instructions(3), 6)
        assert res.events and all(ev.edge == ("a", "b") for ev in res.events[:3])
        assert all(batch.path(b)[1] == "e" for b in range(3))  # a's only other neighbour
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

    def test_teacher_follows_the_perturbation_aware_path(self, house):
        env, _ = house
        assert teacher_route(env.batch([item(PER_BASED)])) == ["e", "f", "b", "c", "d", "stop"]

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
    pool = PerturbedPool()
    free = item(PER_FREE)
    new = perturbed_item(free, table.step(PER_FREE, 1), None)
    with pytest.raises(ValueError, match="does not match"):
        pool.offer(new, PoolRecord(1, free.instr_id, ("a", "e"), "c"))
    pool.offer(new, PoolRecord(1, free.instr_id, ("a", "b"), "c"))
    pool.offer(new, PoolRecord(1, free.instr_id, ("a", "b"), "c"))
    assert len(pool) == 0  # not before the iteration ends (Algorithm 2, line 8)
    assert pool.commit() == 1 and len(pool) == 1 and new in pool
    with pytest.raises(ValueError, match="only perturbed"):
        PerturbedPool([free])


def test_perturbed_entries_are_the_built_benchmark(tmp_path):
    result = train(TrainConfig(variant="progressive", iters=12, perturb_prob=1.0, min_count=1,
                               batch_size=8), tmp_path / "run")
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


# ----------------------------------------------------------------------------- runs


def log_without_time(log):
    return [{k: v for k, v in r.items() if k != "seconds"} for r in log]


def test_seeded_runs_repeat(tmp_path):
    cfg = TrainConfig(variant="proper", iters=4, seed=7, min_count=1, batch_size=8)
    a = train(cfg, tmp_path / "a")
    b = train(cfg, tmp_path / "b")
    assert log_without_time(a.log) == log_without_time(b.log)
    for name in ("val_seen_per-free_predictions.json", "val_seen_per-based_predictions.json"):
        assert (tmp_path / "a/eval" / name).read_bytes() == \
            (tmp_path / "b/eval" / name).read_bytes()
    ma, _, _ = load_agent(tmp_path / "a")
    mb, _, _ = load_agent(tmp_path / "b")
    assert all(torch.equal(x, y) for x, y in zip(ma.state_dict().values(),
                                                 mb.state_dict().values()))
    c = train(TrainConfig(variant="proper", iters=4, seed=8, min_count=1, batch_size=8),
              tmp_path / "c")
    assert log_without_time(c.log) != log_without_time(a.log)


def test_ci_sized_demo_run_lowers_the_training_loss(tmp_path):
    run = tmp_path / "proper"
    result = train(TrainConfig(variant="proper", iters=50, min_count=1), run)
    losses = [r["loss"] for r in result.log]
    assert np.mean(losses[-10:]) < 0.85 * np.mean(losses[:10])
    assert result.results["train"]["last_loss"] < result.results["train"]["first_loss"]
    assert sum(1 for _ in open(run / "log.jsonl")) == 50
    assert (run / "checkpoints" / "last.pt").is_file() and (run / "vocab.json").is_file()
    assert max(r["pool"] for r in result.log) > 0 and max(r["lp"] for r in result.log) > 0
    ev = orjson.loads((run / "results.json").read_bytes())["eval"]["val_seen"]
    assert set(ev) == {"per-free", "per-based"}
    assert ev["per-based"]["num_per_based"] == ev["per-based"]["num_episodes"] == 6
    assert ev["per-free"]["num_episodes"] == 12
    for s in ev.values():
        assert s["invalid_moves"]["total"] == 0 and s["deleted_edge_moves"] == 0


def test_features_from_an_envdrop_tsv(tmp_path):
    store = ConnectivityStore(demo_inputs()[0])
    rng = np.random.default_rng(0)
    feats = {}
    for scan in ("demoLoft001", "demoHouse02", "demoOffice3"):
        for vp in store.scan(scan).nodes:
            feats[scan, vp] = rng.standard_normal((36, 3)).astype(np.float32)
    tsv = tmp_path / "feats.tsv"
    write_features(tsv, feats)
    back = read_features(tsv)
    assert back.dim == 3 and len(back) == len(feats)
    key = next(iter(feats))
    assert np.array_equal(back.panorama(*key), feats[key])
    assert view_index(math.radians(90), 0.0) == 15 and view_index(0.0, 0.6) == 24
    train(TrainConfig(variant="baseline", iters=2, min_count=1, features=str(tsv)),
          tmp_path / "run")
    model, _, _ = load_agent(tmp_path / "run")
    assert model.config.feature_dim == 6 + 3


def test_vocab_is_deterministic(tmp_path):
    assert tokenize("Turn LEFT, then stop.") == ["turn", "left", ",", "then", "stop", "."]
    v = Vocab.build(["b a", "a b", "c"], min_count=1)
    assert v.itos == ["<pad>", "<unk>", "a", "b", "c"]
    v.save(tmp_path / "v.json")
    assert Vocab.load(tmp_path / "v.json").itos == v.itos


# ------------------------------------------------------------------------------ CLI


def invoke(*args):
    return CliRunner().invoke(cli, [*map(str, args)])


def test_train_and_report_commands(tmp_path):
    run = tmp_path / "run"
    r = invoke("train", "--variant", "baseline", "--iters", 2, "--out", run, "--min-count", 1,
               "-q")
    assert r.exit_code == 0, r.output
    assert r.stdout == f"{run}\n" and r.stderr == ""
    r = invoke("train-report", run, run)
    assert r.exit_code == 0
    assert "| run (baseline) | ✗ | Per-based |" in r.stdout
    assert "Table 8 shape: variants, per-based val_seen" in r.stdout
    rows = orjson.loads(invoke("train-report", run, "--table", "8", "--format", "json").stdout)
    assert rows["table8"][0]["Variant"] == "baseline"
    r = invoke("train", "--iters", 2, "--out", run)
    assert r.exit_code == 1
    assert r.stderr == f"Error: {run} already exists - pass --force to replace the run there\n"


def test_train_command_errors(tmp_path):
    r = invoke("train", "--out", tmp_path / "x", "--data", tmp_path)
    assert r.exit_code == 1
    assert r.stderr == ("Error: --data given without --r2r, --connectivity - name all three, "
                        "or none for the bundled demo sample\n")
    assert not (tmp_path / "x").exists()
    r = invoke("train", "--out", tmp_path / "x", "--hidden", 5)
    assert r.exit_code == 2 and "hidden must be even" in r.stderr
    r = invoke("train-report", tmp_path)
    assert r.exit_code == 1
    assert r.stderr == (f"Error: {tmp_path}: not a run (no results.json) - pass the --out of a "
                        "finished pp-r2r train\n")


def test_train_command_records_the_gt_policy(tmp_path):
    run = tmp_path / "run"
    r = invoke("train", "--variant", "progressive", "--iters", 1, "--out", run, "--min-count", 1,
               "--gt-policy", "replan", "-q")
    assert r.exit_code == 0, r.output
    assert orjson.loads((run / "config.json").read_bytes())["config"]["gt_policy"] == "replan"
    r = invoke("train", "--out", tmp_path / "x", "--gt-policy", "nearest")
    assert r.exit_code == 2 and "'nearest' is not one of" in r.stderr
