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

Views
-----
``path`` (the default) fits the panel to the viewpoints of the original and the
perturbation-aware path, every detour and deleted edge among them (in a figure of several
panels, those of every panel, so that all show the same frame): their bounding box, at least
:data:`MIN_SPAN` metres on each side, padded by :data:`MARGIN` of its longer side (at least
:data:`MIN_PAD` metres), so that a 7 m path in a 50 m scan fills the panel; the graph around
it is drawn as far as the panel reaches. ``floor`` fits the panel to the whole of the path's
floors (every viewpoint on them), padded by 5 % of the longer side (at least 0.75 m): the
drawing of versions before ``--view`` existed.
"""

from __future__ import annotations

import bisect
from typing import NamedTuple, Sequence

__all__ = ["VIEWS", "MARGIN", "MIN_PAD", "MIN_SPAN", "floor_labels", "View", "floor_view",
           "path_view", "view_of"]

VIEWS = ("path", "floor")
"""What a panel is fitted to (see Views); the first is the default."""
MARGIN = 0.15
"""The path view's margin, as a share of the longer side of the path's box."""
MIN_PAD = 1.0
"""The path view's least margin in metres."""
MIN_SPAN = 4.0
"""The least width and height of the path view's box in metres, before the margin."""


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


def floor_view(G, floor: dict, entry: dict, fit: Sequence[str] = ()) -> View:
    """The :class:`View` fitted to the whole of the path's floors, padded by 5 % of the longer
    side (at least 0.75 m); ``fit`` is not used."""
    path, orig = _paths(entry)
    floors = sorted({floor[v] for v in (*path, *orig)})
    near = [n for n in G if floor[n] in floors]
    xs = [G.nodes[n]["position"][0] for n in near]
    ys = [G.nodes[n]["position"][1] for n in near]
    span = max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    pad = max(0.75, 0.05 * span)
    return View(floors, near, (min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad))


def path_view(G, floor: dict, entry: dict, fit: Sequence[str] = ()) -> View:
    """The :class:`View` fitted to the entry's paths, or to the viewpoints ``fit`` where
    given (see Views).

    >>> import networkx as nx
    >>> G = nx.Graph()
    >>> G.add_nodes_from([("a", {"position": (0, 0, 1.5)}), ("b", {"position": (10, 0, 1.5)}),
    ...                   ("far", {"position": (50, 40, 1.5)})])
    >>> path_view(G, dict.fromkeys(G, 0), {"path": ["a", "b"]}).box
    (-1.5, -3.5, 11.5, 3.5)
    """
    path, orig = _paths(entry)
    floors = sorted({floor[v] for v in (*path, *orig)})
    near = [n for n in G if floor[n] in floors]
    fit = fit or (*path, *orig)
    xs = [G.nodes[n]["position"][0] for n in fit]
    ys = [G.nodes[n]["position"][1] for n in fit]
    pad = max(MIN_PAD, MARGIN * max(max(xs) - min(xs), max(ys) - min(ys), MIN_SPAN))
    half_x = max(max(xs) - min(xs), MIN_SPAN) / 2 + pad
    half_y = max(max(ys) - min(ys), MIN_SPAN) / 2 + pad
    cx, cy = (max(xs) + min(xs)) / 2, (max(ys) + min(ys)) / 2
    return View(floors, near, (cx - half_x, cy - half_y, cx + half_x, cy + half_y))


def view_of(name: str):
    """The function of the view ``name`` (one of :data:`VIEWS`): ``(G, floor, entry, fit=())
    -> View``."""
    if name not in VIEWS:
        raise ValueError(f"unknown view {name!r}: expected one of {', '.join(VIEWS)}")
    return path_view if name == "path" else floor_view
