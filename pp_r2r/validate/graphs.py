"""The graph of one scan and what validate computes on it, independently of the build: lengths,
nearest alternatives, shortest distances without deleted edges, and which cut points still
reach the goal. The searches are networkx's (``nx.single_source_dijkstra_path_length``,
``nx.dijkstra_path``, ``nx.bridges``, ``nx.node_connected_component``), run on the graph
without the deleted edges: a weight function hides them from Dijkstra, and a private copy of the
graph, from which they are taken out for the search and put back after it, is searched for
connected components; each result is remembered, since the same edge is deleted in many
episodes of a scan.

>>> import networkx as nx
>>> G = nx.Graph(scan="toy")
>>> G.add_nodes_from((n, {"position": (x, 0, 0)}) for n, x in [("a", 0), ("b", 1), ("c", 2)])
>>> G.add_weighted_edges_from([("a", "b", 1.0), ("b", "c", 1.0), ("a", "c", 2.0)])
>>> g = ScanTools(G)
>>> g.length(["a", "b", "c"]), g.distances("a", frozenset([("a", "b")]), None)["b"]
(2.0, 3.0)
>>> g.cut_off(["a", "b", "c"], (0, 1)), g.cut_off(["a", "b", "c"], (0,))  # b is cut off
(1, None)
>>> sorted(G.edges) == sorted(g.H.edges)  # every cut put back
True
"""

from __future__ import annotations

from itertools import pairwise
from contextlib import contextmanager
from typing import TYPE_CHECKING, Iterable, Iterator

from pp_r2r.core.graph import nearest_alternative, path_length, walk_problem

if TYPE_CHECKING:
    import networkx as nx

__all__ = ["ScanTools", "undirected"]


def undirected(a: str, b: str) -> tuple[str, str]:
    """An edge as a sorted pair, the same for both directions."""
    return (a, b) if a <= b else (b, a)


def _hiding(edges: frozenset):
    """A networkx weight function: an edge's weight, ``None`` (no edge) for ``edges``.

    >>> w = _hiding(frozenset([("a", "b")]))
    >>> w("b", "a", {"weight": 2.0}), w("b", "c", {"weight": 2.0})
    (None, 2.0)
    """
    cut = set(edges) | {(b, a) for a, b in edges}

    def weight(a, b, data):
        return None if (a, b) in cut else data.get("weight", 1)

    return weight


class ScanTools:
    """One scan's graph ``G`` and the computations the checks share on it."""

    def __init__(self, G: nx.Graph):
        self.G = G
        self.scan = G.graph.get("scan")
        self.excluded = G.graph.get("excluded", ())
        self._copy: nx.Graph | None = None
        self.weights = {}
        for a, b, w in G.edges(data="weight", default=1):
            self.weights[a, b] = self.weights[b, a] = w
        self._bridges: set | None = None
        self._memo: dict = {}

    def length(self, path) -> float:
        """The length of ``path`` (a walk on the graph): :func:`pp_r2r.core.graph.path_length`
        with the edges' weights."""
        w = self.weights
        return path_length(lambda a, b: w[a, b], path)

    def walk_problem(self, path) -> tuple[int, str] | None:
        """:func:`pp_r2r.core.graph.walk_problem` of ``path`` on the graph; a walk (every step
        an edge, so every viewpoint a node) is told at once from the weights by pairs."""
        if (len(path) > 1 or path[0] in self.G) and all(
            map(self.weights.__contains__, pairwise(path))
        ):
            return None
        return walk_problem(self.G, path, self.scan, self.excluded)

    def alternative(self, u, v) -> float | None:
        """Distance from ``v`` to the nearest neighbour of ``u`` other than ``v`` (positions)."""
        key = ("alt", u, v)
        if key not in self._memo:
            nodes = self.G.nodes
            self._memo[key] = nearest_alternative(lambda n: nodes[n]["position"], self.G[u], v)
        return self._memo[key]

    @property
    def H(self) -> nx.Graph:
        """A private copy of ``G`` (made on first use): the deleted edges are taken out of it
        for one search of its connected components."""
        if self._copy is None:
            self._copy = self.G.copy()
        return self._copy

    @contextmanager
    def without(self, edges: Iterable[tuple[str, str]]) -> Iterator[nx.Graph]:
        """The private copy with ``edges`` taken out (put back on leaving)."""
        H, gone = self.H, []
        for a, b in edges:
            if H.has_edge(a, b):
                gone.append((a, b, H[a][b]))
                H.remove_edge(a, b)
        try:
            yield H
        finally:
            H.add_edges_from(gone)

    def distances(self, u, edges: frozenset, cutoff: float | None) -> dict:
        """Shortest distances from ``u`` without ``edges`` (sorted pairs): every node within
        ``cutoff`` (``None``: all), and maybe more (a search made with a larger cutoff is
        reused)."""
        key = ("dist", u, edges)
        done = self._memo.get(key)
        if done is None or (done[0] is not None and (cutoff is None or cutoff > done[0])):
            import networkx as nx  # imported when a graph is first searched

            done = cutoff, nx.single_source_dijkstra_path_length(
                self.G, u, cutoff=cutoff, weight=_hiding(edges))
            self._memo[key] = done
        return done[1]

    def shortest_path(self, u, target, edges: frozenset) -> list:
        """A shortest path from ``u`` to ``target`` without ``edges`` (sorted pairs)."""
        import networkx as nx

        return nx.dijkstra_path(self.G, u, target, weight=_hiding(edges))

    def bridges(self) -> set:
        """The bridges of the graph (``nx.bridges``), as sorted pairs."""
        if self._bridges is None:
            import networkx as nx

            self._bridges = {undirected(a, b) for a, b in nx.bridges(self.G)}
        return self._bridges

    def component(self, node, edges: frozenset) -> set:
        """The nodes ``node`` reaches without ``edges`` (``nx.node_connected_component``)."""
        key = ("reach", node, edges)
        if key not in self._memo:
            import networkx as nx

            with self.without(edges) as H:
                self._memo[key] = nx.node_connected_component(H, node)
        return self._memo[key]

    def cut_off(self, path, steps) -> int | None:
        """The last of ``steps`` whose cut point ``path[t]`` cannot reach the goal ``path[-1]``
        without the edges of all ``steps``; ``None`` when every one can.

        One deleted edge cuts a node off only if it is a bridge; its two sides are then the
        component of its first end and the rest (one search per bridge). Several edges: the
        goal's component without them (one search per goal and set).
        """
        goal = path[-1]
        if len(steps) == 1 and undirected(path[steps[0]], path[steps[0] + 1]) not in (
            self.bridges()
        ):
            return None  # the common case, said at once
        edges = frozenset(undirected(path[t], path[t + 1]) for t in steps)
        if len(edges) == 1:
            (edge,) = edges
            if edge not in self.bridges():
                return None
            side = self.component(edge[0], edges)
            reaches = (lambda x: (x in side) == (goal in side))
        else:
            reach = self.component(goal, edges)
            reaches = reach.__contains__
        return next((t for t in sorted(steps, reverse=True) if not reaches(path[t])), None)
