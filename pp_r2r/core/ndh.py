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
better: :func:`goal_progress`. :class:`pp_r2r.core.ndh_scoring.NDHScorer` adds it, and HAMT's success
in the goal region, to the records of :class:`~pp_r2r.core.scoring.Scorer` (a module of its own,
so that reading NDH entries needs neither numpy nor networkx).
"""

from typing import Mapping, Optional

__all__ = [
    "PATH_FIELDS",
    "DEFAULT_PATH_FIELD",
    "ID_FIELD",
    "is_ndh",
    "trusted_field",
    "resolve_field",
    "path_field_of",
    "NDH_ADDED",
    "cut_field",
    "as_r2r",
    "goal_progress",
]

PATH_FIELDS = ("planner_path", "player_path", "trusted_path")
"""The paths ``--path-field`` may cut: CVDN's ``--path_type`` choices."""
DEFAULT_PATH_FIELD = "planner_path"
ID_FIELD = "inst_idx"
NDH_ADDED = ("original_planner_path", "original_player_path")
"""Fields a PP-NDH build adds besides :data:`pp_r2r.core.entry.ADDED_FIELDS`' (an input NDH entry
that has one is rejected)."""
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


def cut_field(entry: Mapping) -> Optional[str]:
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
