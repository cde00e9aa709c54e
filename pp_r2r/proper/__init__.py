"""PROPER as a model-agnostic library: Algorithm 2's pool, the sample selection, L_f, L_p, Eq. 8.

Runs on Python 3.6+ with networkx 2.x or 3.x, numpy >= 1.17 and torch >= 1.2, and nothing
else, so that an agent codebase (EnvDrop, Recurrent-VLN-BERT, HAMT) can import it in its own
environment. ``pp_r2r.train`` trains pp-r2r's own agent with these same functions.

One training iteration with PROPER, in an agent's own loop
----------------------------------------------------------
::

    from pp_r2r import proper

    table = proper.PerturbationTable("connectivity/", radius="mean", policy="rejoin")
    pool = proper.ProgressivePool(table=table, seed=0)
    weights = proper.ProperWeights(il=0.2, free=1.0, perturbed=1.0)

    for n in range(1, iterations + 1):
        # 1. the batch: R2R instructions plus up to K items of the pool (committed before n)
        r2r = [proper.item_from_instruction(d) for d in env_batch]   # the loader's dicts
        based = pool.sample(k=K)                                      # per-based Items
        main = r2r + based        # feed main[i].as_instruction() to the env, row i
        plans = pool.plan(r2r, prob=1.0)     # one candidate deletable step per R2R item

        # 2. rollouts: sampled (anchors) and teacher-forced (positives) for every row of
        #    `main`; teacher-forced only for the `extra` rows: the perturbation-aware ground
        #    truths of each row's trajectory (its intra-negatives), on each one's own graph
        extra = [x for row in pool.intra(main, limit=4) for x in row]
        # 3. Algorithm 2, lines 4-6: the R2R rollouts matched to their GT through the planned
        #    step are perturbed by Algorithm 1 and queued
        for it, traj, plan in zip(r2r, trajectories, plans):   # traj["path"] of the rollout
            pool.collect(it, traj["path"], n, plan)

        # 4. the losses: which rows are e_f, e_g, e_og, e_p, e_og', e_m
        s = proper.select_samples(main + extra, n_sampled=len(main))
        f, p = s.free, s.perturbed
        l_f = proper.contrastive_free(
            sampled_h[f.anchors], teacher_h[f.positives],
            *proper.gather_negatives(teacher_h, f.intra),
            groups=torch.tensor(f.groups), tau=0.1)
        l_p = proper.contrastive_perturbed(
            sampled_h[p.anchors], teacher_h[p.positives],
            *proper.gather_negatives(teacher_h, p.intra),
            groups=torch.tensor(p.groups), tau=0.1)
        loss = proper.proper_objective(l_rl, l_il, l_f, l_p, weights)   # Eq. 8
        loss.backward(); optimizer.step()

        # 5. M_{n-1}^p <- M_{n-1}^p U M_n^p: used from iteration n + 1 on
        added = pool.commit()
        log(pool.log(free_items=len(train_instructions)))   # pool size, perturbed share

    # a checkpoint keeps the pool with the model: pool.state() is JSON-able; to resume,
    # pool.load_state(saved, {it.instr_id: it for it in train_items}) on a fresh pool

``sampled_h`` / ``teacher_h`` are the ``(B, D)`` trajectory encodings of the sampled and
teacher-forced rollouts (the action decoder's hidden state at each row's last step).

Public API
----------
Items (:mod:`~pp_r2r.proper.items`)
    :class:`Item` (``instr_id``, ``entry``, ``instruction``, ``group``, ``step``),
    :func:`make_items` (PP-R2R / R2R entries -> items), :func:`item_from_instruction` (a
    loader's instruction dict -> item), :meth:`Item.as_instruction` (back), :func:`r2r_item`.
Losses (:mod:`~pp_r2r.proper.losses`, imports torch)
    :func:`info_nce`, :func:`in_batch_negatives`, :func:`gather_negatives`,
    :func:`contrastive_free` (Eq. 4, ``L_f``), :func:`contrastive_perturbed` (Eq. 5, ``L_p``),
    :func:`proper_objective` (Eq. 8) with :class:`ProperWeights`, :data:`TAU`.
Selection (:mod:`~pp_r2r.proper.selection`)
    :func:`select_samples` -> :class:`Selection` of two :class:`Contrast` (anchors,
    positives, intra, inter, groups).
Pool (:mod:`~pp_r2r.proper.pool`)
    :class:`PerturbationTable` (Algorithm 1 via :mod:`pp_r2r.core.perturb`),
    :func:`gt_matched`, :func:`matched_steps`, :func:`viewpoints`, :func:`plan_perturbations`,
    :func:`intra_items`, :class:`ProgressivePool` (``plan``, ``intra``, ``collect``,
    ``offer``, ``commit``, ``sample``, ``size``, ``share``, ``log``, ``state``,
    ``load_state``), :class:`PoolRecord`,
    :func:`cut_entry`, :func:`perturbed_entry`, :func:`perturbed_item`.

References
----------
.. [1] "Towards Deviation-Robust Agent Navigation via Perturbation-Aware Contrastive Learning"
   (PROPER), Sections C.2-C.4, Algorithm 2, Eq. 4, 5 and 8.
"""

import sys
from importlib import import_module

_EXPORTS = {
    "items": ("Item", "item_from_instruction", "make_items", "r2r_item"),
    "weights": ("TAU", "ProperWeights"),
    "losses": ("info_nce", "in_batch_negatives", "gather_negatives", "contrastive_free",
               "contrastive_perturbed", "proper_objective"),
    "selection": ("Contrast", "Selection", "select_samples"),
    "pool": ("PerturbationTable", "PoolRecord", "ProgressivePool", "cut_entry", "gt_matched",
             "matched_steps", "viewpoints", "perturbed_entry", "perturbed_item",
             "plan_perturbations", "intra_items"),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    """The public names, each imported from its module on first use (PEP 562, Python 3.7+):
    ``import pp_r2r.proper.weights`` then needs neither torch nor numpy."""
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError("module {!r} has no attribute {!r}".format(__name__, name))
    value = getattr(import_module("pp_r2r.proper." + module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


if sys.version_info < (3, 7):  # no module __getattr__: every name is imported now
    for _name in __all__:
        try:
            __getattr__(_name)
        except ImportError:  # without torch: all but the losses
            if _WHERE[_name] != "losses":
                raise
