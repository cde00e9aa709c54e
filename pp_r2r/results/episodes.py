"""The episodes ``pp-r2r eval`` scores, and the scoring loop over them.

An :class:`Episode` is one entry of a split, checked (:mod:`pp_r2r.evaluate` reads and checks
the files), with its instruction ids and its perturbation. :func:`score_episodes` checks each
reference path against the scan's graph and the episode's graph, then scores every
instruction with :class:`pp_r2r.core.scoring.Scorer` (or the NDH scorer); :func:`per_free`
gives the per-free episode of a per-based one: the same instructions on its original path.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from pp_r2r.core.graph import walk_problem
from pp_r2r.core.navigation import NavEpisode, ScanTables
from pp_r2r.core.ndh_scoring import NDHScorer
from pp_r2r.core.scoring import Scorer
from pp_r2r.errors import AnnotationError
from pp_r2r.io.annotations import is_path

if TYPE_CHECKING:  # the annotation only
    from pp_r2r.core.records import EntryPerturbation

__all__ = ["Episode", "per_free", "score_episodes"]


@dataclass
class Episode:
    """One entry of a split, as scored."""

    index: int
    entry: dict
    where: str
    instr_ids: list[str]
    cuts: EntryPerturbation | None
    """The entry's perturbation read by :func:`~pp_r2r.core.entry.cuts_of`; ``None`` per-free."""

    def deleted(self) -> list[tuple[tuple[str, str], str]]:
        """``[(edge, field name), ...]``: the deleted edges and the fields that hold them."""
        if self.cuts is None:
            return []
        if "deleted_edge" in self.entry["perturbation"]:
            return [(self.cuts.deleted_edges[0], "perturbation.deleted_edge")]
        return [(e, f"perturbation.deleted_edges[{k}]")
                for k, e in enumerate(self.cuts.deleted_edges)]


def _check_deleted_edges(T: ScanTables, e: Episode) -> None:
    seen: dict[frozenset, str] = {}
    for edge, name in e.deleted():
        for k, v in enumerate(edge):
            if v not in T.index:
                raise AnnotationError(
                    f"{e.where}: field '{name}[{k}]': {v} is not a viewpoint of scan {T.scan}"
                )
        if not T.has_edge(T.index[edge[0]], T.index[edge[1]]):
            raise AnnotationError(
                f"{e.where}: field '{name}': ({edge[0]}, {edge[1]}) is not an edge of scan "
                f"{T.scan}"
            )
        if frozenset(edge) in seen:
            raise AnnotationError(
                f"{e.where}: field '{name}': ({edge[0]}, {edge[1]}) repeats "
                f"{seen[frozenset(edge)]}"
            )
        seen[frozenset(edge)] = name


def _check_walk(G, e: Episode, scan: str, excluded=()) -> None:
    """The reference path must be a walk of ``G``: the scan's graph (a networkx graph), then
    the episode's (a :class:`NavEpisode`, without the deleted edges)."""
    path = e.entry["path"]
    problem = walk_problem(G, path, scan, excluded)
    if problem is None:
        return
    k, why = problem
    for edge, name in e.deleted():
        if k and {path[k - 1], path[k]} == set(edge):
            why = (f"{path[k]} is not a navigable neighbour of {path[k - 1]} in the episode's "
                   f"graph of scan {scan}: it is the deleted edge {name}")
    raise AnnotationError(f"{e.where}: field 'path[{k}]': {why}")


def per_free(e: Episode) -> Episode:
    """The per-free episode of a per-based one: the same instructions on its original path,
    on the scan's whole graph."""
    if not is_path(e.entry.get("original_path")):
        raise AnnotationError(f"{e.where}: field 'original_path' is missing or not a non-empty "
                              "list - an entry's per-free episode is its original path")
    entry = {k: v for k, v in e.entry.items() if k != "perturbation"}
    return replace(e, entry=entry | {"path": e.entry["original_path"]}, cuts=None)


def score_episodes(episodes, tables, found, source, baseline, graph, policy, progress
                   ) -> list[dict]:
    """One record per instruction of ``episodes``: ``found[instr_id]`` is ``(index in the
    predictions, trajectory)``, unless ``baseline`` names one; ``progress`` wraps the loop."""
    records: list[dict] = []
    for e in progress(episodes, "scoring"):
        T = tables[e.entry["scan"]]
        _check_walk(T.G, e, T.scan, T.G.graph.get("excluded", ()))
        _check_deleted_edges(T, e)
        nav = NavEpisode(T, e.entry, graph)
        _check_walk(nav, e, T.scan)
        if "end_panos" in e.entry:
            scorer = NDHScorer(nav, e.entry["end_panos"], e.cuts, policy)
        else:
            scorer = Scorer(nav, e.cuts, policy)
        for iid in e.instr_ids:
            if baseline == "oracle":
                traj, where = nav.trajectory(nav.reference), f"oracle ({iid})"
            elif baseline == "stop":
                traj, where = [[nav.start, nav.heading, 0.0]], f"stop ({iid})"
            else:
                i, traj = found[iid]
                where = f"{source}: entry {i} (instr_id {iid})"
            records.append(scorer.record(iid, traj, where))
    return records
