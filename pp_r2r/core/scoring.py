"""Score trajectories on navigation episodes, and summarise the scores: the evaluator's library.

Pure (no file I/O): :class:`Scorer` scores the trajectories of one
:class:`~pp_r2r.core.navigation.NavEpisode` with every metric of :mod:`pp_r2r.core.metrics`
and gives one record per instruction; :func:`summarize` aggregates such records into the
summary that ``pp-r2r eval`` reports (:mod:`pp_r2r.evaluate` reads the files and calls both).
Training code scores its own rollouts with the same two calls.

Scoring
-------
Distances are shortest-path lengths on the episode's graph: the scan's graph for a per-free
episode, the scan's graph without every deleted edge for a per-based one (one edge for the
paper's PP-R2R, ``K`` for a build with ``--deletions K``); with ``graph="full"`` per-based
episodes are scored on the scan's whole graph, which is what evaluators that know nothing of
deleted edges compute on PP-R2R files. The reference path ``R`` is the entry's ``path`` (the
perturbation-aware path of a PP-R2R entry); ``SPL``'s reference length is the shortest
start-goal distance in the scoring graph, ``SPL_gt``'s the length of ``R``.

Pinned choices
--------------
* **Agent path.** ``P`` is the trajectory's viewpoints with consecutive repeats merged (turning
  in place is not moving); TL, nDTW and CLS are computed on it.
* **Invalid moves.** A step to a viewpoint that is neither the current one nor a navigable
  neighbour in the scoring graph is an *invalid move*, reason ``deleted_edge`` (a move along
  any of the episode's deleted edges) or ``not_neighbour``; each is listed in its record and
  counted per instruction and in the summary, whatever the policy. Steps are numbered as
  ``perturbation.step`` numbers them, from 0, a step being the move from one viewpoint to
  the next: a move's ``trajectory_step`` ``k`` goes from ``trajectory[k]`` to
  ``trajectory[k + 1]``, and its ``path_step`` is the deleted step ``t`` of
  ``original_path`` whose edge it walks (``None`` for a ``not_neighbour`` move). An agent
  that follows ``original_path`` without turning in place walks the deleted edge at
  ``trajectory_step == path_step``. What a move along a deleted edge does to the scores is
  the policy's (:data:`INVALID_MOVES`):

  - ``refuse`` (the default): the environment refuses a move along a deleted edge, as a
    simulator that hides the edge would. The trajectory is scored as if the agent had stopped
    where the refused move began: every metric (TL, NE, SR, OSR, SPL, SPL_gt, nDTW, SDTW, CLS)
    is taken on the walk up to that viewpoint, and what the trajectory does after it is not
    scored (its moves are still listed). The refusal is counted (``refused_moves``, one at
    most per trajectory) and marked ``"refused": true`` on the move.
  - ``fail``: the same stop, and the instruction scores zero on every rate (SR, OSR, SPL,
    SPL_gt, nDTW, SDTW, CLS); TL and NE are those of the walk up to the stop.
  - ``count``: the move is scored as the Matterport3D evaluator scores any step, as a jump
    charged its shortest-path distance on the episode's graph (the detour), and only counted.

  A ``not_neighbour`` move (a jump to a viewpoint that is no neighbour at all) is scored as
  under ``count`` by every policy: it is a gap in the record of a walk (a trajectory that
  lists some of the viewpoints walked), not evidence of a walk through a deleted edge, and
  the distance it is charged is measured on the episode's graph, without the deleted edges,
  so it can gain nothing by them. ``--strict`` fails either kind. Under ``graph="full"`` no
  edge is deleted: a move along a deleted edge is valid, never refused, and still counted as
  a ``deleted_edge_move``.
* **Several deletions.** Records of an entry with ``K >= 2`` deleted edges carry ``deletions``
  (``K``) and ``detours`` (the number of detours of the ground truth: fewer than ``K`` where a
  detour passes beyond a later deleted step, one for ``replan``); where there are such records
  the summary gains ``groups``: the per-based records split by ``(K, detours)``, a one-deletion
  record in ``(1, 1)``. Records and summaries of one-deletion splits carry neither, as the
  paper's PP-R2R is reported.
* **Unreachable viewpoints.** Where the scoring graph has no path between two viewpoints (only
  after an invalid move: to an isolated viewpoint, or across a deleted bridge) the distance is
  the straight-line distance between their positions, so that no output is ever infinite or NaN;
  a viewpoint from which the goal cannot be reached never counts as within 3 m of it (SR, OSR
  and SDTW), and is not a candidate for the oracle error.
* **Rates** in the summary (SR, OSR, SPL, SPL_gt, nDTW, SDTW, CLS) are percentages, means over
  instructions; TL and NE are means in metres. The records keep fractions.

Examples
--------
The house of the tests without its edge ``a-b``; the reference is ``a-e-f-b``::

    a -x- b
    |     |
    e --- f

>>> import networkx as nx
>>> from pp_r2r.core.navigation import NavEpisode, ScanTables
>>> G = nx.Graph()
>>> for name, xy in {"a": (0, 0), "b": (1, 0), "e": (0, -1), "f": (1, -1)}.items():
...     G.add_node(name, position=(float(xy[0]), float(xy[1]), 1.5))
>>> G.add_weighted_edges_from([("a", "b", 1.0), ("a", "e", 1.0), ("e", "f", 1.0),
...                            ("f", "b", 1.0)])
>>> ep = NavEpisode(ScanTables(G), {"scan": "house", "path_id": 7, "path": ["a", "e", "f", "b"],
...                                 "perturbation": {"deleted_edge": ["a", "b"]}})
>>> scorer = Scorer(ep)  # invalid_moves="refuse"
>>> walked = scorer.record("7_0", [["a", 0, 0], ["e", 0, 0], ["f", 0, 0], ["b", 0, 0]])
>>> cut = scorer.record("7_1", [["a", 0, 0], ["b", 0, 0]])  # along the deleted edge
>>> walked["spl"], cut["refused_moves"], cut["trajectory_length"], cut["nav_error"]
(1.0, 1, 0.0, 3.0)
>>> Scorer(ep, invalid_moves="count").score([["a", 0, 0], ["b", 0, 0]])["trajectory_length"]
3.0
>>> s = summarize([walked, cut])
>>> s["metrics"]["SR"], s["invalid_moves"]["refused"], s["num_paths"]
(50.0, 1, 1)
"""

import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from pp_r2r.core import metrics
from pp_r2r.core.graph import path_length
from pp_r2r.core.records import EntryPerturbation
from pp_r2r.core.navigation import NavEpisode
from pp_r2r.errors import EvalError

__all__ = ["METRICS", "UNITS", "PER_FREE", "PER_BASED", "INVALID_MOVES", "Scorer", "summarize",
           "metric_means"]

METRICS = ("TL", "NE", "SR", "OSR", "SPL", "SPL_gt", "nDTW", "SDTW", "CLS")
"""Summary metrics, in reporting order."""
UNITS = {m: ("m" if m in ("TL", "NE") else "%") for m in METRICS}
PER_FREE = "per-free"
PER_BASED = "per-based"
INVALID_MOVES = ("refuse", "fail", "count")
"""What a move along a deleted edge does to the scores (see the module's Pinned choices); the
first is the default."""

_RATES = {
    "SR": "success",
    "OSR": "oracle_success",
    "SPL": "spl",
    "SPL_gt": "spl_gt",
    "nDTW": "ndtw",
    "SDTW": "sdtw",
    "CLS": "cls",
}
"""Summary rate -> the record field it is the mean of."""


class Scorer:
    """Scores trajectories of one episode, sharing the reference's distance rows.

    Parameters
    ----------
    ep : NavEpisode
        The episode (its graph is the scoring graph: see the module's Scoring).
    cuts : EntryPerturbation, optional
        The entry's perturbation (:func:`pp_r2r.core.entry.cuts_of`): the records of its moves
        along a deleted edge name the deleted step (``path_step``), and those of an entry
        with several deleted edges its number of detours. Without it (an entry that names
        only its deleted edges), ``path_step`` is ``None`` and one detour is assumed.
    invalid_moves : {"refuse", "fail", "count"}
        What a move along a deleted edge does (see the module's Pinned choices).
    """

    def __init__(self, ep: NavEpisode, cuts: Optional[EntryPerturbation] = None,
                 invalid_moves: str = "refuse"):
        if invalid_moves not in INVALID_MOVES:
            raise ValueError(f"invalid_moves must be one of {INVALID_MOVES}, not "
                             f"{invalid_moves!r}")
        self.policy = invalid_moves
        self.ep = ep
        T = self.T = ep.tables
        self.dist = ep.distances
        self.R = [T.index[v] for v in ep.reference]
        self.rows = np.stack([self.dist.row(r) for r in self.R])  # |R| x n
        self.goal_row = self.rows[-1]
        self.start = self.R[0]
        self.shortest = float(self.goal_row[self.start])
        self.ref_length = math.fsum(T.weights[a][b] for a, b in zip(self.R, self.R[1:]))
        self.deleted = frozenset(
            frozenset((T.index[u], T.index[v])) for u, v in ep.original_deleted_edges
        )
        self.group = (len(ep.original_deleted_edges), 1 if cuts is None else len(cuts.detours))
        self.path_steps = {} if cuts is None else {
            frozenset((T.index[u], T.index[v])): t for (u, v), t in zip(cuts.deleted_edges,
                                                                         cuts.steps)}

    def record(self, instr_id: str, trajectory: Sequence, where: str = "<trajectory>") -> dict:
        """The record of one instruction: its ids and setting, then :meth:`score`'s fields."""
        ep = self.ep
        rec = {"instr_id": instr_id, "path_id": ep.path_id, "scan": ep.scan,
               "setting": PER_BASED if ep.perturbed else PER_FREE}
        if self.group[0] >= 2:
            rec["deletions"], rec["detours"] = self.group
        rec.update(self.score(trajectory, where))
        return rec

    def score(self, trajectory: Sequence, where: str = "<trajectory>") -> dict:
        """Every metric of ``trajectory`` (``[[viewpoint, heading, elevation], ...]``).

        Raises :class:`~pp_r2r.errors.EvalError` (prefixed with ``where``) for a viewpoint
        that is not one of the scan's, or a trajectory that does not begin at the start.
        """
        P, arrive = self._path(trajectory, where)
        invalid, deleted_moves, stop = self._moves(P, arrive)
        out = self._path_scores(P[:stop])
        if stop < len(P) and self.policy == "fail":
            out.update(dict.fromkeys(_RATES.values(), 0.0), success=False, oracle_success=False)
        out.update({
            "steps": len(trajectory) - 1,
            "moves": len(P) - 1,
            "invalid_moves": invalid,
            "num_invalid_moves": len(invalid),
            "deleted_edge_moves": deleted_moves,
            "refused_moves": int(stop < len(P)),
        })
        return out

    def _path(self, trajectory: Sequence, where: str) -> Tuple[List[int], List[int]]:
        """``(P, arrive)``: the viewpoint indices with stays merged, and at which trajectory
        step each of them is reached."""
        T, ep = self.T, self.ep
        P: List[int] = []
        arrive: List[int] = []
        for k, step in enumerate(trajectory):
            i = T.index.get(step[0])
            if i is None:
                what = "an excluded" if step[0] in T.G.graph.get("excluded", ()) else "not a"
                raise EvalError(
                    f"{where}: field 'trajectory[{k}]': {step[0]} is {what} viewpoint of scan "
                    f"{ep.scan}"
                )
            if not P or i != P[-1]:
                P.append(i)
                arrive.append(k)
        if P[0] != self.start:
            raise EvalError(
                f"{where}: field 'trajectory[0]': {trajectory[0][0]} is not the episode's start "
                f"{ep.start} - trajectories must include the start viewpoint"
            )
        return P, arrive

    def _moves(self, P: List[int], arrive: List[int]) -> Tuple[List[dict], int, int]:
        """``(invalid moves, moves along deleted edges, stop)`` of the walk ``P``: the records
        of its invalid moves, and the length of the part of ``P`` that is scored (all of it,
        unless the policy refuses a move: then up to the viewpoint the move left)."""
        T, has_edge = self.T, self.dist.has_edge
        invalid, deleted_moves, stop = [], 0, len(P)
        for n in range(1, len(P)):
            a, b = P[n - 1], P[n]
            along_deleted = frozenset((a, b)) in self.deleted
            deleted_moves += along_deleted
            if not has_edge(a, b):
                move = {"trajectory_step": arrive[n] - 1,
                        "path_step": self.path_steps.get(frozenset((a, b))),
                        "from": T.nodes[a], "to": T.nodes[b],
                        "reason": "deleted_edge" if along_deleted else "not_neighbour"}
                if along_deleted and self.policy != "count" and stop == len(P):
                    move["refused"], stop = True, n
                invalid.append(move)
        return invalid, deleted_moves, stop

    def _euclid(self, a, b) -> float:
        return float(np.linalg.norm(self.T.positions[a] - self.T.positions[b]))

    def _move_length(self, a: int, b: int) -> float:
        if self.dist.has_edge(a, b):
            return self.T.weights[a][b]
        d = float(self.dist.row(a)[b])  # a jump: charged its shortest-path distance
        return d if math.isfinite(d) else self._euclid(a, b)

    def _path_scores(self, P: List[int]) -> dict:
        """TL, NE, the oracle error, SR, OSR, SPL, SPL_gt, nDTW, SDTW and CLS of the walk ``P``."""
        T = self.T
        tl = path_length(self._move_length, P)
        to_goal = self.goal_row[P]
        reachable = np.isfinite(to_goal)
        final_reachable = bool(reachable[-1])
        ne = float(to_goal[-1]) if final_reachable else self._euclid(P[-1], self.R[-1])
        oe = float(to_goal[reachable].min())  # the start always reaches the goal
        succeeded = final_reachable and metrics.success(ne)
        costs = self.rows[:, P].T
        if not np.isfinite(costs).all():
            eu = np.linalg.norm(
                T.positions[P][:, None, :] - T.positions[self.R][None, :, :], axis=2
            )
            costs = np.where(np.isfinite(costs), costs, eu)
        costs = costs.tolist()
        nd = metrics.ndtw(costs)
        return {
            "trajectory_length": tl,
            "nav_error": ne,
            "oracle_error": oe,
            "success": succeeded,
            "oracle_success": metrics.success(oe),
            "spl": metrics.spl(succeeded, self.shortest, tl),
            "spl_gt": metrics.spl(succeeded, self.ref_length, tl),
            "ndtw": nd,
            "sdtw": metrics.sdtw(succeeded, nd),
            "cls": metrics.cls(costs, tl, self.ref_length),
            "shortest_distance": self.shortest,
            "reference_length": self.ref_length,
            "goal_reachable": final_reachable,
        }


def _mean(values) -> float:
    values = list(values)
    return math.fsum(values) / len(values)


def metric_means(records: Sequence[dict]) -> dict:
    """:data:`METRICS` over ``records``: TL and NE means in metres, the rates in percent.

    >>> metric_means([{"trajectory_length": 4.0, "nav_error": 1.0, "success": True,
    ...                "oracle_success": True, "spl": 0.5, "spl_gt": 1.0, "ndtw": 0.5,
    ...                "sdtw": 0.5, "cls": 0.25}])["SPL"]
    50.0
    """
    m = {
        "TL": _mean(r["trajectory_length"] for r in records),
        "NE": _mean(r["nav_error"] for r in records),
    }
    for key, field_ in _RATES.items():
        m[key] = 100.0 * _mean(float(r[field_]) for r in records)
    return {k: m[k] for k in METRICS}


def _groups(records: Sequence[dict]) -> List[dict]:
    """The per-based records split by ``(K, detours)``: one summary per group, in order."""
    by: Dict[Tuple[int, int], List[dict]] = {}
    for r in records:
        if r["setting"] == PER_BASED:
            by.setdefault((r.get("deletions", 1), r.get("detours", 1)), []).append(r)
    return [
        {
            "deletions": k,
            "detours": d,
            "num_episodes": len(rs),
            "num_paths": len({r["path_id"] for r in rs}),
            "metrics": metric_means(rs),
            "invalid_moves": sum(r["num_invalid_moves"] for r in rs),
            "refused_moves": sum(r["refused_moves"] for r in rs),
            "deleted_edge_moves": sum(r["deleted_edge_moves"] for r in rs),
        }
        for (k, d), rs in sorted(by.items())
    ]


def summarize(records: Sequence[dict], *, invalid_moves: str = "refuse",
              num_paths: Optional[int] = None) -> dict:
    """The summary of scored records (:meth:`Scorer.record`), at least one.

    Parameters
    ----------
    records : sequence of dict
        One record per instruction.
    invalid_moves : {"refuse", "fail", "count"}
        The policy the records were scored under (the :class:`Scorer`'s), recorded as
        ``invalid_moves.policy``.
    num_paths : int, optional
        The number of entries scored; default the number of distinct ``path_id``.

    Returns
    -------
    dict
        ``setting`` (``per-free``, ``per-based`` or ``mixed``), the counts (``num_episodes``
        instructions, ``num_paths`` entries, ``num_per_free`` and ``num_per_based``
        instructions), ``metrics`` (:data:`METRICS` in :data:`UNITS`), ``units``,
        ``success_distance``, ``invalid_moves`` (``total``, ``episodes`` with one, and per
        reason), ``deleted_edge_moves``, ``unreachable_goal`` (instructions that end where the
        goal cannot be reached); ``groups`` where a record has ``deletions`` (see the module's
        Pinned choices).
    """
    if not records:
        raise ValueError("no records to summarise")
    settings = {r["setting"] for r in records}
    reasons = {"deleted_edge": 0, "not_neighbour": 0}
    for r in records:
        for mv in r["invalid_moves"]:
            reasons[mv["reason"]] += 1
    summary = {
        "setting": settings.pop() if len(settings) == 1 else "mixed",
        "num_episodes": len(records),
        "num_paths": len({r["path_id"] for r in records}) if num_paths is None else num_paths,
        "num_per_free": sum(r["setting"] == PER_FREE for r in records),
        "num_per_based": sum(r["setting"] == PER_BASED for r in records),
        "metrics": metric_means(records),
        "units": dict(UNITS),
        "success_distance": metrics.SUCCESS_DISTANCE,
        "invalid_moves": {
            "total": sum(r["num_invalid_moves"] for r in records),
            "episodes": sum(r["num_invalid_moves"] > 0 for r in records),
            **reasons,
            "refused": sum(r["refused_moves"] for r in records),
            "policy": invalid_moves,
        },
        "deleted_edge_moves": sum(r["deleted_edge_moves"] for r in records),
        "deleted_edge_trajectories": sum(r["deleted_edge_moves"] > 0 for r in records),
        "unreachable_goal": sum(not r["goal_reachable"] for r in records),
    }
    if any("deletions" in r for r in records):
        summary["groups"] = _groups(records)
    return summary
