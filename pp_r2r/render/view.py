"""What a panel shows of a scan: its floors (:func:`floor_labels`) and the box in view.

Floors
------
Matterport3D positions are camera positions, so the height ``z`` of the viewpoints of one floor
varies a little (split levels, steps), and staircases put single viewpoints between floors,
which rules out a plain cut of sorted heights at a fixed jump. :func:`floor_labels` pins the
rule: a viewpoint is *dense* when at least ``max(3, 5 %)`` of the scan's viewpoints (itself
included) lie within 0.3 m of its height; the floors are the groups of dense heights, a new
floor starting where sorted dense heights jump by more than 1.0 m; every viewpoint belongs to
the floor whose height range is nearest to its own (ties: the lower). A scan without dense
heights is one floor. The floors of a figure are those holding a viewpoint of the original or
the perturbation-aware path; the others are faded.
"""

from __future__ import annotations

import bisect
from typing import NamedTuple, Sequence

__all__ = ["floor_labels", "View", "floor_view"]


def floor_labels(
    heights: Sequence[float],
    *,
    band: float = 0.3,
    min_share: float = 0.05,
    min_count: int = 3,
    storey_gap: float = 1.0,
) -> list[int]:
    """The floor (0 the lowest) of each viewpoint height, by the rule in the module's Floors.

    Parameters
    ----------
    heights : sequence of float
        Viewpoint heights ``z`` in metres.
    band : float
        A height is dense when ``max(min_count, min_share * n)`` heights lie within ``band``.
    min_share, min_count : float, int
        See ``band``.
    storey_gap : float
        A jump of more than this between sorted dense heights starts a new floor.

    Returns
    -------
    list of int
        One floor number per height, in input order.

    Examples
    --------
    Two floors of four viewpoints, 3 m apart, and a staircase viewpoint between them, nearer the
    upper floor:

    >>> floor_labels([1.5, 1.6, 1.4, 1.5, 3.6, 4.5, 4.6, 4.4, 4.5])
    [0, 0, 0, 0, 1, 1, 1, 1, 1]
    >>> floor_labels([1.5, 1.52, 1.9])  # one floor: heights within 1 m of each other
    [0, 0, 0]
    """
    z = [float(h) for h in heights]
    n = len(z)
    if not n:
        return []
    zs = sorted(z)
    need = max(min_count, min_share * n)
    dense = [
        v for v in zs
        if bisect.bisect_right(zs, v + band) - bisect.bisect_left(zs, v - band) >= need
    ]
    if not dense:
        return [0] * n
    floors = [[dense[0], dense[0]]]
    for v in dense[1:]:
        if v - floors[-1][1] > storey_gap:
            floors.append([v, v])
        else:
            floors[-1][1] = v

    def nearest(v: float) -> int:
        gaps = [max(lo - v, v - hi, 0.0) for lo, hi in floors]
        return gaps.index(min(gaps))

    return [nearest(v) for v in z]


class View(NamedTuple):
    """What a panel shows: the floors of the entry's paths, their viewpoints in graph order,
    and the box in view ``(x0, y0, x1, y1)`` in metres."""

    floors: list[int]
    near: list[str]
    box: tuple[float, float, float, float]


def _paths(entry: dict) -> tuple[list[str], list[str]]:
    """``(path, original path)`` of an entry (the same list for a plain R2R entry)."""
    path = entry["path"]
    return path, entry["original_path"] if entry.get("perturbation") is not None else path


def floor_view(G, floor: dict, entry: dict) -> View:
    """The :class:`View` fitted to the whole of the path's floors, padded by 5 % of the longer
    side (at least 0.75 m)."""
    path, orig = _paths(entry)
    floors = sorted({floor[v] for v in (*path, *orig)})
    near = [n for n in G if floor[n] in floors]
    xs = [G.nodes[n]["position"][0] for n in near]
    ys = [G.nodes[n]["position"][1] for n in near]
    span = max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    pad = max(0.75, 0.05 * span)
    return View(floors, near, (min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad))
