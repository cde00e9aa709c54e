"""The neighbour radius ``r`` of Section C.2: a step is deletable only if ``v_t`` has another
neighbour within ``r`` of ``v_{t+1}`` (see :mod:`pp_r2r.core.perturb`). ``--radius`` is
``none`` (no constraint), ``mean`` or ``median`` (of the scan's edge lengths; ``mean`` is the
default) or a number of metres.
"""

import math
from typing import TYPE_CHECKING, Optional, Union

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

    from pp_r2r.core.graph import ScanGraph

__all__ = ["RADIUS_MODES", "parse_radius", "scan_radius"]

RADIUS_MODES = ("none", "mean", "median")
"""The radius settings that are not a number of metres."""


def parse_radius(value: Union[str, float, None]) -> Union[str, float]:
    """Normalise a ``--radius`` value: ``none``, ``mean``, ``median`` or positive metres.

    >>> parse_radius("Mean"), parse_radius("1.5"), parse_radius(None)
    ('mean', 1.5, 'none')
    """
    if value is None:
        return "none"
    if isinstance(value, str):
        text = value.strip().lower()
        if text in RADIUS_MODES:
            return text
        try:
            value = float(text)
        except ValueError:
            raise ValueError(
                f"{value!r} is not a radius: use none, mean, median or a distance in metres"
            ) from None
    value = float(value)
    if not value > 0 or value == math.inf:
        raise ValueError(f"radius {value} must be a positive, finite number of metres")
    return value


def scan_radius(
    G: "Union[nx.Graph, ScanGraph]", mode: Union[str, float, None], weight: str = "weight"
) -> Optional[float]:
    """The neighbour radius ``r`` of a scan for a ``radius`` setting.

    ``None`` or ``"none"`` gives ``None`` (no constraint); ``"mean"`` the mean edge length of
    ``G`` (the paper's choice); ``"median"`` the median edge length; a number is used as is.
    A graph without edges has no mean: ``r`` is then ``0.0`` and nothing passes the test.
    ``G`` is a :class:`networkx.Graph` or a :class:`~pp_r2r.core.graph.ScanGraph`.

    >>> import networkx as nx
    >>> G = nx.Graph([(0, 1, {"weight": 1.0}), (1, 2, {"weight": 2.0}), (2, 3, {"weight": 6.0})])
    >>> scan_radius(G, "mean"), scan_radius(G, "median"), scan_radius(G, 2.5), scan_radius(G, "none")
    (3.0, 2.0, 2.5, None)
    """
    if mode is None or mode == "none":
        return None
    if isinstance(mode, (int, float)) and not isinstance(mode, bool):
        return float(mode)
    if isinstance(G.edges, tuple):  # a ScanGraph
        lengths = [w for _, _, w in G.edges]
    else:
        lengths = [w for _, _, w in G.edges(data=weight, default=1)]
    if not lengths:
        return 0.0
    if mode == "mean":
        return math.fsum(lengths) / len(lengths)
    if mode == "median":
        from statistics import median  # only here: it imports decimal and fractions

        return float(median(lengths))
    raise ValueError(f"unknown radius mode {mode!r}: expected none, mean, median or metres")
