"""CVDN's Navigation from Dialog History (NDH): which path of an entry is cut, and Goal Progress.

An NDH entry (CVDN's ``tasks/NDH/data/{split}.json``) has no ``path``: it has ``inst_idx`` (its
id), ``scan``, ``start_pano``, ``dialog_history``, ``end_panos`` (the goal region),
``planner_path`` (the first shortest-path steps toward the region) and ``player_path`` (the
human's walk). CVDN's code picks the supervision path with ``--path_type``
(:data:`PATH_FIELDS`); ``trusted_path`` is no field of the file but a choice between the two
(:func:`trusted_field`).

PP-NDH cuts the chosen path as PP-R2R cuts ``path``. An episode replaces the cut field ``F``
(``planner_path`` or ``player_path``; for ``trusted_path`` the one it resolves to) with the
perturbation-aware path and keeps, as R2R's episodes do, ``original_F`` (the input's path),
``original_inst_idx``, ``distance`` and ``original_distance`` (the lengths of the new and of
the cut path) and ``perturbation``. :func:`cut_field` reads ``F`` back from an episode, and
:func:`as_r2r` gives any NDH entry the R2R shape (``path``, ``path_id``, ``heading``...) that
the R2R code paths of validate, stats, render and eval read.

Goal Progress (CVDN's evaluator, ``dist_to_end_reduction``) is
``min_e d(start, e) - min_e d(final, e)`` over ``e`` in ``end_panos``, in metres, higher is
better: :func:`goal_progress`. :class:`NDHScorer` adds it, and HAMT's success in the goal region,
to the records of :class:`~pp_r2r.core.scoring.Scorer`.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from pp_r2r.core.scoring import Scorer, _mean

__all__ = [
    "PATH_FIELDS",
    "DEFAULT_PATH_FIELD",
    "ID_FIELD",
    "NDH_METRICS",
    "is_ndh",
    "trusted_field",
    "resolve_field",
    "path_field_of",
    "NDH_ADDED",
    "cut_field",
    "as_r2r",
    "goal_progress",
    "NDHScorer",
    "ndh_means",
]

PATH_FIELDS = ("planner_path", "player_path", "trusted_path")
"""The paths ``--path-field`` may cut: CVDN's ``--path_type`` choices."""
DEFAULT_PATH_FIELD = "planner_path"
ID_FIELD = "inst_idx"
NDH_METRICS = ("GP", "SR_region", "OSR_region", "SPL_region")
"""What an NDH summary adds: Goal Progress (m, CVDN), and success in the goal region (%, HAMT's
CVDN code: the final / any viewpoint in ``end_panos``, SPL against ``min_e d(start, e)``)."""
NDH_ADDED = ("original_planner_path", "original_player_path")
"""Fields a PP-NDH build adds besides :data:`pp_r2r.core.entry.ADDED_FIELDS`' (an input NDH entry
that has one is rejected)."""
_RECORD = {"GP": "goal_progress", "SR_region": "region_success",
           "OSR_region": "region_oracle_success", "SPL_region": "region_spl"}


def is_ndh(entry: object) -> bool:
    """Whether ``entry`` is an NDH entry: no ``path``, an ``inst_idx`` and NDH's fields.

    >>> is_ndh({"inst_idx": 3, "planner_path": ["a"], "end_panos": ["a"]}), is_ndh({"path": []})
    (True, False)
    """
    return (isinstance(entry, dict) and "path" not in entry and ID_FIELD in entry
            and any(k in entry for k in ("planner_path", "player_path", "end_panos")))


def trusted_field(entry: Mapping) -> str:
    """CVDN's ``trusted_path``: ``player_path`` if it reaches ``planner_path[-1]`` after its
    start, else ``planner_path``.

    >>> trusted_field({"planner_path": ["a", "b"], "player_path": ["a", "c", "b"]})
    'player_path'
    >>> trusted_field({"planner_path": ["a"], "player_path": ["a", "c"]})
    'planner_path'
    """
    goal = entry["planner_path"][-1]
    return "player_path" if goal in entry["player_path"][1:] else "planner_path"


def cut_field(entry: Mapping) -> str | None:
    """The field that holds a PP-NDH episode's perturbation-aware path (the one kept beside it
    as ``original_<field>``), ``None`` for an entry that is no PP-NDH episode.

    >>> cut_field({"player_path": ["a"], "original_player_path": ["a"]}), cut_field({})
    ('player_path', None)
    """
    for f in PATH_FIELDS[:2]:
        if f"original_{f}" in entry:
            return f
    return None


def resolve_field(entry: Mapping, path_field: str) -> str:
    """The field of ``entry`` whose path ``path_field`` stands for: the cut field of a PP-NDH
    episode, else ``path_field`` itself, or for ``trusted_path`` :func:`trusted_field`."""
    cut = cut_field(entry)
    if cut is not None:
        return cut
    if path_field == "trusted_path":
        return trusted_field(entry)
    return path_field


def path_field_of(entry: Mapping, path_field: str) -> str:
    """The field a build cuts: ``path`` for R2R (``path_field == "path"``), else
    :func:`resolve_field`."""
    return "path" if path_field == "path" else resolve_field(entry, path_field)


def as_r2r(entry: Mapping, path_field: str = DEFAULT_PATH_FIELD) -> dict:
    """An NDH entry in the shape of an R2R (or PP-R2R) entry, for code that reads R2R's:
    ``path`` (the resolved field's path, see :func:`resolve_field`), ``path_id`` (the
    ``inst_idx``), ``heading`` (``start_pano.heading``), and for a PP-NDH episode
    ``original_path`` and ``original_path_id``. Every other field is kept.

    >>> e = {"inst_idx": 1000000000007002, "scan": "s", "start_pano": {"heading": 1.5},
    ...      "planner_path": ["a", "x", "b"], "original_planner_path": ["a", "b"],
    ...      "original_inst_idx": 7}
    >>> v = as_r2r(e, "trusted_path")
    >>> v["path"], v["original_path"], v["path_id"], v["original_path_id"], v["heading"]
    (['a', 'x', 'b'], ['a', 'b'], 1000000000007002, 7, 1.5)
    """
    out = dict(entry)
    field = resolve_field(entry, path_field)
    out["path"] = entry[field]
    out["path_id"] = entry.get(ID_FIELD)
    start = entry.get("start_pano")
    if isinstance(start, Mapping) and "heading" in start and "heading" not in entry:
        out["heading"] = start["heading"]
    if f"original_{field}" in entry:
        out["original_path"] = entry[f"original_{field}"]
        out["original_path_id"] = entry.get(f"original_{ID_FIELD}")
    return out


def goal_progress(to_region_from_start: float, to_region_from_final: float) -> float:
    """CVDN's Goal Progress: how much nearer the goal region the agent ends than it began.

    >>> goal_progress(7.5, 2.0), goal_progress(3.0, 4.0)
    (5.5, -1.0)
    """
    return to_region_from_start - to_region_from_final


class NDHScorer(Scorer):
    """:class:`~pp_r2r.core.scoring.Scorer` for an NDH episode whose reference is the chosen
    path, adding Goal Progress and HAMT's success in the goal region to every record.

    Every distance is on the episode's scoring graph (the scan's without the deleted edges, or
    the whole scan's with ``graph="full"``), as the other metrics are. A region viewpoint that
    the graph cannot reach from a viewpoint is, as the goal is in
    :mod:`pp_r2r.core.scoring`, that far in a straight line, so GP stays finite.

    Parameters
    ----------
    ep, cuts, invalid_moves
        As for :class:`~pp_r2r.core.scoring.Scorer`.
    end_panos : sequence of str
        The goal region (viewpoints that are not the scan's are left out).
    """

    def __init__(self, ep, end_panos: Sequence[str], cuts=None, invalid_moves: str = "refuse"):
        super().__init__(ep, cuts, invalid_moves)
        T = self.T
        self.region = sorted({T.index[e] for e in end_panos if e in T.index})
        if not self.region:
            raise ValueError(f"no viewpoint of end_panos is one of scan {ep.scan}")
        rows = np.stack([self.dist.row(e) for e in self.region])  # |E| x n
        eu = np.linalg.norm(T.positions[None, :, :] - T.positions[self.region][:, None, :],
                            axis=2)
        self.to_region = np.where(np.isfinite(rows), rows, eu).min(axis=0)  # n
        self.region_reachable = bool(np.isfinite(rows[:, self.start]).any())

    def _path_scores(self, P: list[int]) -> dict:
        out = super()._path_scores(P)
        start_d = float(self.to_region[self.start])
        region = set(self.region)
        succeeded = P[-1] in region
        out["goal_progress"] = goal_progress(start_d, float(self.to_region[P[-1]]))
        out["region_distance"] = start_d
        out["region_success"] = succeeded
        out["region_oracle_success"] = any(i in region for i in P)
        tl = out["trajectory_length"]
        out["region_spl"] = float(succeeded) * start_d / max(tl, start_d, 0.01)
        out["region_reachable"] = self.region_reachable
        return out


def ndh_means(records: Sequence[Mapping]) -> dict:
    """:data:`NDH_METRICS` over NDH records: GP's mean in metres, the rates in percent.

    >>> ndh_means([{"goal_progress": 4.0, "region_success": True,
    ...             "region_oracle_success": True, "region_spl": 0.5},
    ...            {"goal_progress": -1.0, "region_success": False,
    ...             "region_oracle_success": True, "region_spl": 0.0}])
    {'GP': 1.5, 'SR_region': 50.0, 'OSR_region': 100.0, 'SPL_region': 25.0}
    """
    out = {"GP": _mean(r["goal_progress"] for r in records)}
    for key in NDH_METRICS[1:]:
        out[key] = 100.0 * _mean(float(r[_RECORD[key]]) for r in records)
    if not all(map(math.isfinite, out.values())):  # pragma: no cover - finite by construction
        raise ValueError("an NDH mean is not finite")
    return out
