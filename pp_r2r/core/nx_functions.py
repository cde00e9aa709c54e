"""Algorithm 1 and Eq. 2-3 as plain functions of a networkx graph, each on a fresh
:class:`~pp_r2r.core.perturb.Perturber` (see that module for the definitions and the pinned
choices). To perturb many paths of one graph, make one Perturber and reuse it: it shares its
searches between paths.
"""

from typing import TYPE_CHECKING, List, Optional, Sequence

from pp_r2r.core.perturb import Perturber
from pp_r2r.core.records import Perturbation

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

__all__ = ["is_deletable", "deletable_steps", "perturbed_gt_path", "perturbations"]


def is_deletable(G: "nx.Graph", path: Sequence[str], step: int,
                 radius: Optional[float] = None) -> bool:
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


def deletable_steps(G: "nx.Graph", path: Sequence[str],
                    radius: Optional[float] = None) -> List[int]:
    """The deletable steps ``t`` of ``path`` (Algorithm 1's ``OPA_n``), in path order.

    Parameters
    ----------
    G : networkx.Graph
        The scan's navigation graph, edge lengths in ``weight``.
    path : sequence of nodes
        A walk on ``G``; a single-node path has no steps.
    radius : float or None
        Neighbour radius ``r`` (see :func:`~pp_r2r.core.radius.scan_radius`); ``None`` for no
        constraint.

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
    G: "nx.Graph", path: Sequence[str], step: int, policy: str = "rejoin"
) -> Perturbation:
    """The perturbation-aware ground truth for deleting step ``step`` of ``path`` (Eq. 2-3 for
    the default ``policy``, ``rejoin``; see :data:`~pp_r2r.core.perturb.POLICIES`).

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
    G: "nx.Graph", path: Sequence[str], radius: Optional[float] = None, policy: str = "rejoin"
) -> List[Perturbation]:
    """Every perturbed episode of ``path``: one :class:`Perturbation` per deletable step, its
    ground truth chosen by ``policy`` (see :data:`~pp_r2r.core.perturb.POLICIES`)."""
    p = Perturber(G, radius, policy=policy)
    found = (p.perturb(path, t) for t in range(len(path) - 1))
    return [r for r in found if r is not None]
