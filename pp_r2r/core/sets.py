"""Several deleted edges per episode (``--deletions K``, ``K >= 2``): the candidate sets of
deletable steps and their ground truth, walked in the graph without all the set's edges.

:class:`~pp_r2r.core.perturb.Perturber` decides which single steps are deletable and hands the
sets to :class:`EdgeSetSearches` (see :meth:`~pp_r2r.core.perturb.Perturber.evaluate_sets` for the
rule). With one deletion the set's ground truth is the step's own (a property test checks it),
so a build with ``K = 1`` never walks sets.
"""

from itertools import combinations
from typing import Callable, Dict, List, Optional, Sequence, Set, Tuple

from pp_r2r.core.graph import path_length
from pp_r2r.core.records import Detour, MultiPerturbation
from pp_r2r.core.search import Search, reachable

__all__ = ["deletion_sets", "EdgeSetSearches"]


def deletion_sets(deletable: Sequence[int], k: int,
                  consecutive: bool = False) -> List[Tuple[int, ...]]:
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


class EdgeSetSearches:
    """The searches on one graph without a set of deleted edges, and the ground truth they give
    a path that deletes the set (:meth:`ground_truth`).

    One :class:`~pp_r2r.core.search.Search` per cut point and set of edges, on adjacency lists
    without those edges, shared by every path that deletes the same set (bounded: the cache is
    emptied past 100,000 searches).

    Parameters
    ----------
    nodes, adj, index
        The graph's nodes, integer-indexed adjacency lists and ``index[node]``.
    weights : list of dict
        ``weights[i][j]``: the length of edge ``(i, j)`` (node indices), for the new paths'
        lengths.
    """

    def __init__(self, nodes: list, adj: list, index: dict, weights: list):
        self._nodes, self._adj, self._index, self._weights = nodes, adj, index, weights
        self._searches: Dict[tuple, Search] = {}  # (source, frozenset of cut edges) -> search

    def ground_truth(self, path: Sequence, idx: List[int], steps: Tuple[int, ...],
             alternatives: Tuple[Optional[float], ...],
             candidates: Callable[[List[int], int], Tuple[int, List[int]]],
             ) -> Optional[MultiPerturbation]:
        """The ground truth of deleting ``steps`` of ``path`` (node indices ``idx``), or
        ``None`` when the goal is unreachable from some cut point without all the edges.

        ``alternatives`` are the steps' nearest alternatives, recorded as they are;
        ``candidates(idx, s) -> (first, targets)`` gives the policy's rejoin candidates for a
        cut at step ``s`` (``targets`` the indices of ``idx[first:]`` it may rejoin at).
        """
        blocked: Dict[int, Set[int]] = {}
        for t in steps:
            i, j = idx[t], idx[t + 1]
            blocked.setdefault(i, set()).add(j)
            blocked.setdefault(j, set()).add(i)
        reach = reachable(self._adj, idx[-1], blocked)
        if any(not reach[idx[t]] for t in steps):
            return None
        key = frozenset(frozenset((idx[t], idx[t + 1])) for t in steps)
        adj = None  # the adjacency lists without the deleted edges, made when first needed
        last = len(path) - 1
        nodes = self._nodes
        detours, pieces, pos = [], [], 0
        s = steps[0]  # the walk is kept as it is up to the first deleted step (as for k = 1)
        while s is not None:
            i = idx[s]
            first, targets = candidates(idx, s)
            search = self._searches.get((i, key))
            if search is None:
                if len(self._searches) > 100_000:
                    self._searches.clear()
                if adj is None:
                    adj = list(self._adj)
                    for x, ys in blocked.items():
                        adj[x] = [(y, w) for y, w in adj[x] if y not in ys]
                search = self._searches[i, key] = Search(adj, i, -1)
            d_min = search.nearest(targets)
            if d_min is None:  # only for a path that revisits a cut point's far end
                return None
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
        w, index = self._weights, self._index
        return MultiPerturbation(
            tuple(steps), tuple((path[t], path[t + 1]) for t in steps), tuple(detours),
            new_path, path_length(lambda a, b: w[index[a]][index[b]], new_path),
            tuple(alternatives),
        )
