"""The losses of PROPER: ``L_f``, ``L_p`` (Eq. 4-5), ``L_IL`` (Eq. 6), ``L_RL`` (Eq. 7), Eq. 8.

Trajectory encodings (Section C.4, Table 3 of the paper)
-------------------------------------------------------
``e_f``
    a perturbation-free trajectory: the agent's sampled rollout on an R2R instruction;
``e_p``
    a perturbation-based trajectory: its sampled rollout on a perturbed episode;
``e_g``
    the ground truth, teacher-forced along the R2R path;
``e_og``
    a perturbation-aware ground truth, teacher-forced along the path of Eq. 2-3;
``e_og'``
    a perturbation-aware ground truth of the same trajectory for *another* deleted step;
``e_m``
    other instances of the minibatch (inter-negatives).

Each is the decoder's last hidden state (:mod:`pp_r2r.train.model`).

Pinned choices
--------------
* ``sim`` is the cosine similarity; each InfoNCE term is computed with ``logsumexp`` for
  stability (the same number as the fraction of Eq. 4-5).
* **Inter-negatives** ``e_m`` of an anchor are the *positives* of the other anchors of the same
  loss in the minibatch (``e_g`` for ``L_f``, ``e_og`` for ``L_p``), leaving out those of the same
  original trajectory (its perturbations are intra-, not inter-negatives): the in-batch
  negatives of SimCLR / CLIP. An anchor without any negative of a kind gets 0 for that term
  (``-log 1``).
* ``L_f`` and ``L_p`` are means over their anchors; ``L_IL`` and ``L_RL`` are sums over the steps
  of the batch divided by the number of steps (EnvDrop's ``normalize_loss="total"``).
* ``L_RL`` is EnvDrop's A2C: discounted returns (``gamma = 0.9``) bootstrapped by the critic
  where the step limit cut an episode, advantage ``A_t = R_t - V_t`` (no gradient), plus the
  critic's ``0.5 (R_t - V_t)^2`` and an entropy bonus ``0.01 H_t``.
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F

from pp_r2r.train import LAMBDA_F, LAMBDA_IL, LAMBDA_P, TAU

__all__ = [
    "LAMBDA_IL",
    "LAMBDA_F",
    "LAMBDA_P",
    "TAU",
    "info_nce",
    "in_batch_negatives",
    "contrastive_free",
    "contrastive_perturbed",
    "il_loss",
    "a2c_loss",
    "total_loss",
]


def info_nce(anchor: torch.Tensor, positive: torch.Tensor, negatives: torch.Tensor,
             negative_mask: torch.Tensor | None = None, tau: float = TAU) -> torch.Tensor:
    """One InfoNCE term per anchor: ``-log(e^{s+} / (e^{s+} + sum_k e^{s-_k}))``.

    Parameters
    ----------
    anchor, positive : ``N x D``
    negatives : ``N x K x D``
    negative_mask : ``N x K`` bool, optional
        Which negatives are real (all, if ``None``).
    tau : float
        Temperature; ``s = cos(., .) / tau``.

    Returns
    -------
    ``N`` tensor.

    Examples
    --------
    An anchor identical to its positive, and one orthogonal negative: ``-log(e^1 / (e^1 + e^0))``.

    >>> a = torch.tensor([[1.0, 0.0]])
    >>> round(info_nce(a, a, torch.tensor([[[0.0, 2.0]]]), tau=1.0).item(), 6)
    0.313262
    """
    pos = F.cosine_similarity(anchor, positive, dim=-1) / tau
    if negatives.shape[1] == 0:
        return torch.zeros_like(pos)
    neg = F.cosine_similarity(anchor.unsqueeze(1), negatives, dim=-1) / tau
    if negative_mask is not None:
        neg = neg.masked_fill(~negative_mask, float("-inf"))
    return torch.logsumexp(torch.cat([pos.unsqueeze(1), neg], dim=1), dim=1) - pos


def in_batch_negatives(positives: torch.Tensor, groups: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor]:
    """``e_m`` of every anchor: the others' positives, ``N x N x D``, and the ``N x N`` mask of
    those from another original trajectory (``groups`` differ)."""
    n = positives.shape[0]
    return positives.unsqueeze(0).expand(n, -1, -1), groups[:, None] != groups[None, :]


def _mean(x: torch.Tensor) -> torch.Tensor:
    return x.mean() if x.numel() else x.sum()


def contrastive_free(e_f: torch.Tensor, e_g: torch.Tensor, e_og: torch.Tensor,
                     og_mask: torch.Tensor, groups: torch.Tensor, tau: float = TAU
                     ) -> torch.Tensor:
    """``L_f`` of Eq. 4, the mean over the perturbation-free anchors.

    ``-log(e^{s(f,g)} / (e^{s(f,g)} + sum_og e^{s(f,og)})) - log(e^{s(f,g)} / (e^{s(f,g)} +
    sum_m e^{s(f,m)}))`` with ``s = cos / tau``.

    Parameters
    ----------
    e_f : ``N x D``
        The agent's perturbation-free trajectories (anchors).
    e_g : ``N x D``
        Their ground truths (positives).
    e_og : ``N x K x D``, og_mask : ``N x K`` bool
        Intra-negatives: perturbation-aware ground truths of the same trajectory.
    groups : ``N`` int
        Original path id of each anchor (for ``e_m``, see :func:`in_batch_negatives`).
    tau : float
    """
    intra = info_nce(e_f, e_g, e_og, og_mask, tau)
    neg, mask = in_batch_negatives(e_g, groups)
    return _mean(intra + info_nce(e_f, e_g, neg, mask, tau))


def contrastive_perturbed(e_p: torch.Tensor, e_og: torch.Tensor, e_og2: torch.Tensor,
                          og2_mask: torch.Tensor, groups: torch.Tensor, tau: float = TAU
                          ) -> torch.Tensor:
    """``L_p`` of Eq. 5, the mean over the perturbation-based anchors.

    Parameters
    ----------
    e_p : ``N x D``
        The agent's trajectories on perturbed episodes (anchors).
    e_og : ``N x D``
        Their perturbation-aware ground truths, same deleted step (positives).
    e_og2 : ``N x K x D``, og2_mask : ``N x K`` bool
        Intra-negatives ``e_og'``: perturbation-aware ground truths of the same trajectory with
        another deleted step.
    groups : ``N`` int
        Original path id of each anchor.
    tau : float
    """
    intra = info_nce(e_p, e_og, e_og2, og2_mask, tau)
    neg, mask = in_batch_negatives(e_og, groups)
    return _mean(intra + info_nce(e_p, e_og, neg, mask, tau))


def il_loss(logits: Sequence[torch.Tensor], targets: torch.Tensor, mask: torch.Tensor
            ) -> torch.Tensor:
    """``L_IL`` of Eq. 6: ``sum_t -log p_t(a*_t)`` over the valid steps, over their number.

    Parameters
    ----------
    logits : sequence of ``B x C_t``
        Per step (the candidate count may change between steps); masked moves ``-inf``.
    targets : ``T x B`` int
        The teacher's actions ``a*_t``.
    mask : ``T x B`` bool
        Steps at which the episode was running.

    >>> lg = [torch.tensor([[0.0, 0.0]]), torch.tensor([[0.0, float("-inf"), 0.0]])]
    >>> t, m = torch.tensor([[1], [2]]), torch.tensor([[True], [True]])
    >>> round(il_loss(lg, t, m).item(), 6)  # (log 2 + log 2) / 2
    0.693147
    """
    total = logits[0].new_zeros(())
    for t, lg in enumerate(logits):
        m = mask[t]
        if m.any():
            logp = torch.log_softmax(lg[m], dim=1)
            total = total - logp.gather(1, targets[t][m].unsqueeze(1)).sum()
    return total / mask.sum().clamp(min=1)


def a2c_loss(log_probs: torch.Tensor, entropies: torch.Tensor, values: torch.Tensor,
             rewards: torch.Tensor, mask: torch.Tensor, last_value: torch.Tensor,
             unfinished: torch.Tensor, gamma: float = 0.9, entropy_weight: float = 0.01
             ) -> dict[str, torch.Tensor]:
    """``L_RL`` of Eq. 7 (A2C): ``sum_t -log p_t(a_t) A_t`` plus critic and entropy terms.

    Parameters
    ----------
    log_probs, entropies, values, rewards : ``T x B``
        Of the actions taken (after any masking), per step.
    mask : ``T x B`` bool
        Steps at which the episode was running.
    last_value : ``B``
        Critic value after the last step (bootstraps the episodes the limit cut).
    unfinished : ``B`` bool
        Episodes that had not stopped when the rollout ended.

    Returns
    -------
    dict with ``loss`` (policy + critic - entropy, over the number of steps), ``policy``,
    ``critic``, ``entropy``.
    """
    m = mask.to(values.dtype)
    ret = last_value.detach() * unfinished.to(values.dtype)
    policy = critic = ent = values.new_zeros(())
    for t in range(values.shape[0] - 1, -1, -1):
        ret = ret * gamma + rewards[t]
        adv = (ret - values[t]).detach()
        policy = policy - (log_probs[t] * adv * m[t]).sum()
        critic = critic + 0.5 * (((ret - values[t]) ** 2) * m[t]).sum()
        ent = ent + (entropies[t] * m[t]).sum()
    n = m.sum().clamp(min=1)
    policy, critic, ent = policy / n, critic / n, ent / n
    return {"loss": policy + critic - entropy_weight * ent, "policy": policy,
            "critic": critic, "entropy": ent}


def total_loss(l_rl: torch.Tensor, l_il: torch.Tensor, l_f: torch.Tensor | float = 0.0,
               l_p: torch.Tensor | float = 0.0, lambda_il: float = LAMBDA_IL,
               lambda_f: float = LAMBDA_F, lambda_p: float = LAMBDA_P) -> torch.Tensor:
    """Eq. 8: ``L = L_RL + lambda_1 L_IL + lambda_2 L_f + lambda_3 L_p``.

    >>> total_loss(torch.tensor(1.0), torch.tensor(2.0), torch.tensor(3.0), torch.tensor(4.0))
    tensor(8.4000)
    """
    return l_rl + lambda_il * l_il + lambda_f * l_f + lambda_p * l_p
