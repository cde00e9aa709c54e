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
* Path lengths are compared with an absolute tolerance of
  :data:`~pp_r2r.core.search.LENGTH_TOL` metres: ``m`` is the earliest node on ``p`` whose
  distance is within the tolerance of the nearest candidate's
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

import math
from typing import TYPE_CHECKING, Dict, List, NamedTuple, Optional, Sequence, Tuple, Union

from pp_r2r.core import graph
from pp_r2r.core.records import MultiPerturbation, PathOutcome, Perturbation
from pp_r2r.core.search import Search, bridges
from pp_r2r.core.sets import EdgeSetSearches, deletion_sets

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

    from pp_r2r.core.graph import ScanGraph

# networkx is imported where it is used, so that a build (which runs on ScanGraph) starts fast.
# The records live in pp_r2r.core.records, the searches in pp_r2r.core.search, the radius in
# pp_r2r.core.radius, the sets of several deleted edges in pp_r2r.core.sets, and the one-call
# functions on a networkx graph (is_deletable, deletable_steps, perturbed_gt_path, perturbations)
# in pp_r2r.core.nx_functions.

__all__ = [
    "POLICIES",
    "GOAL_UNREACHABLE",
    "OUTSIDE_RADIUS",
    "EDGE_WALKED_BEFORE",
    "Perturber",
    "check_policy",
]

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


class _Step(NamedTuple):
    """What a step gives that depends only on its edge and its rejoin candidates, so that
    paths which share both share it (:meth:`Perturber._step`)."""

    reason: Optional[str]
    """The rejection reason; ``None`` for a deletable step, which has the fields below."""
    offset: int = 0
    """Index in the candidates of the rejoin node."""
    detour: Tuple[str, ...] = ()
    detour_w: Union[List[float], tuple] = ()
    """The length of each edge of :attr:`detour`."""
    detour_length: float = 0.0
    alternative: Optional[float] = None


_REJECTED = {reason: _Step(reason) for reason in (GOAL_UNREACHABLE, OUTSIDE_RADIUS)}

_record = tuple.__new__
"""``_record(Perturbation, fields)``: the record built from its fields at once, without the
Python-level ``__new__`` of a NamedTuple (one call less per deletable step)."""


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

    def __init__(self, G: "nx.Graph", radius: Optional[float] = None, weight: str = "weight",
                 policy: str = "rejoin"):
        self._setup(graph.indexed(G, weight), radius, policy)

    @classmethod
    def from_scan(cls, scan: "ScanGraph", radius: Optional[float] = None,
                  policy: str = "rejoin") -> "Perturber":
        """A Perturber on a :class:`~pp_r2r.core.graph.ScanGraph`: the same answers as on
        ``scan.to_networkx()``, without building the networkx graph."""
        self = cls.__new__(cls)
        self._setup(graph.indexed(scan), radius, policy)
        return self

    def _setup(self, g: graph.IndexedGraph, radius: Optional[float],
               policy: str = "rejoin") -> None:
        nodes, positions, adj = g.nodes, g.positions, g.adj
        self.policy = check_policy(policy)
        self.radius = radius
        self._has_positions = all(p is not None for p in positions)
        if radius is not None and not self._has_positions:
            raise ValueError("a radius needs a 'position' on every node")
        self._nodes = nodes
        self._index = g.index
        self._positions = positions
        self._adj = adj
        self._weights = [dict(row) for row in adj]
        """``_weights[i][j]``: the length of the edge ``(i, j)`` (node indices)."""
        self._searches: Dict[Tuple[int, int], Search] = {}
        self._bridges: Optional[Tuple[dict, List[int]]] = None  # see _reaches
        self._alternatives: Dict[Tuple[int, int], Optional[float]] = {}
        # (i, j, *candidates) -> outcome of the step. The outcome depends only on the edge and
        # the candidate list (the policy only chooses that list), so the key is complete.
        self._steps: Dict[tuple, _Step] = {}
        self.max_steps = 400_000
        """The step outcomes kept (about 300 bytes each) before they are forgotten."""
        self._sets = EdgeSetSearches(nodes, adj, self._index, self._weights)  # no cycle

    @property
    def cached_steps(self) -> int:
        """The step outcomes kept (see :attr:`max_steps` and :meth:`forget`)."""
        return len(self._steps)

    def forget(self) -> None:
        """Drop the kept step outcomes (the searches stay): for a caller that bounds the memory
        of many Perturbers together."""
        self._steps.clear()

    def __contains__(self, node) -> bool:
        return node in self._index

    def has_edge(self, a, b) -> bool:
        """Whether ``(a, b)`` is an edge of the graph (so that a Perturber is a
        :class:`~pp_r2r.core.graph.Walkable`)."""
        index = self._index
        return a in index and b in index and index[b] in self._weights[index[a]]

    def length(self, path: Sequence) -> float:
        """:func:`~pp_r2r.core.graph.path_length` of ``path``, from this graph's weights."""
        w, index = self._weights, self._index
        return graph.path_length(lambda a, b: w[index[a]][index[b]], path)

    def nearest_alternative(self, u, v) -> Optional[float]:
        """Euclidean distance from ``v`` to the nearest neighbour of ``u`` other than ``v``."""
        return self._alternative(self._index[u], self._index[v])

    def _alternative(self, i: int, j: int) -> Optional[float]:
        alt = self._alternatives.get((i, j), 0.0)
        if alt == 0.0:  # not known yet (a known 0.0 is recomputed: the same value)
            alt = self._alternatives[i, j] = graph.nearest_alternative(
                self._positions.__getitem__, [n for n, _ in self._adj[i]], j)
        return alt

    def check(self, path: Sequence[str], step: int) -> Optional[str]:
        """``None`` if ``step`` of ``path`` is deletable, else the rejection reason."""
        return self.evaluate(path, step)[0]

    def perturb(self, path: Sequence[str], step: int) -> Optional[Perturbation]:
        """The perturbation of ``step``, or ``None`` if the step is not deletable."""
        return self.evaluate(path, step)[1]

    def evaluate(
        self, path: Sequence[str], step: int
    ) -> Tuple[Optional[str], Optional[Perturbation]]:
        """``(None, perturbation)`` for a deletable step, else ``(reason, None)``.

        Reachability is tested before the radius rule: a step failing both is
        ``goal_unreachable``.
        """
        if not 0 <= step < len(path) - 1:
            raise IndexError(f"step {step} out of range for a path of {len(path)} nodes")
        return self.evaluate_path(path, [step])[0]

    def evaluate_path(
        self, path: Sequence[str], steps: Optional[Sequence[int]] = None
    ) -> List[Tuple[Optional[str], Optional[Perturbation]]]:
        """:meth:`evaluate` for each of ``steps`` (default: every step) of ``path``.

        The work that depends only on the path (node indices, edge lengths, whether the path is
        simple) is done once for all its steps.
        """
        return self._evaluate(path, steps)[0]

    def _evaluate(self, path: Sequence[str], steps: Optional[Sequence[int]] = None
                  ) -> Tuple[List[Tuple[Optional[str], Optional[Perturbation]]], List[float]]:
        """:meth:`evaluate_path`, and the length of each edge of ``path``."""
        index, weights = self._index, self._weights
        try:
            idx = [index[n] for n in path]
            ws = [weights[a][b] for a, b in zip(idx, idx[1:])]
        except KeyError:
            raise self._not_a_walk(path) from None
        last = len(path) - 1
        simple = len(set(idx)) == len(idx)
        out, steps_seen, rejoin = [], self._steps, self.policy == "rejoin"
        if len(steps_seen) > self.max_steps:  # bounded: about 300 bytes each
            steps_seen.clear()
        for step in range(last) if steps is None else steps:
            i, j = idx[step], idx[step + 1]
            if not simple and any({idx[k], idx[k + 1]} == {i, j} for k in range(step)):
                out.append((EDGE_WALKED_BEFORE, None))
                continue
            if simple and rejoin:  # the common case of _candidates, inline
                first, targets = step + 1, idx[step + 1:]
            else:
                first, targets = self._candidates(idx, step, simple)
            key = (i, j, *targets)
            known = steps_seen.get(key)
            if known is None:
                known = steps_seen[key] = self._step(i, j, targets)
            reason, offset, detour, chain_w, d, alt = known
            if reason is not None:
                out.append((reason, None))
                continue
            best = first + offset
            out.append((None, _record(Perturbation, (
                step, (path[step], path[step + 1]), best, path[best], detour, d,
                (*path[:step], *detour, *path[best + 1 :]),
                math.fsum(ws[:step] + chain_w + ws[best:]), alt,
            ))))
        return out, ws

    def evaluate_sets(
        self, path: Sequence[str], k: int, consecutive: bool = False
    ) -> Tuple[List[Tuple[Optional[str], Optional[Perturbation]]],
               List[Tuple[Tuple[int, ...], Optional[str], Optional[MultiPerturbation]]]]:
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
            alternatives = tuple(singles[t][1].nearest_alternative for t in steps)
            walked = self._sets.ground_truth(path, idx, steps, alternatives, self._candidates)
            sets.append((steps, GOAL_UNREACHABLE if walked is None else None, walked))
        return singles, sets

    def outcome(self, path: Sequence[str], k: int = 1, consecutive: bool = False) -> PathOutcome:
        """The :class:`PathOutcome` of ``path`` with ``k`` deleted edges per episode.

        With ``k = 1`` the candidate sets are the deletable steps themselves, with their
        :class:`Perturbation` (:meth:`evaluate_sets` would give the same ground truth, walked
        again); with ``k >= 2`` they are those of :meth:`evaluate_sets`.
        """
        if k == 1:
            steps, ws = self._evaluate(path)
            sets = [((t,), None, p) for t, (_, p) in enumerate(steps) if p is not None]
            return PathOutcome(steps, sets, math.fsum(ws))
        steps, sets = self.evaluate_sets(path, k, consecutive)
        return PathOutcome(steps, sets, self.length(path))

    def _candidates(self, idx: List[int], s: int, simple: bool = False) -> Tuple[int, List[int]]:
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

    def _step(self, i: int, j: int, targets: List[int]) -> _Step:
        """Everything about a step that depends only on the edge ``(i, j)`` (node indices) and on
        the rejoin candidates ``targets``, so paths that share both share the answer."""
        if not self._reaches(i, j, targets):
            return _REJECTED[GOAL_UNREACHABLE]
        alt = self._alternative(i, j) if self._has_positions else None
        if self.radius is not None and (alt is None or not alt < self.radius):
            return _REJECTED[OUTSIDE_RADIUS]  # known without a search
        search = self._searches.get((i, j))
        if search is None:
            search = self._searches[i, j] = Search(self._adj, i, j)
        d_min = search.nearest(targets)  # not None: a target is reachable
        offset, chain, chain_w = search.pick(targets, d_min)
        nodes = self._nodes
        return _record(_Step, (None, offset, tuple([nodes[x] for x in chain]), chain_w,
                               search.dist[chain[-1]], alt))

    def _reaches(self, i: int, j: int, targets: List[int]) -> bool:
        """Whether some node of ``targets`` (nodes of a walk through ``i``, so of its component)
        is reachable from ``i`` without the edge ``(i, j)``: always, unless the edge is a
        bridge; for a bridge, whether one lies on ``i``'s side of it (see
        :func:`~pp_r2r.core.search.bridges`). So a step that is rejected needs no search."""
        if self._bridges is None:
            self._bridges = bridges(self._adj)
        cuts, order = self._bridges
        cut = cuts.get((i, j))
        if cut is None:
            return True
        lo, hi, inside = cut
        return any((lo <= order[t] < hi) == inside for t in targets)

    def _not_a_walk(self, path: Sequence) -> Exception:
        """The networkx error for a ``path`` that leaves the graph: an unknown node
        (``NodeNotFound``) or a step that is no edge (``NetworkXError``)."""
        import networkx as nx

        k, _ = graph.walk_problem(self, path)
        if path[k] not in self:
            return nx.NodeNotFound(f"{path[k]} is not a node of the graph")
        return nx.NetworkXError(f"step {k - 1} ({path[k - 1]}, {path[k]}) is not an edge of the "
                                "graph")
