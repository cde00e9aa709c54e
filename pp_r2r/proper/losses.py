"""PROPER's contrastive losses ``L_f`` and ``L_p`` (Eq. 4-5) and Eq. 8 (torch >= 1.1; Python 3.6+).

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

Each is a ``(B, D)`` row of an encodings tensor: whatever the agent summarises a trajectory
with, the action decoder's hidden state at the last step in the paper. Which rows play which
part is :func:`pp_r2r.proper.selection.select_samples`'s answer.

Pinned choices
--------------
* ``sim`` is the cosine similarity; each InfoNCE term is computed with ``logsumexp`` for
  stability (the same number as the fraction of Eq. 4-5).
* **Inter-negatives** ``e_m`` of an anchor are the *positives* of the other anchors of the same
  loss in the minibatch (``e_g`` for ``L_f``, ``e_og`` for ``L_p``), leaving out those of the same
  original trajectory (its perturbations are intra-, not inter-negatives): the in-batch
  negatives of SimCLR / CLIP. An anchor without any negative of a kind gets 0 for that term
  (``-log 1``).
* ``L_f`` and ``L_p`` are means over their anchors (0 without any anchor).
"""

from typing import Optional, Sequence, Tuple, Union

import torch
import torch.nn.functional as F

from pp_r2r.proper.weights import TAU, ProperWeights

__all__ = [
    "TAU",
    "ProperWeights",
    "info_nce",
    "in_batch_negatives",
    "gather_negatives",
    "contrastive_free",
    "contrastive_perturbed",
    "proper_objective",
]

def info_nce(anchor: torch.Tensor, positive: torch.Tensor, negatives: torch.Tensor,
             negative_mask: Optional[torch.Tensor] = None, tau: float = TAU) -> torch.Tensor:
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
    # both sides of the same shape: no broadcasting asked of older torch versions
    neg = F.cosine_similarity(anchor.unsqueeze(1).expand_as(negatives), negatives, dim=-1) / tau
    if negative_mask is not None:
        neg = neg.masked_fill(~negative_mask.bool(), float("-inf"))
    return torch.logsumexp(torch.cat([pos.unsqueeze(1), neg], dim=1), dim=1) - pos


def in_batch_negatives(positives: torch.Tensor, groups: torch.Tensor
                       ) -> Tuple[torch.Tensor, torch.Tensor]:
    """``e_m`` of every anchor: the others' positives, ``N x N x D``, and the ``N x N`` mask of
    those from another original trajectory (``groups`` differ)."""
    n = positives.shape[0]
    return positives.unsqueeze(0).expand(n, -1, -1), groups[:, None] != groups[None, :]


def gather_negatives(encodings: torch.Tensor, rows: Sequence[Sequence[int]]
                     ) -> Tuple[torch.Tensor, torch.Tensor]:
    """The ``N x K x D`` negatives and their ``N x K`` mask from per-anchor row lists
    (``K`` the longest list; shorter ones padded with masked zeros).

    ``rows[i]`` are the rows of ``encodings`` (``B x D``) that are anchor ``i``'s negatives of
    one kind, e.g. :attr:`~pp_r2r.proper.selection.Contrast.intra`.

    >>> neg, mask = gather_negatives(torch.eye(3), [[2], [0, 1]])
    >>> neg[0].tolist(), mask.tolist()
    ([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]], [[True, False], [True, True]])
    """
    k = max((len(r) for r in rows), default=0)
    neg = encodings.new_zeros((len(rows), k, encodings.shape[-1]))
    mask = torch.zeros((len(rows), k), dtype=torch.bool, device=encodings.device)
    for i, idx in enumerate(rows):
        if len(idx):
            neg[i, : len(idx)] = encodings[list(idx)]
            mask[i, : len(idx)] = True
    return neg, mask


def _mean(x: torch.Tensor) -> torch.Tensor:
    return x.mean() if x.numel() else x.sum()


def contrastive_free(e_f: torch.Tensor, e_g: torch.Tensor, e_og: torch.Tensor,
                     og_mask: Optional[torch.Tensor], groups: torch.Tensor, tau: float = TAU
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
    e_og : ``N x K x D``, og_mask : ``N x K`` bool or None
        Intra-negatives: perturbation-aware ground truths of the same trajectory
        (:func:`gather_negatives`).
    groups : ``N`` int
        Original path id of each anchor (for ``e_m``, see :func:`in_batch_negatives`).
    tau : float
    """
    intra = info_nce(e_f, e_g, e_og, og_mask, tau)
    neg, mask = in_batch_negatives(e_g, groups)
    return _mean(intra + info_nce(e_f, e_g, neg, mask, tau))


def contrastive_perturbed(e_p: torch.Tensor, e_og: torch.Tensor, e_og2: torch.Tensor,
                          og2_mask: Optional[torch.Tensor], groups: torch.Tensor,
                          tau: float = TAU) -> torch.Tensor:
    """``L_p`` of Eq. 5, the mean over the perturbation-based anchors.

    Parameters
    ----------
    e_p : ``N x D``
        The agent's trajectories on perturbed episodes (anchors).
    e_og : ``N x D``
        Their perturbation-aware ground truths, same deleted step (positives).
    e_og2 : ``N x K x D``, og2_mask : ``N x K`` bool or None
        Intra-negatives ``e_og'``: perturbation-aware ground truths of the same trajectory with
        another deleted step.
    groups : ``N`` int
        Original path id of each anchor.
    tau : float
    """
    intra = info_nce(e_p, e_og, e_og2, og2_mask, tau)
    neg, mask = in_batch_negatives(e_og, groups)
    return _mean(intra + info_nce(e_p, e_og, neg, mask, tau))


Number = Union[torch.Tensor, float]


def proper_objective(l_rl: Number, l_il: Number, l_f: Number = 0.0, l_p: Number = 0.0,
                     weights: ProperWeights = ProperWeights()) -> Number:
    """Eq. 8: ``L = L_RL + lambda_1 L_IL + lambda_2 L_f + lambda_3 L_p``.

    >>> proper_objective(torch.tensor(1.0), torch.tensor(2.0), torch.tensor(3.0),
    ...                  torch.tensor(4.0))
    tensor(8.4000)
    """
    return l_rl + weights.il * l_il + weights.free * l_f + weights.perturbed * l_p
