"""What the statistics count: the thirds of a path, the classes of Tables 2 and 3, the summaries,
and the sections a statistics dict holds (see :mod:`pp_r2r.stats` for the definitions in words).

Pure functions and constants; nothing here reads a file.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from typing import Iterable

__all__ = [
    "PARTS",
    "BINS",
    "SET_BINS",
    "TABLES",
    "SECTIONS",
    "TABLE3_DEFINITION",
    "TABLE3_DEFINITION_MULTI",
    "FOUND_PARTITION",
    "FOUND_PARTITION_DEFINITION",
    "SETS_DEFINITION",
    "DETOURS_DEFINITION_MULTI",
    "summary",
    "share",
    "histogram",
    "deletable_bin",
    "set_bin",
    "deletion_setting",
    "viewpoint_thirds",
    "step_thirds",
    "found_step_parts",
    "tables_of",
    "select",
]

PARTS = ("beginning", "middle", "end")
"""The thirds of a path, in path order."""
BINS = ("1-2", "3-4", "5+")
"""Table 2's classes of ``k``, the number of deletable steps of a perturbable path."""
SET_BINS = ("1", "2-3", "4-7", "8-15", "16+")
"""``--deletions K >= 2``: classes of the number of qualifying deletion sets of a perturbable
path, doubling in width."""
TABLES = ("1", "2", "3", "detours", "scans", "all")
"""What ``--table`` selects: the paper's Tables 1-3, the detour statistics, the per-scan counts."""
SECTIONS = {"1": "table1", "2": "table2", "3": "table3", "detours": "detours"}
"""The key of each table's section in a split's statistics."""

TABLE3_DEFINITION = (
    "Thirds: viewpoint i (0-based) of an n-viewpoint path lies in third floor((6i+3)/(2n)) "
    "(0 beginning, 1 middle, 2 end), the third that holds the centre of its 1/n share of the "
    "path; a step (edge) lies in every third that holds one of its two viewpoints; a path counts "
    "for a third when one of its deletable steps lies in it. For 6 viewpoints the thirds are "
    "viewpoints 1-2, 3-4 and 5-6, as in the paper's footnote."
)

TABLE3_DEFINITION_MULTI = (
    "Thirds as for one deletion: viewpoint i (0-based) of an n-viewpoint path lies in third "
    "floor((6i+3)/(2n)) and a step in every third that holds one of its two viewpoints. With "
    "K deletions a path counts for a third when one of its deleted steps (a step of one of its "
    "episodes' sets) lies in it; deleted steps: every deleted step of every episode, counted in "
    "each third it lies in (shares of all deleted steps, so they add up to 100% or more)."
)
FOUND_PARTITION = {4: (2, 2, 0), 5: (1, 3, 1), 6: (2, 2, 2), 7: (2, 2, 3)}
"""A partition of a path's viewpoints found by search, not the paper's: for a path of ``n``
viewpoints, how many of them (in path order) are the beginning, the middle and the end. With
:func:`found_step_parts` and the denominators of
:data:`pp_r2r.core.paper.TABLE3_DENOMINATORS` it gives the published Table 3 (docs/stats.md)."""
FOUND_PARTITION_DEFINITION = (
    "Partition found by search, not the paper's stated definition (docs/stats.md): the "
    "viewpoints of a path of 4, 5, 6 or 7 viewpoints are its beginning, middle and end as "
    "2-2-0, 1-3-1, 2-2-2 and 2-2-3 (in path order); a path counts for the beginning when one of "
    "its deletable steps (deleted steps, with K >= 2) starts in the beginning, for the middle "
    "when one has both its viewpoints in the middle, for the end when one ends in the end. "
    "Paths of other lengths are not counted. The published figures are matched with the steps "
    "deletable in a --radius none build (no radius rule)."
)

SETS_DEFINITION = (
    "Candidate sets: every set of K deletable steps of a path (with --consecutive only runs of "
    "K consecutive steps); a set qualifies when, with all its K edges removed, the goal stays "
    "reachable from each cut point, and gives one episode. Qualifying sets are counted per "
    "perturbable path (a path with one at least); candidate and rejected sets over every path "
    "of the split."
)
DETOURS_DEFINITION_MULTI = (
    "With K deletions an episode takes one detour per deleted step its ground truth meets (a "
    "rejoin or replan detour may pass later deleted steps, so there may be fewer than K). "
    "Rejoin offset, rejoin next / goal and backtracking are per detour; a detour backtracks "
    "when it passes through a viewpoint the perturbation-aware path had left before the "
    "detour's start. Detour length: metres of each detour."
)


def summary(values: Iterable[float]) -> dict:
    """Count, mean, minimum, median and maximum of ``values`` (``None`` when there are none).

    The mean is computed with :func:`math.fsum`, so it does not depend on the order of the
    values beyond the last bit.

    >>> summary([3, 1, 2, 10])
    {'count': 4, 'mean': 4.0, 'min': 1, 'median': 2.5, 'max': 10}
    >>> summary([1, 3])["median"], summary([1.0, 3.0])["median"]
    (2, 2.0)
    >>> summary([])
    {'count': 0, 'mean': None, 'min': None, 'median': None, 'max': None}
    """
    v = list(values)
    if not v:
        return {"count": 0, "mean": None, "min": None, "median": None, "max": None}
    mid = statistics.median(v)
    if all(isinstance(x, int) for x in v) and float(mid).is_integer():
        mid = int(mid)  # the median of [1, 3] is 2, like that of [1, 2, 3]
    return {"count": len(v), "mean": math.fsum(v) / len(v), "min": min(v), "median": mid,
            "max": max(v)}


def share(count: int, total: int) -> dict:
    """``count`` of ``total`` as a count and a percentage (``None`` of nothing).

    >>> share(1, 8), share(0, 0)
    ({'count': 1, 'pct': 12.5}, {'count': 0, 'pct': None})
    """
    return {"count": count, "pct": 100 * count / total if total else None}


def histogram(values: Iterable[int]) -> list[dict]:
    """How often each value occurs, in increasing order of value.

    >>> histogram([2, 1, 2])
    [{'value': 1, 'count': 1}, {'value': 2, 'count': 2}]
    """
    return [{"value": v, "count": n} for v, n in sorted(Counter(values).items())]


def deletable_bin(k: int) -> str:
    """Table 2's class of a path with ``k >= 1`` deletable steps: ``1-2``, ``3-4`` or ``5+``.

    The paper heads its columns "1-2 / 2-4 / 4-6", which overlap; read as ``k <= 2``,
    ``3 <= k <= 4`` and ``k >= 5`` they give its published shares.

    >>> [deletable_bin(k) for k in (1, 2, 3, 4, 5, 6)]
    ['1-2', '1-2', '3-4', '3-4', '5+', '5+']
    """
    if k < 1:
        raise ValueError(f"a perturbable path has at least one deletable step, not {k}")
    return BINS[0] if k <= 2 else BINS[1] if k <= 4 else BINS[2]


def set_bin(n: int) -> str:
    """The class of a perturbable path with ``n >= 1`` qualifying deletion sets (:data:`SET_BINS`).

    >>> [set_bin(n) for n in (1, 2, 3, 4, 7, 8, 15, 16, 45)]
    ['1', '2-3', '2-3', '4-7', '4-7', '8-15', '8-15', '16+', '16+']
    """
    if n < 1:
        raise ValueError(f"a perturbable path has at least one qualifying set, not {n}")
    return SET_BINS[min(n.bit_length() - 1, len(SET_BINS) - 1)]


def deletion_setting(config: dict) -> tuple[int, bool, str]:
    """``(K, consecutive, gt_policy)`` of a manifest's (or a statistics') ``config``.

    Datasets built before ``--deletions`` and ``--gt-policy`` existed are ``K = 1``, not
    consecutive, ``rejoin``.

    >>> deletion_setting({"radius": "none"})
    (1, False, 'rejoin')
    >>> deletion_setting({"deletions": 3, "consecutive": True, "gt_policy": "replan"})
    (3, True, 'replan')
    """
    return (config.get("deletions", 1), bool(config.get("consecutive", False)),
            config.get("gt_policy", "rejoin"))


def viewpoint_thirds(n: int) -> list[str]:
    """The third (beginning, middle, end) of each viewpoint of an ``n``-viewpoint path.

    Viewpoint ``i`` (0-based) lies in third ``floor((6i + 3) / (2n))``: the third of the path
    that holds the centre of its ``1/n`` share. The paper defines only ``n = 6`` (viewpoints
    1-2, 3-4, 5-6); this rule gives that and is the same read from either end (reversing the
    path swaps beginning and end), no viewpoint sits on a boundary, and the beginning and the
    end always get as many viewpoints as each other.

    >>> viewpoint_thirds(6)
    ['beginning', 'beginning', 'middle', 'middle', 'end', 'end']
    >>> [viewpoint_thirds(n).count("middle") for n in (4, 5, 6, 7)]
    [2, 1, 2, 3]
    """
    if n < 0:
        raise ValueError(f"a path cannot have {n} viewpoints")
    return [PARTS[(6 * i + 3) // (2 * n)] for i in range(n)]


def step_thirds(n: int) -> list[tuple[str, ...]]:
    """The thirds each step ``t`` (edge ``v_t v_{t+1}``) of an ``n``-viewpoint path lies in.

    A step lies in every third that holds one of its two viewpoints (see
    :func:`viewpoint_thirds`), so a step across a boundary lies in both thirds: deleting it cuts
    the path in both. Every step lies in one or two thirds; from 3 viewpoints on, every third
    has a step.

    >>> step_thirds(6)
    [('beginning',), ('beginning', 'middle'), ('middle',), ('middle', 'end'), ('end',)]
    >>> step_thirds(2)
    [('beginning', 'end')]
    """
    parts = viewpoint_thirds(n)
    return [tuple(p for p in PARTS if p in (parts[t], parts[t + 1])) for t in range(n - 1)]


def found_step_parts(n: int) -> list[tuple[str, ...]] | None:
    """The parts each step of an ``n``-viewpoint path counts for by :data:`FOUND_PARTITION`
    (``None`` for a length it does not cover): the beginning when the step starts there, the
    middle when both its viewpoints are there, the end when it ends there.

    >>> found_step_parts(5)
    [('beginning',), ('middle',), ('middle',), ('end',)]
    >>> found_step_parts(4), found_step_parts(3)
    ([('beginning',), ('beginning',), ('middle',)], None)
    """
    if n not in FOUND_PARTITION:
        return None
    parts = [p for p, size in zip(PARTS, FOUND_PARTITION[n]) for _ in range(size)]
    return [tuple(p for p, hit in zip(PARTS, (parts[t] == PARTS[0],
                                               parts[t] == parts[t + 1] == PARTS[1],
                                               parts[t + 1] == PARTS[2])) if hit)
            for t in range(n - 1)]


def tables_of(table: str) -> list[str]:
    """The tables ``--table`` selects, in order.

    >>> tables_of("all"), tables_of("2")
    (['1', '2', '3', 'detours', 'scans'], ['2'])
    """
    if table not in TABLES:
        raise ValueError(f"unknown table {table!r}: expected one of {', '.join(TABLES)}")
    return list(TABLES[:-1]) if table == "all" else [table]


def select(stats: dict, table: str = "all") -> dict:
    """A copy of ``stats`` with only the sections of ``table`` (``"1"`` ... ``"all"``)."""
    chosen = tables_of(table)
    drop = {s for t, s in SECTIONS.items() if t not in chosen}
    out = {k: v for k, v in stats.items() if k not in ("splits", "scans", "radius", "tables")}
    out["tables"] = chosen
    out["splits"] = [{k: v for k, v in s.items() if k not in drop} for s in stats["splits"]]
    if "scans" in chosen:
        out["scans"], out["radius"] = stats["scans"], stats["radius"]
    out["notes"] = [n for n in stats["notes"] if n["table"] in chosen]
    if "comparison" in stats:
        out["comparison"] = [c for c in stats["comparison"] if c["table"] in chosen]
    return out
