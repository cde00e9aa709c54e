"""Deletable edges of a ground-truth path (Algorithm 1) and perturbation-aware paths (Eq. 2-3).

Definitions
-----------
For a path ``p = (v_0, ..., v_N)`` on the navigation graph ``G``, step ``t`` is the edge
``(v_t, v_{t+1})``. Step ``t`` is **deletable** when, in ``G`` without that one edge, the goal
``v_N`` is still reachable from ``v_t`` (Algorithm 1). With a neighbour radius ``r`` (Section
C.2) the step must also leave an *alternative neighbour*: some neighbour ``n != v_{t+1}`` of
``v_t`` with ``|pos(n) - pos(v_{t+1})| < r`` (strictly, Euclidean distance of positions).

The **perturbation-aware path** of a deletable step is
``p[0..t-1] + shortest(v_t, m) + p[m+1..N]``, where ``shortest`` runs in ``G`` without the edge
and the **ground-truth policy** (:data:`POLICIES`) picks the rejoin index ``m > t``:

``rejoin`` (the paper's Eq. 2-3, the default)
    ``m`` is the index of the node of ``p[t+1..N]`` nearest to ``v_t`` by shortest-path length.
``local-detour``
    ``m = t + 1``: the cut edge ``(u, v) = (v_t, v_{t+1})`` is replaced by the shortest ``u``-``v``
    path, ``p[0..t-1] + shortest(u, v) + p[t+2..N]``.
``replan``
    ``m = N``: follow ``p`` to the cut, then the shortest path to the goal,
    ``p[0..t-1] + shortest(v_t, v_N)``.

Deletability does not depend on the policy.

Pinned choices
--------------
* Path lengths are compared with an absolute tolerance of :data:`LENGTH_TOL` metres: ``m`` is
  the earliest node on ``p`` whose distance is within the tolerance of the nearest candidate's
  (the paper's "as soon as possible"). Equal-length detours to the same node are broken by
  Dijkstra's order, which follows the graph's insertion order (file order for real scans).
* If ``p`` visits a node twice, the rejoin index is the earliest index ``> t`` of that node, and
  a node whose remaining path would use the deleted edge again is no rejoin candidate.
* Reachability is tested before the radius rule; a step failing both is ``goal_unreachable``.
* On a walk that goes along an edge twice, only its first step along it can be deleted: a
  later one is ``edge_walked_before`` (the path up to ``v_t``, which the new path keeps, would
  walk the deleted edge; the first step already cuts that edge).
* For ``local-detour`` on a path that uses the deleted edge again later, ``m`` is the first
  candidate (the index just after the edge's last use), so that the new path never walks along
  the deleted edge; for a simple path that is ``t + 1``.
* The detour may pass through nodes of ``p[0..t-1]``: the agent then backtracks.

References
----------
.. [1] Path-perturbed R2R: "Towards Deviation-Robust Agent Navigation via Perturbation-Aware
   Contrastive Learning" (PROPER), Section C.2, Algorithm 1, Eq. 2-3.
"""

from __future__ import annotations

import math
from heapq import heappop, heappush
from statistics import median
from itertools import combinations
from typing import TYPE_CHECKING, NamedTuple, Sequence

from pp_r2r.core.entry import Detour

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

    from pp_r2r.core.graph import ScanGraph

# networkx is imported where it is used, so that a build (which runs on ScanGraph) starts fast.

__all__ = [
    "LENGTH_TOL",
    "RADIUS_MODES",
    "parse_radius",
    "POLICIES",
    "GOAL_UNREACHABLE",
    "OUTSIDE_RADIUS",
    "EDGE_WALKED_BEFORE",
    "Perturbation",
    "MultiPerturbation",
    "Perturber",
    "deletion_sets",
    "scan_radius",
    "path_length",
    "deletable_steps",
    "is_deletable",
    "perturbed_gt_path",
    "perturbations",
    "check_policy",
]

LENGTH_TOL = 1e-9
"""Two path lengths (metres) closer than this are equal."""


POLICIES = ("rejoin", "local-detour", "replan")
"""The ground-truth policies: where the perturbation-aware path rejoins the original path
(the nearest node of the rest of it, the far end of the cut edge, or the goal)."""


def check_policy(policy: str) -> str:
    """``policy`` if it is one of :data:`POLICIES`, else :class:`ValueError`.

    >>> check_policy("replan")
    'replan'
    """
    if policy not in POLICIES:
        raise ValueError(f"unknown ground-truth policy {policy!r}: expected one of "
                         + ", ".join(POLICIES))
    return policy


GOAL_UNREACHABLE = "goal_unreachable"
"""Rejection reason: without the edge, the goal cannot be reached from ``v_t``."""

OUTSIDE_RADIUS = "outside_radius"
"""Rejection reason: no other neighbour of ``v_t`` lies within ``r`` of ``v_{t+1}``."""

EDGE_WALKED_BEFORE = "edge_walked_before"
"""Rejection reason: the walk went along the same edge before step ``t`` (only on walks that
repeat an edge)."""


class Perturbation(NamedTuple):
    """One perturbed episode: step ``t`` of ``original`` deleted, and the new ground truth."""

    step: int
    """``t``: the deleted edge is ``(original[t], original[t + 1])``."""
    deleted_edge: tuple[str, str]
    rejoin_index: int
    """Index of the rejoin node ``m`` on the original path (``> step``; ``step + 1`` for
    ``local-detour``, the goal's index for ``replan``)."""
    rejoin_node: str
    detour: tuple[str, ...]
    """Shortest path from ``original[t]`` to ``m`` without the edge, both ends included."""
    detour_length: float
    path: tuple[str, ...]
    """The perturbation-aware path."""
    length: float
    """Length of :attr:`path` in metres."""
    nearest_alternative: float | None
    """Distance from ``original[t + 1]`` to the nearest other neighbour of ``original[t]``."""


class MultiPerturbation(NamedTuple):
    """One perturbed episode with several deleted steps (``--deletions K``, ``K >= 2``).

    The ground truth follows the original path and, at each deleted step it meets, takes the
    policy's detour in the graph without *all* the deleted edges (see
    :meth:`Perturber.evaluate_sets`).
    """

    steps: tuple[int, ...]
    """``t_1 < ... < t_K``."""
    deleted_edges: tuple[tuple[str, str], ...]
    detours: tuple[Detour, ...]
    """The detours taken, in path order: one per deleted step the walk meets, so fewer than
    ``K`` when a ``rejoin`` or ``replan`` detour passes a later deleted step."""
    path: tuple[str, ...]
    length: float
    nearest_alternatives: tuple[float | None, ...]


def path_length(G: nx.Graph, path: Sequence[str], weight: str = "weight") -> float:
    """Sum of the edge weights along ``path`` (0 for a single node; a missing weight counts 1).

    >>> import networkx as nx
    >>> G = nx.path_graph(4)
    >>> nx.set_edge_attributes(G, 1.5, "weight")
    >>> path_length(G, [0, 1, 2, 1])
    4.5
    """
    return math.fsum(G[a][b].get(weight, 1) for a, b in zip(path, path[1:]))


RADIUS_MODES = ("none", "mean", "median")
"""The radius settings that are not a number of metres."""



def parse_radius(value: str | float | None) -> str | float:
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
    G: nx.Graph | ScanGraph, mode: str | float | None, weight: str = "weight"
) -> float | None:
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
        return float(median(lengths))
    raise ValueError(f"unknown radius mode {mode!r}: expected none, mean, median or metres")


class _Search:
    """A Dijkstra search from ``i`` without edge ``(i, j)`` that settles nodes only on demand.

    (``j = -1`` removes no edge: for several deleted edges the search runs on adjacency lists
    without them.)

    Queries on the same edge resume where the last one stopped, so each edge costs at most one
    full search, and usually a small part of one: the detour is a few edges long. Nodes are
    settled in exactly the order of a full Dijkstra run (ties by push order), so the answers are
    those of a full run.
    """

    __slots__ = ("adj", "i", "j", "dist", "pred", "pred_w", "done", "heap", "counter")

    def __init__(self, adj: list, i: int, j: int):
        n = len(adj)
        self.adj, self.i, self.j = adj, i, j
        self.dist = [math.inf] * n
        self.pred = [-1] * n
        self.pred_w = [0.0] * n  # length of the edge (pred[x], x)
        self.done = bytearray(n)
        self.dist[i] = 0.0
        self.heap = [(0.0, 0, i)]
        self.counter = 1

    def nearest(self, targets: list[int]) -> float | None:
        """The distance of the nearest of ``targets``, with every target within
        :data:`LENGTH_TOL` of it settled; ``None`` if none is reachable."""
        done, dist, heap = self.done, self.dist, self.heap
        best = min((dist[t] for t in targets if done[t]), default=None)
        if best is not None and (not heap or heap[0][0] > best + LENGTH_TOL):
            return best  # answered by what earlier queries settled
        pred, pred_w, adj, i, j = self.pred, self.pred_w, self.adj, self.i, self.j
        wanted = set(targets)
        while heap:
            if best is not None and heap[0][0] > best + LENGTH_TOL:
                return best
            d, _, x = heappop(heap)
            if done[x]:
                continue
            done[x] = 1
            if best is None and x in wanted:
                best = d  # nodes settle in order of distance: the first target is the nearest
            for y, w in adj[x]:
                if done[y] or (x == i and y == j) or (x == j and y == i):
                    continue
                nd = d + w
                if nd < dist[y]:
                    dist[y] = nd
                    pred[y] = x
                    pred_w[y] = w
                    heappush(heap, (nd, self.counter, y))
                    self.counter += 1
        return best

    def pick(self, targets: list[int], d_min: float) -> tuple[int, list[int], list[float]]:
        """After :meth:`nearest` gave ``d_min``: the offset in ``targets`` of the earliest target
        within :data:`LENGTH_TOL` of it, and the search's path to that target (node indices from
        ``i``, and the length of each edge)."""
        dist, pred, pred_w = self.dist, self.pred, self.pred_w
        limit = d_min + LENGTH_TOL
        offset = next(k for k, x in enumerate(targets) if dist[x] <= limit)
        x = targets[offset]
        chain, chain_w = [x], []
        while x != self.i:
            chain_w.append(pred_w[x])
            x = pred[x]
            chain.append(x)
        chain.reverse()
        chain_w.reverse()
        return offset, chain, chain_w


class Perturber:
    """Algorithm 1 and Eq. 2-3 on one scan graph, sharing work between paths.

    The shortest paths from ``v_t`` in ``G`` without edge ``(v_t, v_{t+1})`` answer both
    questions of a step (is the goal reachable, which rejoin node is nearest), and they depend
    only on that directed edge, not on the path. One Dijkstra search per edge, over
    integer-indexed adjacency lists, is kept and resumed by every path that crosses the edge; it
    settles nodes only as far as the nearest rejoin candidate.

    Rejoin candidates are the nodes ``p[i]``, ``i > t``, whose remaining path ``p[i..N]`` does not
    use the deleted edge (for a simple path, all of them). The goal is always one, so the goal is
    reachable exactly when some candidate is.

    Parameters
    ----------
    G : networkx.Graph
        Undirected graph. Nodes need a ``position`` (x, y, z) for the radius rule; without
        positions :attr:`Perturbation.nearest_alternative` is ``None``.
    radius : float or None
        Neighbour radius ``r`` in metres, or ``None`` for no constraint.
    weight : str
        Edge attribute holding the length (a missing one counts 1).
    policy : {"rejoin", "local-detour", "replan"}
        The ground-truth policy (see :data:`POLICIES` and the module's docstring): which
        candidate is the rejoin node. ``rejoin`` searches all of them for the nearest;
        ``local-detour`` takes only the first (``p[t+1]`` on a simple path), ``replan`` only
        the goal.

    Examples
    --------
    The path ``a-b-c-d`` with step 0 (``a-b``) deleted; unit edges but ``x-d`` (1.5 m)::

        a --- b
        |     |
        x --- c --- d
         `----------'

    >>> import networkx as nx
    >>> G = nx.Graph([("a", "b"), ("b", "c"), ("c", "d"), ("a", "x"), ("x", "c")], weight=1.0)
    >>> G.add_edge("x", "d", weight=1.5)
    >>> for q in POLICIES:
    ...     r = Perturber(G, policy=q).perturb(["a", "b", "c", "d"], 0)
    ...     print(f"{q:12} {'-'.join(r.path):12} rejoin {r.rejoin_index}, {r.length} m")
    rejoin       a-x-c-d      rejoin 2, 3.0 m
    local-detour a-x-c-b-c-d  rejoin 1, 5.0 m
    replan       a-x-d        rejoin 3, 2.5 m

    Without ``a-b``, ``c`` is 2 m from ``a``, ``b`` 3 m and ``d`` 2.5 m: ``rejoin`` takes the
    nearest, ``c``; ``local-detour`` must reach ``b`` (and walks back through ``c``);
    ``replan`` takes the shortest way to the goal.
    """

    def __init__(self, G: nx.Graph, radius: float | None = None, weight: str = "weight",
                 policy: str = "rejoin"):
        nodes = list(G)
        index = {n: i for i, n in enumerate(nodes)}
        positions = [d.get("position") for d in G.nodes.values()]
        adj = [[(index[m], d.get(weight, 1)) for m, d in G.adj[n].items()] for n in nodes]
        self._setup(nodes, positions, adj, radius, policy)

    @classmethod
    def from_scan(cls, scan: ScanGraph, radius: float | None = None,
                  policy: str = "rejoin") -> Perturber:
        """A Perturber on a :class:`~pp_r2r.core.graph.ScanGraph`: the same answers as on
        ``scan.to_networkx()``, without building the networkx graph."""
        adj: list[list[tuple[int, float]]] = [[] for _ in scan.nodes]
        # Row-major edges (i < j) reach each node's list in increasing neighbour order, which
        # is networkx's insertion order for the same edges: the same searches, the same ties.
        for i, j, w in scan.edges:
            adj[i].append((j, w))
            adj[j].append((i, w))
        self = cls.__new__(cls)
        self._setup(list(scan.nodes), list(scan.positions), adj, radius, policy)
        return self

    def _setup(self, nodes: list, positions: list, adj: list, radius: float | None,
               policy: str = "rejoin") -> None:
        self.policy = check_policy(policy)
        self.radius = radius
        self._has_positions = all(p is not None for p in positions)
        if radius is not None and not self._has_positions:
            raise ValueError("a radius needs a 'position' on every node")
        self._nodes = nodes
        self._index = {n: i for i, n in enumerate(nodes)}
        self._positions = positions
        self._adj = adj
        self._weights = {(nodes[i], nodes[j]): w for i, row in enumerate(adj) for j, w in row}
        self._searches: dict[tuple[int, int], _Search] = {}
        self._alternatives: dict[tuple[int, int], float | None] = {}
        # (i, j, *candidates) -> outcome of the step. The outcome depends only on the edge and
        # the candidate list (the policy only chooses that list), so the key is complete.
        self._steps: dict[tuple, object] = {}
        self._multi: dict[tuple, _Search] = {}  # (source, frozenset of cut edges) -> search

    def __contains__(self, node) -> bool:
        return node in self._index

    def is_edge(self, a, b) -> bool:
        """Whether ``(a, b)`` is an edge of the graph."""
        return (a, b) in self._weights

    def length(self, path: Sequence) -> float:
        """:func:`path_length` of ``path``, from this graph's weights."""
        w = self._weights
        return math.fsum(w[e] for e in zip(path, path[1:]))

    def nearest_alternative(self, u, v) -> float | None:
        """Euclidean distance from ``v`` to the nearest neighbour of ``u`` other than ``v``."""
        key = i, j = self._index[u], self._index[v]
        if key not in self._alternatives:
            pos = self._positions
            d = [math.dist(pos[n], pos[j]) for n, _ in self._adj[i] if n != j]
            self._alternatives[key] = min(d) if d else None
        return self._alternatives[key]

    def check(self, path: Sequence[str], step: int) -> str | None:
        """``None`` if ``step`` of ``path`` is deletable, else the rejection reason."""
        return self.evaluate(path, step)[0]

    def perturb(self, path: Sequence[str], step: int) -> Perturbation | None:
        """The perturbation of ``step``, or ``None`` if the step is not deletable."""
        return self.evaluate(path, step)[1]

    def evaluate(
        self, path: Sequence[str], step: int
    ) -> tuple[str | None, Perturbation | None]:
        """``(None, perturbation)`` for a deletable step, else ``(reason, None)``.

        Reachability is tested before the radius rule: a step failing both is
        ``goal_unreachable``.
        """
        if not 0 <= step < len(path) - 1:
            raise IndexError(f"step {step} out of range for a path of {len(path)} nodes")
        return self.evaluate_path(path, [step])[0]

    def evaluate_path(
        self, path: Sequence[str], steps: Sequence[int] | None = None
    ) -> list[tuple[str | None, Perturbation | None]]:
        """:meth:`evaluate` for each of ``steps`` (default: every step) of ``path``.

        The work that depends only on the path (node indices, edge lengths, whether the path is
        simple) is done once for all its steps.
        """
        index, weights = self._index, self._weights
        try:
            idx = [index[n] for n in path]
            ws = [weights[e] for e in zip(path, path[1:])]
        except KeyError:
            import networkx as nx

            bad = next((n for n in path if n not in index), None)
            if bad is not None:
                raise nx.NodeNotFound(f"{bad} is not a node of the graph") from None
            k = next(k for k, e in enumerate(zip(path, path[1:])) if e not in weights)
            raise nx.NetworkXError(
                f"step {k} ({path[k]}, {path[k + 1]}) is not an edge of the graph"
            ) from None
        last = len(path) - 1
        simple = len(set(idx)) == len(idx)
        out, steps_seen = [], self._steps
        if len(steps_seen) > 400_000:  # bounded: about 150 MB
            steps_seen.clear()
        for step in range(last) if steps is None else steps:
            i, j = idx[step], idx[step + 1]
            if not simple and any({idx[k], idx[k + 1]} == {i, j} for k in range(step)):
                out.append((EDGE_WALKED_BEFORE, None))
                continue
            first, targets = self._candidates(idx, step, simple)
            key = (i, j, *targets)
            known = steps_seen.get(key)
            if known is None:
                known = steps_seen[key] = self._step(i, j, targets, path[step], path[step + 1])
            if known.__class__ is str:
                out.append((known, None))
                continue
            offset, detour, chain_w, d, alt = known
            best = first + offset
            out.append((None, Perturbation(
                step, (path[step], path[step + 1]), best, path[best], detour, d,
                (*path[:step], *detour, *path[best + 1 :]),
                math.fsum(ws[:step] + chain_w + ws[best:]), alt,
            )))
        return out

    def evaluate_sets(
        self, path: Sequence[str], k: int, consecutive: bool = False
    ) -> tuple[list[tuple[str | None, Perturbation | None]],
               list[tuple[tuple[int, ...], str | None, MultiPerturbation | None]]]:
        """Every episode of ``path`` with ``k`` deleted steps (``--deletions K``).

        Returns ``(singles, sets)``: ``singles`` is :meth:`evaluate_path` of every step (which
        steps are deletable, Algorithm 1 with the radius rule), ``sets`` one
        ``(steps, reason, perturbation)`` per candidate set (:func:`deletion_sets` of the
        deletable steps), in lexicographic order. A candidate is rejected
        (``goal_unreachable``) unless, with all its edges removed, the goal is reachable from
        each cut point ``v_t``.

        The ground truth of a set walks the original path to the first deleted step ``t_1``;
        there, and at each later step ``s`` of ``p`` along a deleted edge that it meets, it
        leaves the path at ``v_s`` and takes the policy's detour in the graph without all ``k``
        edges to the rejoin node ``m`` (the nearest node of ``p[s+1..N]`` for ``rejoin``,
        ``p[s+1]`` for ``local-detour``, the goal for ``replan``; candidates are restricted as
        for one deletion when the path uses the edge again); then it goes on along ``p`` from
        ``m``. A detour may pass later deleted steps, so there may be fewer detours than
        ``k``. For ``k = 1`` this is exactly :meth:`evaluate_path`.
        """
        singles = self.evaluate_path(path)
        deletable = [t for t, (_, p) in enumerate(singles) if p is not None]
        sets = []
        idx = [self._index[n] for n in path]
        for steps in deletion_sets(deletable, k, consecutive):
            reason, result = self._evaluate_set(path, idx, steps, singles)
            sets.append((steps, reason, result))
        return singles, sets

    def _evaluate_set(self, path, idx, steps, singles):
        blocked: dict[int, set[int]] = {}
        for t in steps:
            i, j = idx[t], idx[t + 1]
            blocked.setdefault(i, set()).add(j)
            blocked.setdefault(j, set()).add(i)
        reach = self._component(idx[-1], blocked)
        if any(not reach[idx[t]] for t in steps):
            return GOAL_UNREACHABLE, None
        key = frozenset(frozenset((idx[t], idx[t + 1])) for t in steps)
        adj = None  # the adjacency lists without the deleted edges, made when first needed
        last = len(path) - 1
        nodes = self._nodes
        detours, pieces, pos = [], [], 0
        s = steps[0]  # the walk is kept as it is up to the first deleted step (as for k = 1)
        while s is not None:
            i = idx[s]
            first, targets = self._candidates(idx, s)
            search = self._multi.get((i, key))
            if search is None:
                if len(self._multi) > 100_000:
                    self._multi.clear()
                if adj is None:
                    adj = list(self._adj)
                    for x, ys in blocked.items():
                        adj[x] = [(y, w) for y, w in adj[x] if y not in ys]
                search = self._multi[i, key] = _Search(adj, i, -1)
            d_min = search.nearest(targets)
            if d_min is None:  # only for a path that revisits a cut point's far end
                return GOAL_UNREACHABLE, None
            offset, chain, _ = search.pick(targets, d_min)
            m = first + offset
            detour = tuple(nodes[x] for x in chain)
            detours.append(Detour(s, m, path[m], detour, search.dist[idx[m]]))
            pieces.extend(path[pos:s])
            pieces.extend(detour[:-1])
            pos = m  # go on along p from the rejoin node, to the next deleted edge it meets
            s = next((q for q in range(pos, last) if idx[q + 1] in blocked.get(idx[q], ())),
                     None)
        pieces.extend(path[pos:])
        new_path = tuple(pieces)
        return None, MultiPerturbation(
            tuple(steps), tuple((path[t], path[t + 1]) for t in steps), tuple(detours),
            new_path, self.length(new_path),
            tuple(singles[t][1].nearest_alternative for t in steps),
        )

    def _component(self, source: int, blocked: dict[int, set[int]]) -> bytearray:
        """``reach[x]`` is 1 where ``x`` is reachable from ``source`` without the blocked edges."""
        adj = self._adj
        reach = bytearray(len(adj))
        reach[source] = 1
        stack = [source]
        while stack:
            x = stack.pop()
            cut = blocked.get(x, ())
            for y, _ in adj[x]:
                if not reach[y] and y not in cut:
                    reach[y] = 1
                    stack.append(y)
        return reach

    def _candidates(self, idx: list[int], s: int, simple: bool = False) -> tuple[int, list[int]]:
        """``(first, targets)`` for a cut at step ``s`` of the path of node indices ``idx``: the
        policy's rejoin candidates, ``targets == idx[first:]`` for ``rejoin``. Candidates start
        after the cut edge's last use (on a ``simple`` path, at ``s + 1``)."""
        last = len(idx) - 1
        first = s + 1
        if not simple:  # candidates whose way on to the goal avoids the cut edge
            i, j = idx[s], idx[s + 1]
            for k in range(last - 1, s, -1):
                if {idx[k], idx[k + 1]} == {i, j}:
                    first = k + 1
                    break
        if self.policy == "rejoin":
            return first, idx[first:]
        if self.policy == "local-detour":
            return first, [idx[first]]
        return last, [idx[last]]  # replan: the goal, always a candidate

    def _step(self, i: int, j: int, targets: list[int], u, v):
        """A rejection reason, or ``(offset in targets, detour, its edge lengths, its length,
        nearest alternative)``: everything about a step that depends only on the edge and on the
        rejoin candidates, so paths that share both share the answer."""
        search = self._searches.get((i, j))
        if search is None:
            search = self._searches[i, j] = _Search(self._adj, i, j)
        d_min = search.nearest(targets)
        if d_min is None:
            return GOAL_UNREACHABLE
        alt = self.nearest_alternative(u, v) if self._has_positions else None
        if self.radius is not None and (alt is None or not alt < self.radius):
            return OUTSIDE_RADIUS
        offset, chain, chain_w = search.pick(targets, d_min)
        nodes = self._nodes
        return offset, tuple([nodes[x] for x in chain]), chain_w, search.dist[chain[-1]], alt


def deletion_sets(deletable: Sequence[int], k: int,
                  consecutive: bool = False) -> list[tuple[int, ...]]:
    """The candidate sets of ``k`` steps among the ``deletable`` ones, in lexicographic order.

    Every ``k``-subset, or with ``consecutive`` only the runs ``t, t+1, ..., t+k-1`` of
    deletable steps (R2R-UNO's choice).

    >>> deletion_sets([0, 1, 3], 2)
    [(0, 1), (0, 3), (1, 3)]
    >>> deletion_sets([0, 1, 2, 4], 2, consecutive=True)
    [(0, 1), (1, 2)]
    >>> deletion_sets([2, 5], 1)
    [(2,), (5,)]
    """
    if k < 1:
        raise ValueError(f"the number of deletions must be at least 1, not {k}")
    if not consecutive:
        return list(combinations(deletable, k))
    have = set(deletable)
    return [tuple(range(t, t + k)) for t in deletable if all(t + d in have for d in range(k))]


def is_deletable(G: nx.Graph, path: Sequence[str], step: int, radius: float | None = None) -> bool:
    """Whether step ``step`` of ``path`` is deletable (Algorithm 1, radius rule of Section C.2).

    >>> import networkx as nx
    >>> G = nx.cycle_graph(4)  # 0-1-2-3-0: every edge lies on a cycle
    >>> nx.set_edge_attributes(G, 1.0, "weight")
    >>> is_deletable(G, [0, 1, 2], 0)
    True
    >>> is_deletable(nx.path_graph(3), [0, 1, 2], 1)  # a bridge
    False
    """
    return Perturber(G, radius).check(path, step) is None


def deletable_steps(G: nx.Graph, path: Sequence[str], radius: float | None = None) -> list[int]:
    """The deletable steps ``t`` of ``path`` (Algorithm 1's ``OPA_n``), in path order.

    Parameters
    ----------
    G : networkx.Graph
        The scan's navigation graph, edge lengths in ``weight``.
    path : sequence of nodes
        A walk on ``G``; a single-node path has no steps.
    radius : float or None
        Neighbour radius ``r`` (see :func:`scan_radius`); ``None`` for no constraint.

    Returns
    -------
    list of int

    Notes
    -----
    One Dijkstra per step: ``O(N (E + V log V))`` for a path of ``N`` steps.

    Examples
    --------
    A triangle with a tail: the triangle's edges can be deleted, the tail (a bridge) cannot.

    >>> import networkx as nx
    >>> G = nx.Graph([(0, 1), (1, 2), (2, 0), (2, 3)])  # (2, 3) is the only bridge
    >>> nx.set_edge_attributes(G, 1.0, "weight")
    >>> deletable_steps(G, [0, 2, 3])
    [0]
    """
    p = Perturber(G, radius)
    return [t for t in range(len(path) - 1) if p.check(path, t) is None]


def perturbed_gt_path(
    G: nx.Graph, path: Sequence[str], step: int, policy: str = "rejoin"
) -> Perturbation:
    """The perturbation-aware ground truth for deleting step ``step`` of ``path`` (Eq. 2-3 for
    the default ``policy``, ``rejoin``; see :data:`POLICIES`).

    Raises
    ------
    networkx.NetworkXNoPath
        If the goal is unreachable once the edge is removed (the step is not deletable).

    Examples
    --------
    On a 5-cycle, deleting the first step of 0-1-2 sends the agent the other way round: the
    nearest node of ``[1, 2]`` from 0 without edge (0, 1) is 2 (two steps via 4, 3), not 1
    (four steps).

    >>> import networkx as nx
    >>> G = nx.cycle_graph(5)
    >>> nx.set_edge_attributes(G, 1.0, "weight")
    >>> r = perturbed_gt_path(G, [0, 1, 2], 0)
    >>> r.path, r.rejoin_node, r.detour_length
    ((0, 4, 3, 2), 2, 3.0)

    ``local-detour`` must rejoin at 1, the far end of the cut edge; ``replan`` at the goal 2:

    >>> perturbed_gt_path(G, [0, 1, 2], 0, "local-detour").path
    (0, 4, 3, 2, 1, 2)
    >>> perturbed_gt_path(G, [0, 1, 2], 0, "replan").path
    (0, 4, 3, 2)
    """
    result = Perturber(G, None, policy=policy).perturb(path, step)
    if result is None:
        import networkx as nx

        raise nx.NetworkXNoPath(f"step {step}: the goal is unreachable without the edge")
    return result


def perturbations(
    G: nx.Graph, path: Sequence[str], radius: float | None = None, policy: str = "rejoin"
) -> list[Perturbation]:
    """Every perturbed episode of ``path``: one :class:`Perturbation` per deletable step, its
    ground truth chosen by ``policy`` (see :data:`POLICIES`)."""
    p = Perturber(G, radius, policy=policy)
    return [r for t in range(len(path) - 1) if (r := p.perturb(path, t)) is not None]
