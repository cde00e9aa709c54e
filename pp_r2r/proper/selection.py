"""Which rows of a batch are ``e_f``, ``e_p``, ``e_g``, ``e_og``, ``e_og'``, ``e_m`` (no torch).

The batch of one PROPER iteration is a list of items (:class:`~pp_r2r.proper.items.Item`):
every one is teacher-forced along its ground truth (row ``i`` of the *teacher* encodings), and
the first ``n_sampled`` are also rolled out by the agent (row ``i`` of the *sampled*
encodings). Section C.4 of the paper then assigns, from the items' ids alone:

* an anchor ``e_f``: a sampled per-free row (an R2R instruction) that was not cut during the
  rollout; its positive ``e_g`` is the same row of the teacher encodings; its intra-negatives
  ``e_og`` the teacher rows of per-based items of the same trajectory (same ``group``, same
  instruction index ``k``);
* an anchor ``e_p``: a sampled per-based row; its positive ``e_og`` the same teacher row; its
  intra-negatives ``e_og'`` the teacher rows of per-based items of the same trajectory with
  other deleted steps;
* inter-negatives ``e_m`` of an anchor: the positives of the other anchors of the same loss
  whose ``group`` differs (another original trajectory of the minibatch).

An intra-negative that occurs twice in the batch (same ``Item.key``) is counted once, at its
first row. Items of the same group with another instruction are neither positives nor
negatives.
"""

from typing import Dict, Iterable, List, NamedTuple, Sequence

from pp_r2r.proper.items import Item

__all__ = ["Contrast", "Selection", "select_samples"]


class Contrast(NamedTuple):
    """The rows of one contrastive loss (``L_f`` or ``L_p``), one entry per anchor."""

    anchors: List[int]
    """Rows of the sampled encodings: ``e_f`` (or ``e_p``)."""
    positives: List[int]
    """Rows of the teacher encodings: ``e_g`` (or ``e_og``); the anchor's own row."""
    intra: List[List[int]]
    """Rows of the teacher encodings: ``e_og`` (or ``e_og'``) of each anchor."""
    inter: List[List[int]]
    """Rows of the teacher encodings: ``e_m`` of each anchor, the positives of the other
    anchors from another trajectory (what
    :func:`~pp_r2r.proper.losses.in_batch_negatives` takes from ``groups``)."""
    groups: List[int]
    """The original path id of each anchor."""


class Selection(NamedTuple):
    """The rows of ``L_f`` (``free``) and ``L_p`` (``perturbed``) of one batch."""

    free: Contrast
    perturbed: Contrast


def _contrast(keys: Sequence[tuple], anchors: List[int],
              by_trajectory: Dict[tuple, List[int]]) -> Contrast:
    intra = []
    for a in anchors:
        own = keys[a]
        intra.append([r for r in by_trajectory.get(own[:2], ()) if r != a and keys[r] != own])
    groups = [keys[a][0] for a in anchors]
    inter = [[b for b, gb in zip(anchors, groups) if gb != ga] for ga in groups]
    return Contrast(list(anchors), list(anchors), intra, inter, groups)


def select_samples(items: Sequence[Item], n_sampled: int, cut: Iterable[int] = ()
                   ) -> Selection:
    """The anchors, positives, intra- and inter-negatives of ``L_f`` and ``L_p`` in a batch.

    Parameters
    ----------
    items : sequence of Item
        Every teacher-forced row of the batch, in row order: first the ``n_sampled`` items the
        agent also rolled out (R2R instructions and pool items), then any per-based items
        added only as intra-negatives.
    n_sampled : int
        How many leading rows have a sampled rollout (anchors).
    cut : iterable of int
        Sampled per-free rows whose rollout was perturbed on the way (an online cut of
        Algorithm 2): no longer perturbation-free, so no ``e_f`` anchor.

    Examples
    --------
    Row 0 an R2R instruction of path 5, row 1 its pool item with step 2 deleted, row 2 an R2R
    instruction of path 9, row 3 path 5 with step 0 deleted, only teacher-forced:

    >>> batch = [Item("5_0", {}, "a", 5), Item("1000000005002_0", {}, "a", 5, 2),
    ...          Item("9_0", {}, "b", 9), Item("1000000005000_0", {}, "a", 5, 0)]
    >>> s = select_samples(batch, 3)
    >>> s.free.anchors, s.free.intra, s.free.inter
    ([0, 2], [[1, 3], []], [[2], [0]])
    >>> s.perturbed.anchors, s.perturbed.intra, s.perturbed.inter
    ([1], [[3]], [[]])
    """
    if not 0 <= n_sampled <= len(items):
        raise ValueError("n_sampled {} is outside [0, {}]".format(n_sampled, len(items)))
    keys = [it.key for it in items]  # (group, instruction index, step)
    seen = set()
    by_trajectory: Dict[tuple, List[int]] = {}
    for r, key in enumerate(keys):
        if key[2] is not None and key not in seen:
            seen.add(key)
            by_trajectory.setdefault(key[:2], []).append(r)
    skip = set(cut)
    free = [r for r in range(n_sampled) if keys[r][2] is None and r not in skip]
    based = [r for r in range(n_sampled) if keys[r][2] is not None]
    return Selection(_contrast(keys, free, by_trajectory), _contrast(keys, based, by_trajectory))
