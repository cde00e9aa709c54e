"""pp_r2r.proper, the model-agnostic PROPER: L_f and L_p against numbers worked out by hand from
Eq. 4-5, Eq. 8, the sample selection of Section C.4 on a hand-made batch, and Algorithm 2's
pool on the house graph of conftest."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from pp_r2r import proper  # noqa: E402
from pp_r2r.proper import (  # noqa: E402
    Item, PerturbationTable, ProgressivePool, ProperWeights, contrastive_free,
    contrastive_perturbed, gather_negatives, make_items, matched_steps, proper_objective,
    select_samples)

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_scan  # noqa: E402


def unit(degrees: float) -> tuple[float, float]:
    r = math.radians(degrees)
    return math.cos(r), math.sin(r)


# -------------------------------------------------------------------------- L_f, L_p, Eq. 8


def test_l_f_is_eq4_worked_by_hand():
    """Two anchors of two trajectories, tau = 0.5, so s = 2 cos.

    anchor 0: e_f at 0 deg, e_g at 60 deg (s = 1), e_og at 90 deg (s = 0), e_m = e_g of anchor
    1 at 90 deg (s = 0): both terms are -log(e / (e + 1)) = log(1 + e^-1).
    anchor 1: e_f at 90 deg, e_g at 90 deg (s = 2), e_og at 180 deg (s = 0), e_m = e_g of
    anchor 0 at 60 deg (cos 30 deg, s = sqrt 3): log(1 + e^-2) + log(1 + e^(sqrt 3 - 2)).
    """
    e_f = torch.tensor([unit(0), unit(90)])
    e_g = torch.tensor([unit(60), unit(90)])
    e_og = torch.tensor([[unit(90)], [unit(180)]])
    got = contrastive_free(e_f, e_g, e_og, None, torch.tensor([1, 2]), tau=0.5)
    by_hand = (2 * math.log(1 + math.exp(-1)) + math.log(1 + math.exp(-2))
               + math.log(1 + math.exp(math.sqrt(3) - 2))) / 2
    assert by_hand == pytest.approx(0.6608, abs=1e-4)  # 0.62652 + 0.12693 + 0.56816, halved
    assert got.item() == pytest.approx(by_hand, rel=1e-6)


def test_l_p_is_eq5_worked_by_hand():
    """Two anchors of the SAME trajectory (group 7): no inter-negative between them; a masked
    pad; lengths do not matter (cosine). tau = 0.5.

    anchor 0: e_p = (3, 0), e_og at 0 deg (s = 2), e_og' at 120 deg (s = -1) and 60 deg
    (s = 1): log(1 + e^-3 + e^-1). anchor 1: e_p at 90 deg, e_og at 90 deg (s = 2), e_og' at
    0 deg (s = 0) and a pad: log(1 + e^-2).
    """
    e_p = torch.tensor([[3.0, 0.0], unit(90)])
    e_og = torch.tensor([unit(0), unit(90)])
    e_og2 = torch.tensor([[unit(120), unit(60)], [unit(0), (5.0, 5.0)]])
    mask = torch.tensor([[True, True], [True, False]])
    got = contrastive_perturbed(e_p, e_og, e_og2, mask, torch.tensor([7, 7]), tau=0.5)
    by_hand = (math.log(1 + math.exp(-3) + math.exp(-1)) + math.log(1 + math.exp(-2))) / 2
    assert by_hand == pytest.approx(0.2380, abs=1e-4)  # (0.34900 + 0.12693) / 2
    assert got.item() == pytest.approx(by_hand, rel=1e-6)


def test_a_loss_without_anchors_is_zero():
    none = torch.zeros((0, 2))
    got = contrastive_free(none, none, torch.zeros((0, 0, 2)), None, torch.zeros(0), 0.5)
    assert got.item() == 0.0


def test_eq8_weights():
    w = ProperWeights(il=0.5, free=2.0, perturbed=3.0)
    assert proper_objective(1.0, 10.0, 100.0, 1000.0, w) == 1 + 5 + 200 + 3000
    assert proper_objective(1.0, 10.0, 100.0, 1000.0) == pytest.approx(1 + 2 + 100 + 1000)


def test_gather_negatives_pads_and_masks():
    enc = torch.tensor([[1.0, 0.0], [0.0, 1.0], [2.0, 2.0]])
    neg, mask = gather_negatives(enc, [[2, 0], [], [1]])
    assert neg.tolist() == [[[2.0, 2.0], [1.0, 0.0]], [[0.0, 0.0], [0.0, 0.0]],
                            [[0.0, 1.0], [0.0, 0.0]]]
    assert mask.tolist() == [[True, True], [False, False], [True, False]]


# ----------------------------------------------------------------------------- selection

# Rows 0-4 are rolled out (sampled) and teacher-forced; rows 5-9 only teacher-forced.
BATCH = [
    Item("5_0", {}, "x", 5),                     # 0: R2R, path 5
    Item("9_1", {}, "y", 9),                     # 1: R2R, path 9, cut during its rollout
    Item("12_0", {}, "z", 12),                   # 2: R2R, path 12
    Item("1000000005002_0", {}, "x", 5, 2),      # 3: pool, path 5 step 2
    Item("1000000012001_0", {}, "z", 12, 1),     # 4: pool, path 12 step 1
    Item("1000000005000_0", {}, "x", 5, 0),      # 5: path 5 step 0
    Item("1000000005002_0", {}, "x", 5, 2),      # 6: the same as row 3: counted once
    Item("1000000012003_0", {}, "z", 12, 3),     # 7: path 12 step 3
    Item("1000000005001_1", {}, "w", 5, 1),      # 8: path 5, ANOTHER instruction: neither
    Item("1000000009000_1", {}, "y", 9, 0),      # 9: path 9 step 0 (its anchor was cut)
]


def test_selection_of_a_hand_made_batch():
    s = select_samples(BATCH, 5, cut=[1])
    assert s.free.anchors == s.free.positives == [0, 2]   # e_f / e_g; row 1 was cut
    assert s.free.intra == [[3, 5], [4, 7]]               # e_og
    assert s.free.inter == [[2], [0]]                     # e_m
    assert s.free.groups == [5, 12]
    assert s.perturbed.anchors == s.perturbed.positives == [3, 4]   # e_p / e_og
    assert s.perturbed.intra == [[5], [7]]                           # e_og'
    assert s.perturbed.inter == [[4], [3]]
    assert s.perturbed.groups == [5, 12]


def test_selection_keeps_one_trajectory_out_of_its_own_inter_negatives():
    batch = [Item("5_0", {}, "x", 5), Item("5_1", {}, "x2", 5), Item("6_0", {}, "v", 6)]
    s = select_samples(batch, 3)
    assert s.free.inter == [[2], [2], [0, 1]]
    assert s.free.intra == [[], [], []]
    assert select_samples(batch, 0).free.anchors == []
    with pytest.raises(ValueError, match="n_sampled 4"):
        select_samples(batch, 4)


def test_selection_drives_the_losses():
    """The rows the selection picks, fed to L_f, give the loss of those rows by hand."""
    enc = torch.tensor([unit(a) for a in (0, 0, 90, 60, 0, 90, 60, 180, 0, 0)])
    s = select_samples(BATCH, 5, cut=[1])
    f = s.free
    got = contrastive_free(enc[f.anchors], enc[f.positives], *gather_negatives(enc, f.intra),
                           groups=torch.tensor(f.groups), tau=1.0)
    # same encodings for sampled and teacher rows: anchor 0 (0 deg) has s+ = 1, intra rows 3
    # (60 deg) and 5 (90 deg), inter row 2 (90 deg); anchor 2 (90 deg) has s+ = 1, intra rows
    # 4 (0 deg) and 7 (180 deg), inter row 0 (0 deg).
    nce = lambda negs: math.log(1 + sum(math.exp(n - 1) for n in negs))  # noqa: E731
    by_hand = (nce([0.5, 0.0]) + nce([0.0]) + nce([0.0, 0.0]) + nce([0.0])) / 2
    assert got.item() == pytest.approx(by_hand, rel=1e-6)


# ------------------------------------------------------------------------------ the pool
#   a --- b --- c --- d --- t
#   |     |     |
#   e --- f --- g
# Path a-b-c-d: step 0 deleted gives a-e-f-b-c-d, step 1 gives a-b-f-g-c-d (rejoin at c).


@pytest.fixture
def table(tmp_path):
    write_scan(tmp_path / "conn", "house", HOUSE, HOUSE_EDGES)
    return PerturbationTable(tmp_path / "conn", radius=None)


def free_items():
    return make_items([house_entry(1, ["a", "b", "c", "d"]), house_entry(2, ["e", "f", "g"])])


def test_a_matched_rollout_is_perturbed_and_joins_from_the_next_iteration(table):
    items = free_items()   # 1_0, 1_1, 1_2, 2_0, 2_1, 2_2
    pool = ProgressivePool(table=table, seed=0)
    step0 = table.step(items[0].entry, 0)
    assert pool.collect(items[0], ["a", "b", "c", "d"], 1, step0)
    assert pool.size == 0 and pool.pending == 1 and pool.sample(k=5) == []
    assert pool.commit() == 1
    (new,) = pool.sample(k=5)
    assert new.entry["path"] == ["a", "e", "f", "b", "c", "d"]
    assert new.entry["perturbation"]["deleted_edge"] == ["a", "b"]
    assert (new.instr_id, new.group, new.step) == ("1000000001000_0", 1, 0)
    assert new.entry["original_path"] == ["a", "b", "c", "d"]
    assert pool.records[0] == proper.PoolRecord(1, "1_0", ("a",), "b")
    step1 = table.step(items[1].entry, 1)
    assert pool.collect(items[1], ["a", "b", "c"], 2, step1)   # stopped at c: matched at 1
    pool.commit()
    assert pool.items[1].entry["path"] == ["a", "b", "f", "g", "c", "d"]


def test_only_gt_matched_rollouts_are_collected(table):
    it = free_items()[0]
    pool = ProgressivePool(table=table)
    step1 = table.step(it.entry, 1)
    assert not pool.collect(it, ["a", "b", "f"], 1, step1)   # left the GT at step 1
    assert not pool.collect(it, ["a", "e", "f", "b", "c"], 1, table.step(it.entry, 0))
    assert not pool.collect(it, ["a", "b", "c", "d"], 1, None)   # nothing planned
    assert pool.commit() == 0 and pool.size == 0
    assert matched_steps(["a", "b", "f"], ["a", "b", "c", "d"]) == 1
    assert matched_steps(["x", "b"], ["a", "b"]) == 0


def test_a_codebases_trajectory_records_are_matched(table):
    """traj["path"] as EnvDrop keeps it: (viewpoint, heading, elevation), one record per turn."""
    it = free_items()[0]
    pool = ProgressivePool(table=table)
    traj = [("a", 0.0, 0.0), ("a", 0.52, 0.0), ("b", 0.52, 0.0), ("b", 1.05, 0.0), ("f", 0, 0)]
    assert matched_steps(traj, ["a", "b", "c", "d"]) == 1
    assert pool.collect(it, traj, 1, table.step(it.entry, 0))       # a -> b: matched at step 0
    assert not pool.collect(it, traj, 1, table.step(it.entry, 1))   # b -> f: left at step 1


def test_no_duplicates_and_the_share(table):
    items = free_items()
    pool = ProgressivePool(table=table)
    p = table.step(items[0].entry, 0)
    pool.collect(items[0], ["a", "b"], 1, p)
    pool.collect(items[0], ["a", "b", "c"], 1, p)     # the same item twice in one iteration
    assert pool.commit() == 1
    pool.collect(items[0], ["a", "b"], 2, p)          # and again later
    assert pool.commit() == 0
    pool.collect(items[1], ["a", "b"], 2, p)          # another instruction: another item
    assert pool.commit() == 1
    assert pool.size == len(pool) == 2
    assert pool.share(free_items=6) == pytest.approx(2 / 8)
    assert pool.log(6) == {"pool": 2, "pool_share": pytest.approx(0.25)}
    assert ProgressivePool().share(0) == 0.0
    with pytest.raises(ValueError, match="only perturbed"):
        ProgressivePool([items[0]])


def fill(table, seed):
    """Three iterations of plan -> collect (every rollout follows its GT) -> commit -> sample."""
    items = free_items()
    pool = ProgressivePool(table=table, seed=seed)
    seen = []
    for n in (1, 2, 3):
        plans = pool.plan(items, prob=0.7)
        for it, plan in zip(items, plans):
            pool.collect(it, it.entry["path"], n, plan)
        pool.commit()
        seen.append(([None if p is None else p.step for p in plans],
                     [x.instr_id for x in pool.sample(k=3)]))
    return seen, [x.key for x in pool.items]


def test_the_pool_is_deterministic_with_a_seed(table):
    seen, keys = fill(table, seed=3)
    assert fill(table, seed=3) == (seen, keys)
    assert len(set(keys)) == len(keys)                  # no item twice
    planned = {(g, k, p) for (plans, _), n in zip(seen, (1, 2, 3))
               for (g, k), p in zip([(1, 0), (1, 1), (1, 2), (2, 0), (2, 1), (2, 2)], plans)
               if p is not None}
    assert set(keys) == planned                          # every planned, matched rollout in


def test_item_round_trip_through_a_loaders_dict():
    it = make_items([house_entry(1, ["a", "b"])])[1]
    d = it.as_instruction()
    assert d["instr_id"] == "1_1" and d["instructions"] == "walk" and d["path"] == ["a", "b"]
    back = proper.item_from_instruction(d)
    assert (back.instr_id, back.instruction, back.group, back.step) == ("1_1", "walk", 1, None)


@pytest.mark.slow  # a fresh interpreter importing torch: make test-fast leaves it out
def test_the_package_imports_torch_only_for_the_losses():
    code = ("import sys\nimport pp_r2r.proper.weights\nimport pp_r2r.proper.pool\n"
            "print('torch' in sys.modules)\n"
            "from pp_r2r.proper import contrastive_free\nprint('torch' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "True"]



def test_intra_items_are_the_other_perturbations_of_the_trajectory(table):
    free = free_items()[0]                        # a-b-c-d: steps 0 and 1 deletable
    based = table.item(free, table.step(free.entry, 0))
    rng = np.random.default_rng(0)
    (of_free, of_based) = proper.intra_items([free, based], table, rng, limit=4)
    assert [x.step for x in of_free] == [0, 1]   # e_og
    assert [x.step for x in of_based] == [1]     # e_og': its own step left out
    assert all(x.group == 1 and x.index == 0 for x in of_free + of_based)
    (one,) = proper.intra_items([free], table, rng, limit=1)
    assert len(one) == 1 and one[0].step in (0, 1)


def test_the_documented_iteration_runs(table):
    """The loop of pp_r2r/proper/__init__.py, with random encodings in place of an agent:
    the pool fills from matched rollouts, L_f and L_p are finite, Eq. 8 takes them."""
    items = free_items()
    pool = ProgressivePool(table=table, seed=0)
    gen = torch.Generator().manual_seed(0)
    for n in (1, 2, 3):
        r2r = [proper.item_from_instruction(it.as_instruction()) for it in items]
        based = pool.sample(k=4)
        main = r2r + based
        plans = pool.plan(r2r, prob=1.0)
        extra = [x for row in pool.intra(main, limit=4) for x in row]
        for it, plan in zip(r2r, plans):
            pool.collect(it, it.entry["path"], n, plan)     # every rollout follows its GT
        sampled_h = torch.randn((len(main), 8), generator=gen)
        teacher_h = torch.randn((len(main) + len(extra), 8), generator=gen)
        s = select_samples(main + extra, n_sampled=len(main))
        f, p = s.free, s.perturbed
        l_f = contrastive_free(sampled_h[f.anchors], teacher_h[f.positives],
                               *gather_negatives(teacher_h, f.intra),
                               groups=torch.tensor(f.groups), tau=0.1)
        l_p = contrastive_perturbed(sampled_h[p.anchors], teacher_h[p.positives],
                                    *gather_negatives(teacher_h, p.intra),
                                    groups=torch.tensor(p.groups), tau=0.1)
        loss = proper_objective(torch.tensor(1.0), torch.tensor(1.0), l_f, l_p)
        assert math.isfinite(loss.item()) and l_f.item() > 0
        assert len(p.anchors) == len(based) and (n == 1) == (l_p.item() == 0.0)
        pool.commit()
    assert pool.size > 0 and pool.log(len(items))["pool_share"] == pool.size / (pool.size + 6)


def test_a_saved_pool_is_the_same_pool_again(table):
    import json

    items = free_items()
    pool = ProgressivePool(table=table, seed=5)
    for n in (1, 2):
        for it, plan in zip(items, pool.plan(items, prob=1.0)):
            pool.collect(it, it.entry["path"], n, plan)
        pool.commit()
    saved = json.loads(json.dumps(pool.state()))
    again = ProgressivePool(table=table, seed=99)
    again.load_state(saved, {it.instr_id: it for it in items})
    assert [x.key for x in again.items] == [x.key for x in pool.items]
    assert [x.entry for x in again.items] == [x.entry for x in pool.items]
    assert again.records == pool.records
    assert [x.key for x in again.sample(k=3)] == [x.key for x in pool.sample(k=3)]
    with pytest.raises(ValueError, match="empty pool"):
        again.load_state(saved, {it.instr_id: it for it in items})
    bad = [[items[0].instr_id, 0, [1, items[0].instr_id, ["a", "e"], "b"]]]
    with pytest.raises(ValueError, match="does not match"):
        ProgressivePool(table=table).restore_rows(bad, {items[0].instr_id: items[0]})
