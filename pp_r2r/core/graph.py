"""Load Matterport3D connectivity JSON into per-scan navigation graphs.

A connectivity file ``{scan}_connectivity.json`` is a JSON array with one object per viewpoint:
``image_id``, ``pose`` (16 floats, a row-major 4x4 matrix whose translation ``pose[3], pose[7],
pose[11]`` is the position in metres), ``included``, ``unobstructed`` (one boolean per viewpoint
of the file, in file order), ``visible`` and ``height``.

The navigation graph has one node per *included* viewpoint, with a ``position`` attribute, and an
undirected edge between two included viewpoints when either one lists the other as unobstructed,
weighted by the Euclidean distance between their positions. This is the graph the
Matterport3D simulator's ``load_nav_graphs`` (and every VLN codebase after it) builds.

Pinned choices
--------------
* **Asymmetric ``unobstructed``.** ``load_nav_graphs`` adds an undirected edge as soon as one
  direction says unobstructed, so an asymmetric pair silently becomes an edge. We do the same
  (symmetrise by union) so that distances agree with every evaluator, and record each such pair
  in ``G.graph["asymmetric_pairs"]``; the build reports the count in its manifest and on stderr.
  The 90 released scans have none.
* **Isolated viewpoints.** An included viewpoint with no unobstructed neighbour is kept as a node
  of degree 0 (``load_nav_graphs`` drops it, since it only adds nodes through edges). Any path
  through it is rejected anyway, as it has no neighbours.
* **Self-loops.** ``unobstructed[i]`` of viewpoint ``i`` itself is ignored.
"""

import math
import sys
from bisect import bisect_right
from itertools import compress
from typing import (TYPE_CHECKING, Any, Callable, Collection, Dict, FrozenSet, Iterable, List,
                    NamedTuple, Optional, Sequence, Set, Tuple, Union)

from pp_r2r.errors import ConnectivityError

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

__all__ = ["ScanGraph", "IndexedGraph", "indexed", "parse_scan", "parse_connectivity",
           "Walkable", "walk_problem", "path_length", "nearest_alternative"]


def _bad(file: str, index: int, item: object, field: str, how: str) -> ConnectivityError:
    vid = item.get("image_id") if isinstance(item, dict) else None
    where = f"viewpoint {index}" + (f" ({vid})" if isinstance(vid, str) else "")
    return ConnectivityError(f"{file}: {where}: field '{field}' {how}")


class ScanGraph(NamedTuple):
    """The navigation graph of one scan as plain tuples: what the builder runs on.

    ``nodes`` are the included viewpoints in file order, ``positions`` their (x, y, z) in metres,
    ``edges`` the undirected edges ``(i, j, length)`` with ``i < j`` (indices into ``nodes``),
    in row-major order. :meth:`to_networkx` gives the same graph as a :class:`networkx.Graph`.
    """

    scan: str
    nodes: Tuple[str, ...]
    positions: Tuple[Tuple[float, float, float], ...]
    edges: Tuple[Tuple[int, int, float], ...]
    excluded: FrozenSet[str]
    asymmetric_pairs: Tuple[Tuple[str, str], ...]

    def to_networkx(self) -> "nx.Graph":
        """The graph with ``position`` on nodes, ``weight`` on edges, and ``G.graph`` holding
        ``scan``, ``excluded`` and ``asymmetric_pairs``."""
        import networkx as nx

        G = nx.Graph(scan=self.scan, excluded=self.excluded,
                     asymmetric_pairs=list(self.asymmetric_pairs))
        G.add_nodes_from((n, {"position": p}) for n, p in zip(self.nodes, self.positions))
        nodes = self.nodes
        G.add_weighted_edges_from((nodes[i], nodes[j], w) for i, j, w in self.edges)
        return G


class IndexedGraph(NamedTuple):
    """A navigation graph by node index: the one form the algorithms run on (Algorithm 1's
    searches, :mod:`pp_r2r.core.sets`, the navigation tables), made by :func:`indexed`."""

    nodes: List[Any]
    index: Dict[Any, int]
    """``index[nodes[i]] == i``."""
    positions: List[Optional[Sequence[float]]]
    """Each node's (x, y, z), ``None`` where it has none."""
    adj: List[List[Tuple[int, float]]]
    """``adj[i] = [(j, length), ...]`` in the graph's adjacency order, which decides the
    searches' ties: networkx's insertion order, and for a :class:`ScanGraph` increasing ``j``
    (its row-major edges reach each list in that order, which is also the insertion order of
    :meth:`ScanGraph.to_networkx`: the same searches, the same ties on both)."""


def indexed(G: "Union[ScanGraph, nx.Graph]", weight: str = "weight") -> IndexedGraph:
    """The :class:`IndexedGraph` of a :class:`ScanGraph` or of a :class:`networkx.Graph`
    (``position`` on its nodes, ``weight`` on its edges: a missing one counts 1).

    >>> g = indexed(ScanGraph("s", ("a", "b", "c"), ((0, 0, 0), (1, 0, 0), (2, 0, 0)),
    ...                       ((0, 1, 1.0), (1, 2, 1.0)), frozenset(), ()))
    >>> g.adj, g.index["c"]
    ([[(1, 1.0)], [(0, 1.0), (2, 1.0)], [(1, 1.0)]], 2)
    """
    if isinstance(G, ScanGraph):
        adj: List[List[Tuple[int, float]]] = [[] for _ in G.nodes]
        for i, j, w in G.edges:
            adj[i].append((j, w))
            adj[j].append((i, w))
        nodes = list(G.nodes)
        return IndexedGraph(nodes, {n: i for i, n in enumerate(nodes)}, list(G.positions), adj)
    nodes = list(G)
    index = {n: i for i, n in enumerate(nodes)}
    positions = [d.get("position") for d in G.nodes.values()]
    adj = [[(index[m], d.get(weight, 1)) for m, d in G.adj[n].items()] for n in nodes]
    return IndexedGraph(nodes, index, positions, adj)


def parse_connectivity(data: bytes, scan: str, file: str = "<bytes>") -> "nx.Graph":
    """Build the navigation graph of one scan from the bytes of its connectivity file.

    Parameters
    ----------
    data : bytes
        The content of ``{scan}_connectivity.json``.
    scan : str
        The scan id, stored as ``G.graph["scan"]``.
    file : str
        Name used in error messages.

    Returns
    -------
    G : networkx.Graph
        Nodes are the included viewpoint ids in file order, with ``position`` (x, y, z) in
        metres; edges carry ``weight``, the Euclidean distance. ``G.graph`` holds ``scan`` and
        ``excluded`` (the ids of viewpoints that are not included) and ``asymmetric_pairs`` (sorted
        viewpoint pairs listed as unobstructed in one direction only).

    Raises
    ------
    ConnectivityError
        Invalid JSON, wrong top-level type, a missing or mistyped field, a pose that is not 16
        finite numbers, an ``unobstructed`` list of the wrong length, or a duplicate ``image_id``.

    Examples
    --------
    >>> import json
    >>> def vp(name, x, unob):
    ...     pose = [1, 0, 0, x, 0, 1, 0, 0, 0, 0, 1, 1.5, 0, 0, 0, 1]
    ...     return {"image_id": name, "pose": pose, "included": True, "unobstructed": unob}
    >>> raw = json.dumps([vp("a", 0.0, [False, True]), vp("b", 2.0, [True, False])]).encode()
    >>> G = parse_connectivity(raw, "toy")
    >>> sorted(G.edges(data="weight"))
    [('a', 'b', 2.0)]
    """
    return parse_scan(data, scan, file).to_networkx()


def parse_scan(data: bytes, scan: str, file: str = "<bytes>", *,
               released: bool = False) -> ScanGraph:
    """Like :func:`parse_connectivity`, as a :class:`ScanGraph` (no networkx needed).

    ``released``: the bytes are those of a file of the simulator's release (its SHA-256 is one
    of ``pp_r2r/checksums/connectivity.sha256``), each of which passes every check here
    (``tests/test_connectivity.py`` checks that each does): the checks of each value are skipped for
    it, the graph is the same.
    """
    try:
        items = _loads()(data)
    except ValueError as err:  # orjson's and json's decode errors are ValueErrors
        raise ConnectivityError(f"{file}: not valid JSON ({err})") from err
    if not isinstance(items, list):
        raise ConnectivityError(
            f"{file}: top level is a {type(items).__name__}, expected an array of viewpoints"
        )
    ids = [item["image_id"] for item in items] if released else _check_items(items, file)
    n = len(items)
    included = [item["included"] for item in items]
    keep = [i for i in range(n) if included[i]]
    position = [-1] * n  # index among the included viewpoints
    for k, i in enumerate(keep):
        position[i] = k
    out = [_unobstructed(file, i, item, released) for i, item in enumerate(items)]
    into = [set() for _ in range(n)]  # who lists i as unobstructed
    for i in keep:
        for j in out[i]:
            into[j].add(i)
    pos = [(float(p[3]), float(p[7]), float(p[11])) for p in (items[i]["pose"] for i in keep)]
    # An edge's length: the Euclidean distance summed as ((dx^2 + dy^2) + dz^2) and rooted,
    # the same float as numpy's row sums gave (math.dist scales, and may differ in the last bit).
    edges, asymmetric, sqrt = [], [], math.sqrt
    for i in keep:
        a = position[i]
        x, y, z = pos[a]
        row = sorted(out[i].union(into[i]))  # symmetrised by union, as load_nav_graphs
        for j in row[bisect_right(row, i):]:
            if included[j]:
                b = position[j]
                q = pos[b]
                dx, dy, dz = x - q[0], y - q[1], z - q[2]
                edges.append((a, b, sqrt(dx * dx + dy * dy + dz * dz)))
        for j in out[i].symmetric_difference(into[i]):  # listed one way only (rare)
            if j > i and included[j]:
                asymmetric.append(tuple(sorted((ids[i], ids[j]))))
    return ScanGraph(
        scan=scan,
        nodes=tuple(ids[i] for i in keep),
        positions=tuple(pos),
        edges=tuple(edges),
        excluded=frozenset(ids[i] for i in range(n) if not included[i]),
        asymmetric_pairs=tuple(sorted(asymmetric)),
    )


def _loads() -> Callable[[bytes], object]:
    """The JSON reader: orjson's where the program has imported it (the command line does), else
    the standard library's, which reads the same values (both round every number correctly),
    about 2.5x slower. Core imports no JSON package of its own, so that it runs where only the
    standard library is installed (inside an agent codebase, on Python 3.6)."""
    orjson = sys.modules.get("orjson")
    if orjson is not None:
        return orjson.loads
    import json  # here, not at the top: the program, which has orjson, never loads it

    return json.loads


_NUMBER = {int, float}
_BOOL = {bool}


def _check_items(items: list, file: str) -> List[str]:
    """The viewpoint ids of a connectivity file's items, each checked for its fields (but the
    values of ``unobstructed``, checked in bulk); :class:`ConnectivityError` if one is wrong."""
    n = len(items)
    ids: List[str] = []
    seen: Dict[str, int] = {}
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ConnectivityError(f"{file}: viewpoint {i}: expected an object")
        for field, kind in (("image_id", str), ("included", bool)):
            if not isinstance(item.get(field), kind):
                raise _bad(file, i, item, field, f"is missing or not a {kind.__name__}")
        vid = item["image_id"]
        if vid in seen:
            raise _bad(file, i, item, "image_id", f"repeats viewpoint {seen[vid]}")
        seen[vid] = i
        ids.append(vid)
        pose = item.get("pose")
        if not (
            isinstance(pose, list)
            and len(pose) == 16
            and set(map(type, pose)) <= _NUMBER
            and all(map(math.isfinite, pose))
        ):
            raise _bad(file, i, item, "pose", "is not a list of 16 finite numbers")
        unob = item.get("unobstructed")
        if not (isinstance(unob, list) and len(unob) == n):
            raise _bad(file, i, item, "unobstructed", f"is not a list of {n} booleans")
    return ids


def _unobstructed(file: str, i: int, item: dict, released: bool = False) -> Set[int]:
    """The viewpoints that viewpoint ``i`` lists as unobstructed, itself left out.

    The values are checked to be booleans in bulk (``map(type, ...)``, not for a ``released``
    file) and the ``True`` ones picked by ``itertools.compress``, both in C.
    """
    row = item["unobstructed"]
    if not released and set(map(type, row)) != _BOOL:
        raise _bad(file, i, item, "unobstructed", "holds a value that is not a boolean")
    found = set(compress(range(len(row)), row))
    found.discard(i)
    return found


class Walkable:
    """What :func:`walk_problem` needs of a graph (a :class:`networkx.Graph` has both): an
    interface, named in annotations only."""

    def __contains__(self, node) -> bool:
        raise NotImplementedError

    def has_edge(self, a, b) -> bool:
        raise NotImplementedError


def walk_problem(G: Walkable, path: Sequence[str], scan: Optional[str] = None,
                 excluded: Collection[str] = ()) -> Optional[Tuple[int, str]]:
    """``(index, why)`` of the first place ``path`` leaves the graph ``G``, or ``None`` when it
    is a walk of ``G`` (every viewpoint a node, every step an edge).

    ``index`` is the index in ``path`` of the viewpoint that is wrong: the unknown viewpoint, or
    the far end of a step that is not an edge; ``excluded`` names viewpoints the scan's file
    lists as not included (said so in ``why``).

    >>> import networkx as nx
    >>> G = nx.Graph([("a", "b"), ("b", "c")])
    >>> walk_problem(G, ["a", "b", "c"]) is None
    True
    >>> walk_problem(G, ["a", "c"], scan="toy")
    (1, 'c is not a navigable neighbour of a in scan toy')
    >>> walk_problem(G, ["a", "x"], scan="toy", excluded={"x"})
    (1, 'x is an excluded viewpoint of scan toy')
    """
    for k, vp in enumerate(path):
        if vp not in G:
            what = "an excluded" if vp in excluded else "not a"
            return k, f"{vp} is {what} viewpoint of scan {scan}"
    for k in range(1, len(path)):
        if not G.has_edge(path[k - 1], path[k]):
            return k, f"{path[k]} is not a navigable neighbour of {path[k - 1]} in scan {scan}"
    return None


def path_length(length: Callable[[str, str], float], path: Sequence[str]) -> float:
    """The length of ``path``: ``length(a, b)`` summed over its steps (``math.fsum``, exact, so
    the same float in any order); 0 for a single viewpoint. Every path length of the package
    (a build's new paths, TL of an evaluated trajectory, validate's and stats' checks) is this.

    >>> path_length(lambda a, b: 1.5, ["a", "b", "a"])
    3.0
    """
    return math.fsum(map(length, path, path[1:]))


def _euclid(p: Sequence[float], q: Sequence[float]) -> float:
    return math.sqrt(sum((a - b) * (a - b) for a, b in zip(p, q)))


_dist = getattr(math, "dist", _euclid)
"""Euclidean distance of two positions for :func:`nearest_alternative`: ``math.dist`` (Python
3.8+), whose value the split files hold; before 3.8 the plain root of the summed squares
(rarely, a different last bit). An edge's length (:func:`parse_scan`) is pinned to another
summation order."""


def nearest_alternative(position: Callable[[Any], Sequence[float]], neighbours: Iterable,
                        v) -> Optional[float]:
    """The distance from ``v`` to the nearest of ``neighbours`` (those of the cut edge's near
    end ``u``) other than ``v`` itself, by ``position``; ``None`` where ``u`` has no other
    neighbour. The radius rule of Section C.2 keeps a step whose value is below ``r``.

    >>> pos = {"b": (1.0, 0.0, 0.0), "x": (0.0, 1.0, 0.0), "y": (4.0, 0.0, 0.0)}
    >>> nearest_alternative(pos.__getitem__, ["b", "x", "y"], "b") == 2 ** 0.5
    True
    >>> nearest_alternative(pos.__getitem__, ["b"], "b") is None
    True
    """
    pv = position(v)
    d = [_dist(position(n), pv) for n in neighbours if n != v]
    return min(d) if d else None
