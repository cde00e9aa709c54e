"""A PP-R2R entry: its deleted edges and detours, read in one shape whatever the number of
deletions ``K`` (:func:`cuts_of`), and written by :func:`episode_entry`.

A build with ``--deletions 1`` (the paper's PP-R2R, the default) writes the singular
``perturbation`` of Section C.2::

    {"step": t, "deleted_edge": [u, v], "rejoin_index": m, "rejoin_node": p[m],
     "detour": [...], "detour_length": L, "nearest_alternative": a, "radius": r,
     "policy": "rejoin"}

A build with ``--deletions K`` for ``K >= 2`` writes the plural form: every deleted step, its
edge and its nearest alternative, and the detours the ground truth takes, in path order::

    {"steps": [t_1, ..., t_K], "deleted_edges": [[u_1, v_1], ...],
     "nearest_alternatives": [a_1, ...],
     "detours": [{"step": s, "rejoin_index": m, "rejoin_node": p[m], "path": [...],
                  "length": L}, ...],
     "radius": r, "policy": "rejoin"}

A detour starts at the near end ``p[s]`` of a deleted step ``s`` and ends at ``p[m]``; the
perturbation-aware path is the original path with each detour spliced in (a detour may start
at the previous one's rejoin node, ``s_2 = m_1``)::

    p[:s_1] + detour_1[:-1] + p[m_1 : s_2] + detour_2[:-1] + ... + p[m_last :]

which for one deletion is Eq. 2-3's ``p[:t] + detour + p[m + 1 :]``.

A ``rejoin`` detour may pass beyond a later deleted step, so there may be fewer detours than
deleted steps. :func:`cuts_of` reads either form into one
:class:`~pp_r2r.core.records.EntryPerturbation`, so that consumers
(validate, stats, eval, render, training) handle every ``K`` with one code path.
"""

from typing import List, Mapping, Optional, Sequence, Tuple, Union

from pp_r2r.core.ids import new_id
from pp_r2r.core.records import Detour, EntryPerturbation, MultiPerturbation, Perturbation

__all__ = ["ADDED_FIELDS", "INSTRUCTION_FIELDS", "cuts_of", "deleted_steps", "splice",
           "episode_entry", "instruction_count"]

ADDED_FIELDS = ("original_path_id", "original_path", "original_distance", "perturbation")
"""Fields a build adds to each entry (an input entry that already has one is rejected)."""
INSTRUCTION_FIELDS = ("instructions", "instruction", "dialog_history")
"""Where an entry holds what an agent is told: R2R's list ``instructions`` (REVERIE's too),
RxR's single ``instruction``, NDH's ``dialog_history`` (one instruction: the dialogue)."""


def instruction_count(entry: Mapping) -> int:
    """How many instructions ``entry`` holds (:data:`INSTRUCTION_FIELDS`): the length of a
    list ``instructions``, else 1 for a string ``instruction`` or a list ``dialog_history``,
    else 0. Evaluation scores one prediction per instruction, ``{path_id}_{k}``.

    >>> instruction_count({"instructions": ["a", "b", "c"]}), instruction_count({"instruction": "a"})
    (3, 1)
    >>> instruction_count({"dialog_history": [{"message": "where?"}]}), instruction_count({})
    (1, 0)
    """
    instructions = entry.get("instructions")
    if isinstance(instructions, list):
        return len(instructions)
    if isinstance(entry.get("instruction"), str) or isinstance(entry.get("dialog_history"), list):
        return 1
    return 0


def cuts_of(perturbation: Mapping) -> EntryPerturbation:
    """The :class:`~pp_r2r.core.records.EntryPerturbation` of an entry's ``perturbation``
    field (singular or plural form).

    Only reads: a malformed field raises ``KeyError`` / ``TypeError`` / ``ValueError`` (the
    schema check of ``pp-r2r validate`` says which part is wrong).

    >>> c = cuts_of({"step": 1, "deleted_edge": ["b", "c"], "rejoin_index": 2,
    ...              "rejoin_node": "c", "detour": ["b", "x", "c"], "detour_length": 2.0,
    ...              "radius": None, "nearest_alternative": 0.5})
    >>> c.k, c.deleted_edges, c.detours[0].path, c.policy, c.is_deleted("c", "b")
    (1, (('b', 'c'),), ('b', 'x', 'c'), 'rejoin', True)
    >>> c = cuts_of({"steps": [0, 2], "deleted_edges": [["a", "b"], ["c", "d"]],
    ...              "nearest_alternatives": [1.0, None], "radius": 2.0, "policy": "replan",
    ...              "detours": [{"step": 0, "rejoin_index": 3, "rejoin_node": "d",
    ...                           "path": ["a", "y", "d"], "length": 2.5}]})
    >>> c.k, c.steps, len(c.detours), c.detours[0].rejoin_node
    (2, (0, 2), 1, 'd')
    """
    policy = perturbation.get("policy", "rejoin")
    if "steps" in perturbation:
        return EntryPerturbation(
            deleted_steps(perturbation),
            tuple((u, v) for u, v in perturbation["deleted_edges"]),
            tuple(perturbation["nearest_alternatives"]),
            tuple(Detour(d["step"], d["rejoin_index"], d["rejoin_node"], tuple(d["path"]),
                         d["length"]) for d in perturbation["detours"]),
            perturbation["radius"],
            policy,
        )
    u, v = perturbation["deleted_edge"]
    return EntryPerturbation(
        (perturbation["step"],),
        ((u, v),),
        (perturbation.get("nearest_alternative"),),
        (Detour(perturbation["step"], perturbation["rejoin_index"], perturbation["rejoin_node"],
                tuple(perturbation["detour"]), perturbation["detour_length"]),),
        perturbation.get("radius"),
        policy,
    )


def deleted_steps(perturbation: Mapping) -> Tuple[int, ...]:
    """The deleted steps of an entry's ``perturbation`` (singular or plural form): the
    ``steps`` of :func:`cuts_of`, read alone.

    >>> deleted_steps({"step": 3, "deleted_edge": ["a", "b"]}), deleted_steps({"steps": [0, 2]})
    ((3,), (0, 2))
    """
    return tuple(perturbation["steps"]) if "steps" in perturbation else (perturbation["step"],)


def splice(original: Sequence[str], detours: Sequence[Detour]) -> List[str]:
    """The original path with each detour spliced in (see the module's docstring).

    ``detours`` are in path order and do not overlap: each starts at or after the previous
    one's rejoin index.

    >>> splice("abcde", [Detour(0, 1, "b", ("a", "x", "b"), 2.0),
    ...                  Detour(2, 4, "e", ("c", "y", "e"), 2.0)])
    ['a', 'x', 'b', 'c', 'y', 'e']
    """
    out: List[str] = []
    pos = 0
    for d in detours:
        if d.step < pos:
            raise ValueError(f"detour at step {d.step} starts before index {pos}")
        out.extend(original[pos:d.step])
        out.extend(d.path[:-1])
        pos = d.rejoin_index
    out.extend(original[pos:])
    return out


def episode_entry(entry: dict, id_field: str, t: Union[int, Tuple[int, ...]],
                  p: Union[Perturbation, MultiPerturbation], original_length: float,
                  r: Optional[float], policy: str = "rejoin", path_field: str = "path") -> dict:
    """The PP-R2R entry for deleting step ``t`` of ``entry``, as a split file holds it.

    ``p`` is the step's :class:`~pp_r2r.core.records.Perturbation` (``perturbation`` in the
    singular form of :mod:`pp_r2r.core.entry`), or for several deleted steps ``t`` (a tuple) their
    :class:`~pp_r2r.core.records.MultiPerturbation` (the plural form). ``original_length`` is the
    input path's length (for ``original_distance`` when the input has no ``distance``), ``r``
    the scan's radius and ``policy`` the ground-truth policy. The training pool builds its
    entries with it too, so that a pool item is exactly the benchmark's entry.

    ``path_field`` is the field that holds the path that was cut: ``path`` (R2R), or an NDH
    entry's ``planner_path`` / ``player_path`` (see :mod:`pp_r2r.core.ndh`), which is then
    replaced and kept as ``original_<path_field>``; an NDH entry has no ``path_id``, so it gets
    no ``original_path_id``.
    """
    out = dict(entry)
    out[id_field] = new_id(entry[id_field], t)
    if id_field != "path_id" and isinstance(entry.get("path_id"), (int, str)):
        # the path changed, so the id of the path changes with it
        out["path_id"] = new_id(entry["path_id"], t)
    out[path_field] = list(p.path)
    out["distance"] = p.length
    if id_field != "path_id":
        out[f"original_{id_field}"] = entry[id_field]
    if path_field == "path":
        out["original_path_id"] = entry.get("path_id")
    out[f"original_{path_field}"] = entry[path_field]
    out["original_distance"] = entry.get("distance", original_length)
    if isinstance(p, MultiPerturbation):
        out["perturbation"] = {
            "steps": list(p.steps),
            "deleted_edges": [list(e) for e in p.deleted_edges],
            "nearest_alternatives": list(p.nearest_alternatives),
            "detours": [{"step": d.step, "rejoin_index": d.rejoin_index,
                         "rejoin_node": d.rejoin_node, "path": list(d.path),
                         "length": d.length} for d in p.detours],
            "radius": r,
            "policy": policy,
        }
        return out
    out["perturbation"] = {
        "step": p.step,
        "deleted_edge": list(p.deleted_edge),
        "rejoin_index": p.rejoin_index,
        "rejoin_node": p.rejoin_node,
        "detour": list(p.detour),
        "detour_length": p.detour_length,
        "radius": r,
        "nearest_alternative": p.nearest_alternative,
        "policy": policy,
    }
    return out
