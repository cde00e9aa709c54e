"""A navigation environment on the connectivity graphs, with the episode's deleted edges removed.

No simulator and no images: an agent stands on a viewpoint of a scan's navigation graph (see
:mod:`pp_r2r.io.connectivity`) and may stay or move to a navigable neighbour. For a **per-based**
episode (a PP-R2R entry, which has a ``perturbation``) the deleted edge
``perturbation.deleted_edge`` (or every edge of ``perturbation.deleted_edges``, for a build with
``--deletions K``) is removed in both directions for the whole episode; a **per-free** episode
(a plain R2R entry) uses the scan's graph as it is.

Conventions
-----------
* **Heading and elevation** follow the Matterport3D simulator: the heading of a direction
  ``(dx, dy, dz)`` is ``atan2(dx, dy)``, measured clockwise from the +y axis, in ``[0, 2 pi)``;
  its elevation is ``atan2(dz, hypot(dx, dy))``, positive upwards. A candidate's heading and
  elevation are relative to the agent's, the heading wrapped to ``[-pi, pi)``; its distance is
  the Euclidean distance between the two positions (the edge's length), in metres.
* **Distances** are shortest-path lengths on the episode's graph, in metres, ``inf`` where the
  graph has no path. The all-pairs table of a scan is computed once (Floyd-Warshall, numpy); for
  a deleted edge only the rows that are asked for and that the edge can change are recomputed,
  by :class:`pp_r2r.core.search.Search` (see :class:`EdgeDeletedTables`; several edges are
  removed one after the other), and kept in a small per-scan cache.
* **Ties** between equally short routes (within :data:`pp_r2r.core.search.LENGTH_TOL`) go to the
  first neighbour in the graph's adjacency order (the connectivity file's order), so
  :meth:`NavEpisode.shortest_path` and :meth:`NavEpisode.teacher` are deterministic.

Examples
--------
The house of the tests, with the first step of ``a-b-c`` deleted::

    a --- b --- c
    |     |
    e --- f

>>> import networkx as nx
>>> G = nx.Graph()
>>> for name, xy in {"a": (0, 0), "b": (1, 0), "c": (2, 0), "e": (0, -1), "f": (1, -1)}.items():
...     G.add_node(name, position=(float(xy[0]), float(xy[1]), 1.5))
>>> for u, v in [("a", "b"), ("b", "c"), ("a", "e"), ("e", "f"), ("f", "b")]:
...     G.add_edge(u, v, weight=1.0)
>>> ep = NavEpisode(ScanTables(G), {"scan": "house", "path_id": 1,
...                                  "path": ["a", "e", "f", "b", "c"],
...                                  "perturbation": {"deleted_edge": ["a", "b"]}})
>>> ep.neighbours("a"), ep.is_navigable("b", "a")
(['e'], False)
>>> ep.distance("a", "c"), ep.shortest_path("a", "c"), ep.teacher("a")
(4.0, ['a', 'e', 'f', 'b', 'c'], 'e')
>>> [(c.viewpoint, round(c.heading, 4), c.distance) for c in ep.candidates("b", heading=0.0)]
[('c', 1.5708, 1.0), ('f', -3.1416, 1.0)]
"""

import math
from collections import OrderedDict
from typing import Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import networkx as nx
import numpy as np

from pp_r2r.core.graph import indexed
from pp_r2r.core.search import LENGTH_TOL, Search

__all__ = [
    "Candidate",
    "NavEnv",
    "ScanTables",
    "EdgeDeletedTables",
    "NavEpisode",
    "heading_elevation",
    "deleted_edges_of",
]

TWO_PI = 2.0 * math.pi
EDGE_CACHE_SIZE = 64
"""Deleted edges whose distance rows a :class:`ScanTables` keeps (least recently used go)."""


def heading_elevation(origin: Sequence[float], target: Sequence[float]) -> Tuple[float, float]:
    """Absolute heading and elevation (radians) of the direction from ``origin`` to ``target``.

    Heading is ``atan2(dx, dy)`` in ``[0, 2 pi)`` (clockwise from +y, the Matterport3D
    convention); elevation is ``atan2(dz, hypot(dx, dy))``.

    >>> [round(x, 4) for x in heading_elevation((0, 0, 0), (1, 0, 0))]  # +x: a quarter turn right
    [1.5708, 0.0]
    >>> [round(x, 4) for x in heading_elevation((0, 0, 0), (0, -1, 1))]  # behind, 45 degrees up
    [3.1416, 0.7854]
    """
    dx, dy, dz = (float(t) - float(o) for o, t in zip(origin, target))
    heading = math.atan2(dx, dy) % TWO_PI
    return heading, math.atan2(dz, math.hypot(dx, dy))


def _wrap(angle: float) -> float:
    """``angle`` wrapped to ``[-pi, pi)``."""
    return (angle + math.pi) % TWO_PI - math.pi


def deleted_edges_of(entry: Mapping) -> Tuple[Tuple[str, str], ...]:
    """The deleted edges of a PP-R2R entry (``perturbation.deleted_edge``, or
    ``perturbation.deleted_edges`` with several), ``()`` for a plain R2R entry (per-free).

    >>> deleted_edges_of({"perturbation": {"deleted_edges": [["a", "b"], ["c", "d"]]}})
    (('a', 'b'), ('c', 'd'))
    >>> deleted_edges_of({"perturbation": {"deleted_edge": ["a", "b"]}}), deleted_edges_of({})
    ((('a', 'b'),), ())
    """
    p = entry.get("perturbation")
    if p is None:
        return ()
    if "deleted_edges" in p:
        return tuple((u, v) for u, v in p["deleted_edges"])
    u, v = p["deleted_edge"]
    return ((u, v),)


class Candidate(NamedTuple):
    """A navigable neighbour of the agent's viewpoint, seen from the agent's orientation."""

    viewpoint: str
    heading: float
    """Heading of the neighbour relative to the agent's heading, radians in ``[-pi, pi)``."""
    elevation: float
    """Elevation of the neighbour relative to the agent's elevation, radians."""
    distance: float
    """Euclidean distance to the neighbour (the edge's length), metres."""
    absolute_heading: float
    """Heading of the neighbour in the scan's frame, radians in ``[0, 2 pi)``."""


class ScanTables:
    """Index-based adjacency and the all-pairs shortest-path table of one scan graph.

    Parameters
    ----------
    G : networkx.Graph
        A scan's navigation graph (nodes with ``position``, edges with ``weight``).

    Notes
    -----
    :attr:`dist` is computed on first use by Floyd-Warshall in numpy: ``O(n^3)`` elementary
    operations as ``n`` vectorised steps, about 0.1 s for the largest scan (348 viewpoints).
    """

    def __init__(self, G: nx.Graph, weight: str = "weight"):
        self.G = G
        self.scan = G.graph.get("scan")
        g = indexed(G, weight)
        self.nodes: List[str] = g.nodes
        self.index: Dict[str, int] = g.index
        n = len(self.nodes)
        self.positions = np.array(
            [(0.0, 0.0, 0.0) if p is None else p for p in g.positions], dtype=float
        ).reshape(n, 3)
        self.weights: List[Dict[int, float]] = [
            {j: float(w) for j, w in row if j != i} for i, row in enumerate(g.adj)]
        """``weights[i][j]``: the length of the edge ``(i, j)``, in adjacency order (no
        self-loop)."""
        self.neighbours: List[Tuple[int, ...]] = [tuple(w) for w in self.weights]
        self.adjacency: List[List[Tuple[int, float]]] = [list(w.items()) for w in self.weights]
        """``adjacency[i] = [(j, length), ...]`` in adjacency order, for
        :class:`~pp_r2r.core.search.Search`."""
        self._dist: Optional[np.ndarray] = None
        self._edges: OrderedDict[Tuple[int, int], EdgeDeletedTables] = OrderedDict()

    @property
    def dist(self) -> np.ndarray:
        """``n x n`` shortest-path lengths on the full graph (``inf`` where no path)."""
        if self._dist is None:
            n = len(self.nodes)
            D = np.full((n, n), np.inf)
            np.fill_diagonal(D, 0.0)
            for i, nbrs in enumerate(self.weights):
                for j, w in nbrs.items():
                    D[i, j] = w
            for k in range(n):
                np.minimum(D, D[:, k, None] + D[None, k, :], out=D)
            D.setflags(write=False)
            self._dist = D
        return self._dist

    def row(self, source: int) -> np.ndarray:
        """Distances from viewpoint index ``source`` on the full graph (read-only)."""
        return self.dist[source]

    def has_edge(self, a: int, b: int) -> bool:
        return b in self.weights[a]

    def without(self, a: int, b: int) -> "EdgeDeletedTables":
        """Distance rows of the graph without edge ``(a, b)`` (cached per edge)."""
        return self.without_edges([(a, b)])

    def without_edges(self, edges: Sequence[Tuple[int, int]]) -> "EdgeDeletedTables":
        """Distance rows of the graph without all of ``edges`` (cached per set of edges; they
        are removed one after the other, each on the rows of the graph without the others)."""
        key = tuple(sorted({(a, b) if a < b else (b, a) for a, b in edges}))
        tables = self._edges.get(key)
        if tables is None:
            base = self if len(key) == 1 else self.without_edges(key[:-1])
            tables = EdgeDeletedTables(base, *key[-1])
            self._edges[key] = tables
            if len(self._edges) > EDGE_CACHE_SIZE:
                self._edges.popitem(last=False)
        else:
            self._edges.move_to_end(key)
        return tables


class EdgeDeletedTables:
    """Shortest-path rows of a graph with one more edge ``(u, v)`` removed, computed on demand.

    ``base`` is the graph before the removal: a scan's :class:`ScanTables`, or another
    :class:`EdgeDeletedTables` (so several edges are removed one after the other). A row from
    source ``s`` changes only at the targets ``y`` some shortest ``s``-``y`` path of the base
    graph runs through the edge, i.e. ``d(s, y) = d(s, u) + w + d(v, y)`` (or with ``u``, ``v``
    swapped). If the edge is not *tight* from ``s`` (``|d(s, u) - d(s, v)| < w``) no target
    changes and the base row is returned as is. Otherwise the row is the package's one
    shortest-path search (:class:`~pp_r2r.core.search.Search`) from ``s``, run to the end on
    the adjacency lists without every removed edge.
    """

    def __init__(self, base: "Union[ScanTables, EdgeDeletedTables]", u: int, v: int):
        tables = base if isinstance(base, ScanTables) else base.tables
        if not base.has_edge(u, v):
            raise ValueError(f"({tables.nodes[u]}, {tables.nodes[v]}) is not an edge")
        self.tables = tables
        self.base = base
        self.u, self.v = u, v
        self.w = tables.weights[u][v]
        self._rows: Dict[int, np.ndarray] = {}
        self._adj: Optional[List[List[Tuple[int, float]]]] = None

    def has_edge(self, a: int, b: int) -> bool:
        if (a == self.u and b == self.v) or (a == self.v and b == self.u):
            return False
        return self.base.has_edge(a, b)

    def row(self, source: int) -> np.ndarray:
        """Distances from viewpoint index ``source`` without the edge (read-only)."""
        r = self._rows.get(source)
        if r is None:
            r = self._rows[source] = self._solve(source)
        return r

    def _solve(self, s: int) -> np.ndarray:
        u, v, w, base = self.u, self.v, self.w, self.base
        ds = base.row(s)
        if math.isinf(ds[u]) or abs(ds[u] - ds[v]) < w - LENGTH_TOL:
            return ds  # the edge is off every shortest path from s (or out of s's reach)
        row = np.array(Search(self.adjacency(), s, -1).settle_all())
        row.setflags(write=False)
        return row

    def adjacency(self) -> List[List[Tuple[int, float]]]:
        """The integer-indexed adjacency lists of the graph without this and the base's removed
        edges (made on first use), for :class:`~pp_r2r.core.search.Search`."""
        if self._adj is None:
            parent = self.base.adjacency() if isinstance(self.base, EdgeDeletedTables) \
                else self.tables.adjacency
            adj = list(parent)
            u, v = self.u, self.v
            adj[u] = [(y, wy) for y, wy in adj[u] if y != v]
            adj[v] = [(y, wy) for y, wy in adj[v] if y != u]
            self._adj = adj
        return self._adj


class NavEpisode:
    """One episode's navigation graph: the scan's, less the deleted edges of a per-based episode.

    Create it with :meth:`NavEnv.episode`. Viewpoints are the scan's viewpoint ids.

    Attributes
    ----------
    scan, path_id, start, goal, heading
        From the entry (``heading`` defaults to 0).
    reference : tuple of str
        The entry's ``path``: the perturbation-aware path of a PP-R2R entry.
    deleted_edges : tuple of (str, str)
        The removed edges: ``()`` for a per-free episode or with ``graph="full"``; one for
        PP-R2R, ``K`` for a build with ``--deletions K``.
    original_deleted_edges : tuple of (str, str)
        The entry's deleted edges, whatever the ``graph``.
    perturbed : bool
        Whether the entry is a PP-R2R (per-based) entry, whatever the ``graph``.
    """

    def __init__(self, tables: ScanTables, entry: Mapping, graph: str = "episode"):
        if graph not in ("episode", "full"):
            raise ValueError(f"graph must be 'episode' or 'full', not {graph!r}")
        self.tables = tables
        self.scan = entry["scan"]
        self.path_id = entry.get("path_id")
        self.reference = tuple(entry["path"])
        self.start, self.goal = self.reference[0], self.reference[-1]
        self.heading = float(entry.get("heading", 0.0) or 0.0)
        edges = deleted_edges_of(entry)
        self.perturbed = bool(edges)
        self.original_deleted_edges = edges
        self.deleted_edges = edges if graph == "episode" else ()
        self.distances: Union[ScanTables, EdgeDeletedTables] = tables
        if self.deleted_edges:
            pairs = []
            for edge in self.deleted_edges:
                a, b = (self._idx(x) for x in edge)
                if not tables.has_edge(a, b):
                    raise nx.NetworkXError(
                        f"deleted edge {edge} is not an edge of scan {self.scan}"
                    )
                pairs.append((a, b))
            self.distances = tables.without_edges(pairs)
        self._goal = self._idx(self.goal)

    def _idx(self, viewpoint: str) -> int:
        try:
            return self.tables.index[viewpoint]
        except KeyError:
            raise nx.NodeNotFound(f"{viewpoint} is not a viewpoint of scan {self.scan}") from None

    def neighbours(self, viewpoint: str) -> List[str]:
        """The navigable neighbours of ``viewpoint``, in adjacency order."""
        i = self._idx(viewpoint)
        has = self.distances.has_edge
        return [self.tables.nodes[j] for j in self.tables.neighbours[i] if has(i, j)]

    def is_navigable(self, a: str, b: str) -> bool:
        """Whether ``b`` is a navigable neighbour of ``a`` in this episode."""
        return self.distances.has_edge(self._idx(a), self._idx(b))

    has_edge = is_navigable
    """The episode's graph as :func:`pp_r2r.core.graph.walk_problem` reads a graph."""

    def __contains__(self, viewpoint: str) -> bool:
        """Whether ``viewpoint`` is a viewpoint of the scan (an included one)."""
        return viewpoint in self.tables.index

    def is_deleted_edge(self, a: str, b: str) -> bool:
        """Whether ``(a, b)`` is one of the entry's deleted edges (in either direction)."""
        return a != b and any({a, b} == set(e) for e in self.original_deleted_edges)

    def candidates(
        self, viewpoint: str, heading: float = 0.0, elevation: float = 0.0
    ) -> List[Candidate]:
        """The navigable neighbours with their heading/elevation relative to the agent's."""
        i = self._idx(viewpoint)
        T = self.tables
        here = T.positions[i]
        out = []
        for j in T.neighbours[i]:
            if not self.distances.has_edge(i, j):
                continue
            h, e = heading_elevation(here, T.positions[j])
            out.append(
                Candidate(T.nodes[j], _wrap(h - heading), e - elevation, T.weights[i][j], h)
            )
        return out

    def distance(self, a: str, b: str) -> float:
        """Shortest-path length from ``a`` to ``b`` in this episode (``inf`` if none)."""
        return float(self.distances.row(self._idx(b))[self._idx(a)])

    def distance_to_goal(self, viewpoint: str) -> float:
        """Shortest-path length from ``viewpoint`` to the goal (``inf`` if none)."""
        return float(self.distances.row(self._goal)[self._idx(viewpoint)])

    def _next(self, i: int, target: int) -> Optional[int]:
        if i == target:
            return i
        to_target = self.distances.row(target)
        if not math.isfinite(to_target[i]):
            return None
        has = self.distances.has_edge
        best = None
        best_d = math.inf
        for j in self.tables.neighbours[i]:
            if not has(i, j):
                continue
            d = self.tables.weights[i][j] + to_target[j]
            if d < best_d - LENGTH_TOL:
                best, best_d = j, d
        return best

    def shortest_path(self, a: str, b: str) -> List[str]:
        """A shortest path from ``a`` to ``b`` in this episode, both ends included.

        Raises
        ------
        networkx.NetworkXNoPath
            If ``b`` cannot be reached from ``a``.
        """
        i, target = self._idx(a), self._idx(b)
        path = [i]
        while i != target:
            i = self._next(i, target)
            if i is None:
                raise nx.NetworkXNoPath(f"no path from {a} to {b} in scan {self.scan}")
            path.append(i)
        return [self.tables.nodes[k] for k in path]

    def teacher(self, viewpoint: str) -> Optional[str]:
        """The teacher's next viewpoint: the first step of a shortest path to the goal.

        The viewpoint itself at the goal (stop); ``None`` if the goal cannot be reached.
        """
        j = self._next(self._idx(viewpoint), self._goal)
        return None if j is None else self.tables.nodes[j]

    def trajectory(self, path: Sequence[str]) -> List[list]:
        """``path`` in the R2R submission format ``[[viewpoint, heading, elevation], ...]``.

        The first step keeps the episode's heading; each later one faces the direction the agent
        came from its previous viewpoint (elevation 0): what a simulator agent that turns to
        its next viewpoint and walks reports.
        """
        T = self.tables
        out = [[path[0], self.heading, 0.0]]
        for a, b in zip(path, path[1:]):
            if a == b:
                out.append([b, out[-1][1], 0.0])
            else:
                h, _ = heading_elevation(T.positions[self._idx(a)], T.positions[self._idx(b)])
                out.append([b, h, 0.0])
        return out


class NavEnv:
    """Navigation episodes on the graphs of a connectivity folder (or of given graphs).

    Parameters
    ----------
    graphs : mapping of scan -> networkx.Graph, or ConnectivityStore
        Where the scan graphs come from: a mapping, or anything with ``graph(scan)``, such as
        :class:`pp_r2r.io.connectivity.ConnectivityStore`, which reads a connectivity folder one
        scan at a time, when first used.
    """

    def __init__(self, graphs):
        self._source = graphs
        self._tables: Dict[str, ScanTables] = {}

    def graph(self, scan: str) -> nx.Graph:
        """The full navigation graph of ``scan``."""
        if isinstance(self._source, Mapping):
            try:
                return self._source[scan]
            except KeyError:
                raise nx.NetworkXError(f"no graph for scan {scan}") from None
        return self._source.graph(scan)

    def tables(self, scan: str) -> ScanTables:
        """The per-scan tables (computed once per scan)."""
        t = self._tables.get(scan)
        if t is None:
            t = self._tables[scan] = ScanTables(self.graph(scan))
        return t

    def episode(self, entry: Mapping, graph: str = "episode") -> NavEpisode:
        """The episode of an R2R or PP-R2R entry.

        ``graph="episode"`` removes a PP-R2R entry's deleted edges; ``"full"`` keeps the scan's
        graph whole (what evaluators that know nothing of deleted edges use).
        """
        return NavEpisode(self.tables(entry["scan"]), entry, graph)
