"""Scores by group: where the perturbation hurts (``pp-r2r eval --by``).

Each per-based instruction falls in one group of its entry:

``cut``
    The third of the original path where the cut lies. The original path has ``N`` steps
    (``len(original_path) - 1``) and the cut is step ``t`` (the edge ``(p[t], p[t + 1])``,
    ``0 <= t < N``); its third is ``floor(3 (2t + 1) / (2N))``: the third of the path, counted
    in steps, that holds the middle of the cut step. It never falls on a boundary, and step
    ``t`` and step ``N - 1 - t`` fall in mirrored thirds. With several deleted edges
    (``K >= 2``), the first (earliest) cut counts.
``step``
    The cut's step index ``t`` itself (the first cut for ``K >= 2``).
``detour``
    The perturbation-aware path's extra length over the original path: ``length(path) -
    length(original_path)``, metres, on the scan's graph, in the bins of
    :data:`DETOUR_BINS`: under 1 m, 1-2 m, 2-4 m, 4-8 m and 8 m or more (each bin holds its
    lower bound).
``deletions``
    ``K``, the number of deleted edges.
``scan``
    The entry's scan (per-free entries too).

Groups come in that order (thirds, steps, bins and ``K`` ascending; scans by name), each with
its numbers of instructions and paths and every metric over its instructions.
"""

from __future__ import annotations

from bisect import bisect_right
from typing import Callable, Mapping, Sequence

from pp_r2r.core.entry import cuts_of
from pp_r2r.core.graph import path_length
from pp_r2r.core.scoring import metric_means
from pp_r2r.errors import InputError

__all__ = ["BY", "THIRDS", "DETOUR_BINS", "third", "detour_bin", "group_key", "group_records"]

BY = ("cut", "step", "detour", "deletions", "scan")
THIRDS = ("first third", "middle third", "last third")
DETOUR_BINS = (1.0, 2.0, 4.0, 8.0)
"""The bounds of the detour bins, metres."""

Length = Callable[[str, str], float]


def third(step: int, steps: int) -> int:
    """The third (0, 1, 2) of a path of ``steps`` steps that holds step ``step``.

    >>> [third(t, 4) for t in range(4)], [third(t, 5) for t in range(5)]
    ([0, 1, 1, 2], [0, 0, 1, 2, 2])
    """
    if not 0 <= step < steps:
        raise ValueError(f"step {step} is not a step of a path of {steps} steps")
    return 3 * (2 * step + 1) // (2 * steps)


def detour_bin(extra: float) -> tuple[int, str]:
    """The bin of an extra length (metres): its index and label.

    >>> detour_bin(0.0), detour_bin(2.0), detour_bin(9.5)
    ((0, '< 1 m'), (2, '2-4 m'), (4, '>= 8 m'))
    """
    i = bisect_right(DETOUR_BINS, extra)
    if i == 0:
        return 0, f"< {DETOUR_BINS[0]:g} m"
    if i == len(DETOUR_BINS):
        return i, f">= {DETOUR_BINS[-1]:g} m"
    return i, f"{DETOUR_BINS[i - 1]:g}-{DETOUR_BINS[i]:g} m"


def group_key(by: str, entry: Mapping, where: str, length: Length) -> tuple:
    """``(order, label)`` of ``entry``'s group (see the module's docstring); ``length(a, b)``
    is the length of an edge of the entry's scan. :class:`~pp_r2r.errors.InputError` for an
    entry without a perturbation, except by ``scan``."""
    if by == "scan":
        return (entry["scan"], entry["scan"])
    if "perturbation" not in entry:
        raise InputError(f"{where}: no perturbation - --by {by} groups the per-based episodes "
                         "of a PP-R2R split (--by scan groups any split)")
    cuts = cuts_of(entry["perturbation"])
    if by == "deletions":
        return (cuts.k, f"K {cuts.k}")
    t = min(cuts.steps)
    if by == "step":
        return (t, f"step {t}")
    if by == "cut":
        i = third(t, len(entry["original_path"]) - 1)
        return (i, THIRDS[i])
    if by == "detour":
        extra = path_length(length, entry["path"]) - path_length(length, entry["original_path"])
        return detour_bin(extra)
    raise ValueError(f"by must be one of {BY}, not {by!r}")


def group_records(by: str, records: Sequence[dict], keys: Mapping[object, tuple]) -> dict:
    """The ``by`` field of a summary: ``records`` split by ``keys[record["path_id"]]`` (the
    :func:`group_key` of each record's entry), one summary per group, in order."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault(keys[r["path_id"]], []).append(r)
    return {
        "by": by,
        "groups": [
            {"group": label,
             "num_episodes": len(rs),
             "num_paths": len({r["path_id"] for r in rs}),
             "metrics": metric_means(rs),
             "invalid_moves": sum(r["num_invalid_moves"] for r in rs),
             "refused_moves": sum(r["refused_moves"] for r in rs),
             "deleted_edge_moves": sum(r["deleted_edge_moves"] for r in rs)}
            for (_, label), rs in sorted(groups.items(), key=lambda kv: kv[0][0])
        ],
    }
