"""The records of a perturbation: what Algorithm 1 and Eq. 2-3 answer for a path, and what an
entry's ``perturbation`` field holds.

A leaf module: it imports nothing from the package, so that the modules that make the records
(:mod:`pp_r2r.core.perturb`, :mod:`pp_r2r.core.sets`) and those that write and read them
(:mod:`pp_r2r.core.entry`) import it and not each other. Each record is a ``NamedTuple``: cheap
to build (the build makes one per deletable step), immutable, and a plain tuple to a caller.
"""

from typing import List, NamedTuple, Optional, Tuple, Union

__all__ = ["Perturbation", "Detour", "MultiPerturbation", "PathOutcome", "EntryPerturbation"]


class Perturbation(NamedTuple):
    """One perturbed episode: step ``t`` of ``original`` deleted, and the new ground truth."""

    step: int
    """``t``: the deleted edge is ``(original[t], original[t + 1])``."""
    deleted_edge: Tuple[str, str]
    rejoin_index: int
    """Index of the rejoin node ``m`` on the original path (``> step``; ``step + 1`` for
    ``local-detour``, the goal's index for ``replan``)."""
    rejoin_node: str
    detour: Tuple[str, ...]
    """Shortest path from ``original[t]`` to ``m`` without the edge, both ends included."""
    detour_length: float
    path: Tuple[str, ...]
    """The perturbation-aware path."""
    length: float
    """Length of :attr:`path` in metres."""
    nearest_alternative: Optional[float]
    """Distance from ``original[t + 1]`` to the nearest other neighbour of ``original[t]``."""


class Detour(NamedTuple):
    """One detour of the ground truth: from ``original[step]`` to ``original[rejoin_index]``."""

    step: int
    rejoin_index: int
    rejoin_node: str
    path: Tuple[str, ...]
    length: float


class MultiPerturbation(NamedTuple):
    """One perturbed episode with several deleted steps (``--deletions K``, ``K >= 2``).

    The ground truth follows the original path and, at each deleted step it meets, takes the
    policy's detour in the graph without *all* the deleted edges (see
    :meth:`pp_r2r.core.perturb.Perturber.evaluate_sets`).
    """

    steps: Tuple[int, ...]
    """``t_1 < ... < t_K``."""
    deleted_edges: Tuple[Tuple[str, str], ...]
    detours: Tuple[Detour, ...]
    """The detours taken, in path order: one per deleted step the walk meets, so fewer than
    ``K`` when a ``rejoin`` or ``replan`` detour passes a later deleted step."""
    path: Tuple[str, ...]
    length: float
    nearest_alternatives: Tuple[Optional[float], ...]


class PathOutcome(NamedTuple):
    """Everything about one path that a build writes, in one shape for every ``K``
    (:meth:`pp_r2r.core.perturb.Perturber.outcome`)."""

    steps: List[Tuple[Optional[str], Optional[Perturbation]]]
    """``(reason, perturbation)`` per step, as
    :meth:`~pp_r2r.core.perturb.Perturber.evaluate_path` gives them."""
    sets: List[Tuple[Tuple[int, ...], Optional[str], Union[Perturbation, MultiPerturbation, None]]]
    """``(steps, reason, perturbation)`` per candidate set of deleted steps: with one deletion
    the deletable steps, each with its :class:`Perturbation`; with ``K >= 2`` every candidate
    set of :meth:`~pp_r2r.core.perturb.Perturber.evaluate_sets`."""
    length: float
    """The length of the path."""


class EntryPerturbation(NamedTuple):
    """An entry's ``perturbation`` field in one shape for every ``K`` (read by
    :func:`pp_r2r.core.entry.cuts_of`)."""

    steps: Tuple[int, ...]
    """The deleted steps ``t_1 < ... < t_K``: step ``t`` is the edge ``(p[t], p[t + 1])``."""
    deleted_edges: Tuple[Tuple[str, str], ...]
    nearest_alternatives: Tuple[Optional[float], ...]
    detours: Tuple[Detour, ...]
    radius: Optional[float]
    policy: str
    """``rejoin`` when the entry does not say (datasets built before policies existed)."""

    @property
    def k(self) -> int:
        """The number of deleted edges."""
        return len(self.steps)

    def is_deleted(self, a: str, b: str) -> bool:
        """Whether ``(a, b)`` is one of the deleted edges, in either direction."""
        return any((a, b) == e or (b, a) == e for e in self.deleted_edges)
