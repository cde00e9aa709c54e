"""Where the viewpoint numbers of a panel go, so that none covers another or a mark.

Plain geometry in display units (pixels, y up), no matplotlib: :func:`place_labels` puts each
label, in order, at the first of a fixed list of spots around its viewpoint (north-east first,
then the other corners and sides, each ring further out) whose box meets no label placed
before, no mark and no edge of the frame; where every spot is taken it takes the one that meets
the fewest. The same inputs give the same places.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

__all__ = ["Box", "Disc", "place_labels", "discs_along"]

# Unit directions of the spots around a viewpoint, in the order they are tried: the corners
# first (a label beside a corner covers the least of the lines through its viewpoint).
_SPOTS = ((1, 1), (-1, 1), (1, -1), (-1, -1), (1, 0), (-1, 0), (0, 1), (0, -1))
_RINGS = 4


class Box(NamedTuple):
    """A rectangle: lower-left ``(x0, y0)``, upper-right ``(x1, y1)``."""

    x0: float
    y0: float
    x1: float
    y1: float

    def meets(self, other: Box) -> bool:
        return self.x0 < other.x1 and other.x0 < self.x1 and self.y0 < other.y1 and (
            other.y0 < self.y1)

    def inside(self, frame: Box) -> bool:
        return (frame.x0 <= self.x0 and self.x1 <= frame.x1 and frame.y0 <= self.y0
                and self.y1 <= frame.y1)


class Disc(NamedTuple):
    """A round mark: centre ``(x, y)`` and radius ``r``."""

    x: float
    y: float
    r: float

    def meets(self, box: Box) -> bool:
        dx = max(box.x0 - self.x, 0.0, self.x - box.x1)
        dy = max(box.y0 - self.y, 0.0, self.y - box.y1)
        return dx * dx + dy * dy < self.r * self.r


def discs_along(points: Sequence[tuple[float, float]], r: float,
                every: float) -> list[Disc]:
    """Discs of radius ``r`` covering the polyline through ``points``: one at each point and
    between them evenly, at most ``every`` apart.

    >>> [(round(d.x, 2), d.y) for d in discs_along([(0, 0), (10, 0)], 2, 4)]
    [(0, 0), (3.33, 0.0), (6.67, 0.0), (10, 0)]
    """
    out = [Disc(*points[0], r)] if points else []
    for (x0, y0), (x1, y1) in zip(points, points[1:]):
        n = math.ceil(math.hypot(x1 - x0, y1 - y0) / every)
        out += [Disc(x0 + (x1 - x0) * i / n, y0 + (y1 - y0) * i / n, r) for i in range(1, n)]
        out.append(Disc(x1, y1, r))
    return out


def _spot(x: float, y: float, w: float, h: float, ux: int, uy: int, d: float) -> Box:
    """The box of a ``w`` x ``h`` label ``d`` away from ``(x, y)`` in the direction
    ``(ux, uy)``: beside a corner, or centred on a side."""
    if ux and uy:
        x0 = x + d if ux > 0 else x - d - w
        y0 = y + d if uy > 0 else y - d - h
    else:
        d *= math.sqrt(2)
        x0 = x + d if ux > 0 else x - d - w if ux < 0 else x - w / 2
        y0 = y + d if uy > 0 else y - d - h if uy < 0 else y - h / 2
    return Box(x0, y0, x0 + w, y0 + h)


def place_labels(anchors: Sequence[tuple[float, float]], sizes: Sequence[tuple[float, float]],
                 marks: Sequence[Disc], frame: Box, *, gap: float = 4.0,
                 step: float = 7.0) -> list[tuple[Box, int]]:
    """``(box, ring)`` of each label: its place, and how far out it went (1 = next to its
    viewpoint; further out a leader line should join them).

    Parameters
    ----------
    anchors : sequence of (float, float)
        Each label's viewpoint.
    sizes : sequence of (float, float)
        Each label's width and height.
    marks : sequence of Disc
        What no label may cover (markers, lines sampled by :func:`discs_along`).
    frame : Box
        Where the labels must stay.
    gap, step : float
        The distance of the first ring of spots, and from one ring to the next. The first ring
        of a label whose viewpoint has a mark around it lies just outside that mark.

    Examples
    --------
    Two viewpoints 6 apart, each a mark of radius 3: the first label goes north-east of its
    viewpoint; the second's north-east spot would meet the first label, so it goes north-west.

    >>> spots = place_labels([(10, 10), (16, 10)], [(8, 8), (8, 8)],
    ...                      [Disc(10, 10, 3), Disc(16, 10, 3)], Box(0, 0, 100, 100))
    >>> [(tuple(b), ring) for b, ring in spots]
    [((14.0, 14.0, 22.0, 22.0), 1), ((4.0, 14.0, 12.0, 22.0), 1)]
    """
    placed: list[Box] = []
    out = []
    for (x, y), (w, h) in zip(anchors, sizes):
        own = max((m.r for m in marks if abs(m.x - x) < 0.5 and abs(m.y - y) < 0.5), default=0)
        first = max(gap, own / math.sqrt(2) + 1)
        best = None
        for ring in range(1, _RINGS + 1):
            for ux, uy in _SPOTS:
                box = _spot(x, y, w, h, ux, uy, first + (ring - 1) * step)
                cost = (not box.inside(frame)) * 1000 + sum(b.meets(box) for b in placed) * 10 \
                    + sum(m.meets(box) for m in marks)
                if best is None or cost < best[0]:
                    best = (cost, box, ring)
                if cost == 0:
                    break
            if best[0] == 0:
                break
        placed.append(best[1])
        out.append((best[1], best[2]))
    return out
