"""An episode's deleted edges, and the candidates an agent may be offered in it.

An *item* is an R2R-family entry as the codebases load it (a PP-R2R entry, or one of the
per-instruction copies EnvDrop, HAMT and DUET make of it: every field is kept). A PP-R2R item
has a ``perturbation`` in either form (:func:`pp_r2r.core.entry.cuts_of`: one deleted edge,
or ``K`` of them for a build with ``--deletions K``); its deleted edges are blocked in both
directions for the whole episode. A plain R2R item (per-free) blocks nothing. An NDH item
(CVDN's entry, :mod:`pp_r2r.core.ndh`) is read the same way: a PP-NDH episode's
``perturbation`` holds the edges deleted from its cut field's path, a plain NDH entry blocks
nothing; :func:`item_path` is the path its teacher follows.

>>> item = {"perturbation": {"steps": [0, 2], "deleted_edges": [["a", "b"], ["c", "d"]],
...                          "nearest_alternatives": [1.0, 1.0], "detours": [],
...                          "radius": None}}
>>> deleted_edges(item), is_blocked(item, "d", "c"), is_blocked({"path": ["a", "b"]}, "a", "b")
((('a', 'b'), ('c', 'd')), True, False)
>>> cands = [{"viewpointId": "b", "idx": 1, "pointId": 13}, {"viewpointId": "x", "idx": 2,
...          "pointId": 20}]
>>> filter_candidates(item, "a", cands)
[{'viewpointId': 'x', 'idx': 2, 'pointId': 20}]
"""

from typing import List, Mapping, Sequence, Tuple, TypeVar

from pp_r2r.core.entry import cuts_of
from pp_r2r.core.ndh import DEFAULT_PATH_FIELD, is_ndh, resolve_field

__all__ = ["deleted_edges", "is_blocked", "filter_candidates", "candidate_viewpoint",
           "item_path", "refused_walk", "episode_length"]

C = TypeVar("C")


def deleted_edges(item: Mapping) -> Tuple[Tuple[str, str], ...]:
    """The deleted edges of ``item``, as the entry lists them; ``()`` for a per-free item.

    Raises ``KeyError`` / ``TypeError`` / ``ValueError`` for a malformed ``perturbation``
    (``pp-r2r validate`` says which part is wrong).
    """
    p = item.get("perturbation")
    if p is None:
        return ()
    return cuts_of(p).deleted_edges


def item_path(item: Mapping, path_field: str = DEFAULT_PATH_FIELD) -> List[str]:
    """The path of ``item``: its ``path``, or an NDH item's (no ``path``) cut field for a
    PP-NDH episode, else the field ``path_field`` chooses (CVDN's ``--path_type``:
    :func:`pp_r2r.core.ndh.resolve_field`).

    >>> ndh = {"inst_idx": 1000000000007000, "planner_path": ["a", "e", "b"],
    ...        "original_planner_path": ["a", "b"], "player_path": ["a", "b", "c"]}
    >>> item_path(ndh, "player_path"), item_path({"inst_idx": 7, "player_path": ["a", "c"]},
    ...                                           "player_path")
    (['a', 'e', 'b'], ['a', 'c'])
    """
    if is_ndh(item):
        return item[resolve_field(item, path_field)]
    return item["path"]


def is_blocked(item: Mapping, a: str, b: str) -> bool:
    """Whether the move ``a -> b`` runs along one of ``item``'s deleted edges (either way)."""
    return a != b and any((a, b) == e or (b, a) == e for e in deleted_edges(item))


def candidate_viewpoint(candidate) -> str:
    """The viewpoint a candidate leads to: a dict's ``viewpointId`` (the candidate dicts of
    EnvDrop, Recurrent-VLN-BERT, HAMT and DUET), else the ``viewpointId`` attribute (a
    MatterSim ``ViewPoint`` of ``navigableLocations``)."""
    if isinstance(candidate, Mapping):
        return candidate["viewpointId"]
    return candidate.viewpointId


def filter_candidates(item: Mapping, viewpoint: str, candidates: Sequence[C]) -> List[C]:
    """``candidates`` at ``viewpoint`` less those along a deleted edge of ``item``.

    Each kept candidate is the same object, with all its fields: a candidate dict's ``idx``
    and ``pointId`` index the simulator's unfiltered ``navigableLocations`` and its 36 views,
    so the codebases' ``make_equiv_action`` works unchanged on the filtered list. A
    ``navigableLocations`` list keeps its first element (the current viewpoint itself).

    Filter the list a codebase's ``make_candidate`` *returns*, per episode: its
    ``buffered_state_dict`` cache is keyed by scan and viewpoint and shared by every episode,
    so a filter placed before the cache leaks one episode's deleted edges into the others.
    """
    edges = deleted_edges(item)
    if not edges:
        return list(candidates)
    blocked = {b for a, b in edges if a == viewpoint} | {a for a, b in edges if b == viewpoint}
    blocked.discard(viewpoint)
    return [c for c in candidates if candidate_viewpoint(c) not in blocked]


def _viewpoint(step) -> str:
    """A trajectory step's viewpoint: the step itself, or its first field (``[viewpoint,
    heading, elevation]``, as the codebases write a trajectory)."""
    return step if isinstance(step, str) else step[0]


def refused_walk(item: Mapping, trajectory: Sequence[C]) -> List[C]:
    """``trajectory`` up to its first move along a deleted edge of ``item``, that move
    refused: the walk as an environment that blocks the edge leaves it, stopped where the move
    began. ``pp-r2r eval`` scores a trajectory so by default (``--invalid-moves refuse``), and
    the patched evaluators score this walk. Steps are viewpoints or ``[viewpoint, ...]``.

    >>> item = {"path": ["a", "e", "b"], "perturbation": {"deleted_edge": ["a", "b"],
    ...         "step": 0, "rejoin_index": 1, "rejoin_node": "b", "detour": ["a", "e", "b"],
    ...         "detour_length": 2}}
    >>> refused_walk(item, [["a", 0.0, 0.0], ["a", 0.5, 0.0], ["b", 0.5, 0.0], ["c", 0, 0]])
    [['a', 0.0, 0.0], ['a', 0.5, 0.0]]
    >>> refused_walk(item, ["a", "e", "b"]), refused_walk({"path": ["a", "b"]}, ["a", "b"])
    (['a', 'e', 'b'], ['a', 'b'])
    """
    edges = {frozenset(e) for e in deleted_edges(item)}
    for k in range(1, len(trajectory) if edges else 0):
        a, b = _viewpoint(trajectory[k - 1]), _viewpoint(trajectory[k])
        if a != b and frozenset((a, b)) in edges:
            return list(trajectory[:k])
    return list(trajectory)


def episode_length(items, stop: int = 1, path_field: str = DEFAULT_PATH_FIELD) -> int:
    """The steps an agent needs to walk the longest path of ``items`` and stop: its number of
    moves plus ``stop`` (the steps after the last move: 1 where stopping is one action, 2 for
    DUET, whose last step only stops). A codebase's own episode length (EnvDrop's
    ``--maxAction`` 20, 15 in the others) is shorter than some PP-R2R paths; the patches run
    the longer of the two.

    >>> episode_length([{"path": ["a", "b", "c"]}, {"path": ["a", "e", "f", "b"]}])
    4
    """
    return max((len(item_path(item, path_field)) - 1 for item in items), default=0) + stop
