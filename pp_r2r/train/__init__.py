"""PROPER training on PP-R2R: perturbed rollouts, Algorithm 2, contrastive losses, a small agent.

The optional extra ``train`` (PyTorch >= 2.2: ``pip install -e '.[train]'`` in the repository
folder). Nothing outside this subpackage and :mod:`pp_r2r.proper.losses` imports torch, and
the ``train`` / ``train-report`` commands import it only when they run.

Modules
-------
:mod:`~pp_r2r.train.vocab`
    The instruction tokenizer and the vocabulary built from the training instructions.
:mod:`~pp_r2r.train.data`
    Where the R2R and PP-R2R splits come from (the bundled demo by default) and the
    instruction-level items the loop trains and evaluates on.
:mod:`~pp_r2r.train.features`
    The precomputed image-feature TSV of EnvDrop (optional).
:mod:`~pp_r2r.train.env`
    A batched environment on :mod:`pp_r2r.core.navigation`: candidate features, teacher
    actions, deleted edges that block the agent's chosen move (no torch).
:mod:`~pp_r2r.train.model`
    A sequence-to-sequence agent whose last decoder hidden state is the trajectory encoding.
:mod:`~pp_r2r.train.rollout`
    Teacher-forced, sampled and greedy rollouts, with the perturbation of Section C.2.
:mod:`pp_r2r.proper`
    PROPER itself, model-agnostic: the items, Algorithm 2's pool, the sample selection,
    ``L_f`` and ``L_p`` (Eq. 4-5) and Eq. 8; this subpackage trains its agent with it.
:mod:`~pp_r2r.train.losses`
    The agent's ``L_IL`` (Eq. 6) and A2C ``L_RL`` (Eq. 7).
:mod:`~pp_r2r.train.config`
    :class:`~pp_r2r.train.config.TrainConfig`, every knob of a run (``config.json``).
:mod:`~pp_r2r.train.trainer`
    One run's agent, optimizer, pool and generators, and one iteration.
:mod:`~pp_r2r.train.checkpoint`
    Checkpoints: what ``--init`` starts from and ``--resume`` continues from.
:mod:`~pp_r2r.train.evaluation`
    The final greedy evaluation and the periodic validation.
:mod:`~pp_r2r.train.loop`
    :func:`~pp_r2r.train.loop.train`: a run directory, checkpoints, resuming, the log and
    the final evaluation.
:mod:`~pp_r2r.train.report`
    Tables shaped like the paper's Table 4 and Table 8 from run directories.
:mod:`~pp_r2r.train.aggregate`
    Runs of several seeds: mean and standard deviation per cell, and each variant against the
    baseline fine-tuned from the same checkpoint with the same seed (a t interval).
:mod:`~pp_r2r.train.figure`
    The paper's figure of SPL against the share of perturbed data, from the run logs.

References
----------
.. [1] "Towards Deviation-Robust Agent Navigation via Perturbation-Aware Contrastive Learning"
   (PROPER), Sections C.2-C.4 and D.1.
"""

from __future__ import annotations

from pp_r2r.proper.weights import TAU, ProperWeights

__all__ = ["VARIANTS", "LAMBDA_IL", "LAMBDA_F", "LAMBDA_P", "TAU", "require_torch"]

VARIANTS = ("baseline", "non-progressive", "progressive", "proper")
"""The training variants: IL+RL on R2R; plus every PP-R2R episode from the start; plus the
pool of Algorithm 2 instead; plus ``L_f`` and ``L_p``."""

LAMBDA_IL, LAMBDA_F, LAMBDA_P = ProperWeights()
"""``lambda_1``, ``lambda_2``, ``lambda_3`` of Eq. 8 (Section D.1), the defaults of
:class:`pp_r2r.proper.weights.ProperWeights`; ``TAU`` the temperature of Eq. 4-5."""


def require_torch():
    """Import and return :mod:`torch`, or raise :class:`~pp_r2r.errors.TrainError` saying how
    to install it."""
    from pp_r2r.errors import TrainError

    try:
        import torch
    except ImportError as err:  # pragma: no cover - the tests skip without torch
        raise TrainError(
            "PyTorch is not installed - from a checkout of pp-r2r: pip install -e '.[train]' "
            "(make install does it)"
        ) from err
    return torch
