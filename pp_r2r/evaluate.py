"""Score R2R-format predictions on an R2R or PP-R2R split (``pp-r2r eval``).

Inputs
------
* A **split**: a dataset directory and a split name (the manifest's ``splits[].name`` gives the
  file), or a split file directly (a JSON array, JSON Lines or gzipped; see
  :func:`pp_r2r.io.jsonio.read_entries`). An entry with a ``perturbation`` is a **per-based**
  episode (PP-R2R); one without is **per-free** (plain R2R). Each entry has one instruction id
  ``f"{path_id}_{k}"`` per instruction ``k``, as the R2R and EnvDrop loaders build them.
* **Predictions** in the R2R submission format:
  ``[{"instr_id": "<path_id>_<k>", "trajectory": [[viewpoint, heading, elevation], ...]}]``,
  one per instruction id, each trajectory starting at the episode's start. Or a baseline:
  ``oracle`` walks the reference path, ``stop`` stays at the start.

Scoring
-------
Every metric is defined in :mod:`pp_r2r.core.metrics`. Distances are shortest-path lengths on the
episode's graph (see :mod:`pp_r2r.core.navigation`): the scan's graph for a per-free episode, the scan's
graph without the deleted edge for a per-based one (without *every* deleted edge,
``perturbation.deleted_edges``, for an entry of a build with ``--deletions K``, whatever its
ground-truth policy); with ``graph="full"`` per-based episodes are scored on the scan's whole
graph, which is what evaluators that know nothing of deleted edges compute on PP-R2R files.
The reference path ``R`` is the entry's ``path`` (the perturbation-aware path of a PP-R2R
entry); ``SPL``'s reference length is the shortest start-goal distance in the scoring graph,
``SPL_gt``'s the length of ``R``.

Pinned choices
--------------
* **Agent path.** ``P`` is the trajectory's viewpoints with consecutive repeats merged (turning
  in place is not moving); TL, nDTW and CLS are computed on it.
* **Invalid moves.** A step to a viewpoint that is neither the current one nor a navigable
  neighbour in the scoring graph is an *invalid move*, reason ``deleted_edge`` (a move along
  any of the episode's deleted edges) or ``not_neighbour``. It is scored as the Matterport3D
  evaluator scores any step, as a jump charged its shortest-path distance, and counted per
  episode and in the summary. Under ``graph="full"`` a move along a deleted edge is valid, and
  is still counted as a ``deleted_edge_move``.
* **Several deletions.** Where the split holds entries of the plural form (``--deletions K``,
  ``K >= 2``) their per-episode records carry ``deletions`` (``K``) and ``detours`` (the
  number of detours of the ground truth: fewer than ``K`` where a detour passes beyond a later
  deleted step, one for ``replan``), and the summary gains ``groups``: the per-based records
  split by ``(K, detours)``, each with its count, metrics, invalid and deleted-edge moves (one
  more table row each). Splits of one-deletion entries are reported exactly as before.
* **Unreachable viewpoints.** Where the scoring graph has no path between two viewpoints (only
  after an invalid move: to an isolated viewpoint, or across a deleted bridge) the distance is
  the straight-line distance between their positions, so that no output is ever infinite or NaN;
  a viewpoint from which the goal cannot be reached never counts as within 3 m of it (SR, OSR
  and SDTW), and is not a candidate for the oracle error.
* **Rates** in the summary (SR, OSR, SPL, SPL_gt, nDTW, SDTW, CLS) are percentages, means over
  instructions; TL and NE are means in metres. The per-episode records keep fractions.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence


from pp_r2r.core import metrics
from pp_r2r.core.navigation import NavEpisode, ScanTables
from pp_r2r.core.scoring import Scorer
from pp_r2r.errors import AnnotationError, EvalError, InputError
from pp_r2r.io.annotations import describe_entry
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.dataset import Split, check_connectivity, default_connectivity, load_split
from pp_r2r.io.jsonio import dumps_data, dumps_meta, read_entries, write_atomic

__all__ = [
    "METRICS",
    "UNITS",
    "BASELINES",
    "GRAPHS",
    "PER_FREE",
    "PER_BASED",
    "EvalResult",
    "evaluate",
    "render_table",
]

METRICS = ("TL", "NE", "SR", "OSR", "SPL", "SPL_gt", "nDTW", "SDTW", "CLS")
"""Summary metrics, in reporting order."""
UNITS = {m: ("m" if m in ("TL", "NE") else "%") for m in METRICS}
BASELINES = ("oracle", "stop")
GRAPHS = ("episode", "full")
PER_FREE = "per-free"
PER_BASED = "per-based"

_PER_EPISODE_RATES = {
    "SR": "success",
    "OSR": "oracle_success",
    "SPL": "spl",
    "SPL_gt": "spl_gt",
    "nDTW": "ndtw",
    "SDTW": "sdtw",
    "CLS": "cls",
}


@dataclass
class EvalResult:
    """The summary (see :func:`evaluate`) and one record per scored instruction."""

    summary: dict
    episodes: list[dict] = field(default_factory=list)
    per_episode: Path | None = None

    @property
    def num_invalid_moves(self) -> int:
        return self.summary["invalid_moves"]["total"]


_Deleted = tuple[tuple[tuple[str, str], str], ...]
"""``((edge, field name), ...)``: an entry's deleted edges and the fields that hold them."""


@dataclass
class _Episode:
    index: int
    entry: dict
    where: str
    instr_ids: list[str]
    setting: str
    deleted: _Deleted = ()
    """The deleted edges, as :func:`_deleted_edges` reads them."""
    detours: int | None = None
    """The number of detours of a plural-form ``perturbation``; ``None`` otherwise."""

    @property
    def group(self) -> tuple[int, int] | None:
        """``(K, detours)`` of a plural-form (``--deletions K``) entry, else ``None``."""
        return None if self.detours is None else (len(self.deleted), self.detours)


def _episodes(split: Split) -> list[_Episode]:
    file = str(split.path)
    out = []
    seen: dict[int, int] = {}
    for i, entry in enumerate(split.entries):
        where = describe_entry(file, i, entry)
        if not isinstance(entry, dict):
            raise AnnotationError(f"{where}: expected an object, got {type(entry).__name__}")
        if not isinstance(entry.get("scan"), str):
            raise AnnotationError(f"{where}: field 'scan' is missing or not a string")
        path = entry.get("path")
        if not isinstance(path, list) or not path or not all(isinstance(v, str) for v in path):
            raise AnnotationError(
                f"{where}: field 'path' is missing or not a non-empty list of viewpoint ids"
            )
        pid = entry.get("path_id")
        if not isinstance(pid, int) or isinstance(pid, bool):
            raise AnnotationError(f"{where}: field 'path_id' is missing or not an integer")
        if pid in seen:
            raise AnnotationError(
                f"{where}: field 'path_id' repeats the path_id of entry {seen[pid]}"
            )
        seen[pid] = i
        instructions = entry.get("instructions")
        if not isinstance(instructions, list):
            raise AnnotationError(f"{where}: field 'instructions' is missing or not a list")
        heading = entry.get("heading", 0.0)
        if not _is_number(heading):
            raise AnnotationError(f"{where}: field 'heading' is not a finite number")
        setting, edges, detours = PER_FREE, (), None
        if "perturbation" in entry:
            edges, detours = _deleted_edges(entry["perturbation"], where)
            setting = PER_BASED
        ids = [f"{pid}_{k}" for k in range(len(instructions))]
        out.append(_Episode(i, entry, where, ids, setting, edges, detours))
    return out


def _is_pair(edge) -> bool:
    return isinstance(edge, list) and len(edge) == 2 and all(isinstance(v, str) for v in edge)


def _deleted_edges(p, where: str) -> tuple[_Deleted, int | None]:
    """``(((edge, field name), ...), number of detours)`` of a ``perturbation`` field.

    The singular form (one deletion) has one edge, ``perturbation.deleted_edge``, and
    ``None`` for the detours (its records and summary stay as they were before ``K``); the
    plural form (``steps``, ``deleted_edges``, ``detours``) one per
    ``perturbation.deleted_edges[k]``.
    """
    if not (isinstance(p, dict) and ("steps" in p or "deleted_edges" in p)):
        edge = p.get("deleted_edge") if isinstance(p, dict) else None
        if not _is_pair(edge):
            raise AnnotationError(
                f"{where}: field 'perturbation.deleted_edge' is missing or not a pair of "
                "viewpoint ids"
            )
        return (((edge[0], edge[1]), "perturbation.deleted_edge"),), None
    edges = p.get("deleted_edges")
    if not isinstance(edges, list) or not edges:
        raise AnnotationError(
            f"{where}: field 'perturbation.deleted_edges' is missing or not a non-empty list of "
            "pairs of viewpoint ids"
        )
    out: list[tuple[tuple[str, str], str]] = []
    seen: dict[frozenset, str] = {}
    for k, edge in enumerate(edges):
        name = f"perturbation.deleted_edges[{k}]"
        if not _is_pair(edge):
            raise AnnotationError(f"{where}: field '{name}' is not a pair of viewpoint ids")
        key = frozenset(edge)
        if key in seen:
            raise AnnotationError(
                f"{where}: field '{name}': ({edge[0]}, {edge[1]}) repeats {seen[key]}"
            )
        seen[key] = name
        out.append(((edge[0], edge[1]), name))
    detours = p.get("detours")
    if not isinstance(detours, list):
        raise AnnotationError(f"{where}: field 'perturbation.detours' is missing or not a list")
    return tuple(out), len(detours)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _trajectories(
    predictions: list, source: str, known: dict[str, _Episode], split: Split
) -> dict[str, tuple[int, list]]:
    """``instr_id -> (entry index in the predictions, trajectory)``, checked for structure."""
    found: dict[str, tuple[int, list]] = {}
    for i, item in enumerate(predictions):
        if not isinstance(item, dict):
            raise EvalError(
                f"{source}: entry {i}: expected an object with 'instr_id' and 'trajectory'"
            )
        iid = item.get("instr_id")
        if not isinstance(iid, str):
            raise EvalError(f"{source}: entry {i}: field 'instr_id' is missing or not a string")
        where = f"{source}: entry {i} (instr_id {iid})"
        if iid not in known:
            raise EvalError(
                f"{where}: not an instruction of split {split.name} ({split.path}) - ids are "
                "'<path_id>_<k>' for each instruction k of an entry"
            )
        if iid in found:
            raise EvalError(f"{where}: instr_id repeats entry {found[iid][0]}")
        traj = item.get("trajectory")
        if not isinstance(traj, list) or not traj:
            raise EvalError(f"{where}: field 'trajectory' is missing or not a non-empty list")
        for k, step in enumerate(traj):
            if not (
                isinstance(step, (list, tuple))
                and 1 <= len(step) <= 3
                and isinstance(step[0], str)
                and all(_is_number(x) for x in step[1:])
            ):
                raise EvalError(
                    f"{where}: field 'trajectory[{k}]' is {_short(step)}, expected "
                    "[viewpoint, heading, elevation] (a viewpoint id and finite numbers)"
                )
        found[iid] = (i, traj)
    missing = [iid for iid in known if iid not in found]
    if missing:
        shown = ", ".join(missing[:5]) + (", ..." if len(missing) > 5 else "")
        raise EvalError(
            f"{source}: {len(missing)} of {len(known)} instructions of split {split.name} have "
            f"no prediction: {shown}"
        )
    return found


def _short(x) -> str:
    text = repr(x)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_viewpoints(T: ScanTables, e: _Episode) -> None:
    for k, v in enumerate(e.entry["path"]):
        if v not in T.index:
            what = "an excluded" if v in T.G.graph.get("excluded", ()) else "not a"
            raise AnnotationError(
                f"{e.where}: field 'path[{k}]': {v} is {what} viewpoint of scan {T.scan}"
            )


def _check_walk(ep: NavEpisode, e: _Episode) -> None:
    for k, (a, b) in enumerate(zip(ep.reference, ep.reference[1:])):
        if not ep.is_navigable(a, b):
            why = ""
            for edge, name in e.deleted:
                if {a, b} == set(edge):
                    why = (" (it is the deleted edge)" if e.detours is None
                           else f" (it is the deleted edge {name})")
            raise AnnotationError(
                f"{e.where}: field 'path[{k + 1}]': {b} is not a navigable neighbour of "
                f"path[{k}] {a} in the episode's graph of scan {ep.scan}{why}"
            )


def _check_deleted_edges(T: ScanTables, e: _Episode) -> None:
    for edge, name in e.deleted:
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


def evaluate(
    dataset: str | os.PathLike,
    split: str | None = None,
    results: str | os.PathLike | Sequence | None = None,
    *,
    connectivity: str | os.PathLike | None = None,
    graph: str = "episode",
    baseline: str | None = None,
    per_episode: str | os.PathLike | None = None,
) -> EvalResult:
    """Score predictions (or a baseline) on a split.

    Parameters
    ----------
    dataset, split
        The split to score (see :func:`load_split`).
    results : path or list, optional
        Predictions in the R2R submission format: a file, or the loaded list.
    connectivity : path, optional
        The connectivity folder; default :func:`default_connectivity`.
    graph : {"episode", "full"}
        Score per-based episodes on their perturbed graph (default) or on the scan's graph.
    baseline : {"oracle", "stop"}, optional
        Score a baseline instead of ``results``.
    per_episode : path, optional
        Write one record per instruction there (a JSON array, or JSON Lines for ``.jsonl``),
        atomically, once everything is scored.

    Returns
    -------
    EvalResult
        ``summary`` holds ``metrics`` (:data:`METRICS`, in :data:`UNITS`), the counts
        (``num_episodes`` instructions, ``num_paths`` entries, per setting), ``invalid_moves``
        (``total``, ``episodes``, and per reason), ``deleted_edge_moves``, ``unreachable_goal``
        and what was scored; ``groups`` where entries have several deleted edges (see the
        module's Pinned choices).

    Raises
    ------
    InputError, AnnotationError, ConnectivityError
        A missing or malformed split, dataset entry or connectivity file.
    EvalError
        A missing, unknown or repeated ``instr_id``, or a malformed trajectory.
    OutputError
        ``per_episode`` cannot be written.

    Nothing is written unless everything could be scored.
    """
    if graph not in GRAPHS:
        raise ValueError(f"graph must be one of {GRAPHS}, not {graph!r}")
    if (results is None) == (baseline is None):
        raise ValueError("give either results or a baseline")
    if baseline is not None and baseline not in BASELINES:
        raise ValueError(f"baseline must be one of {BASELINES}, not {baseline!r}")
    sp = load_split(dataset, split)
    episodes = _episodes(sp)
    known = {iid: ep for ep in episodes for iid in ep.instr_ids}
    if not known:
        raise EvalError(f"{sp.path}: split {sp.name} has no instructions to score")
    if results is not None:
        if isinstance(results, (str, os.PathLike)):
            source, predictions = str(results), read_entries(results)
        else:
            source, predictions = "<predictions>", list(results)
        found = _trajectories(predictions, source, known, sp)
    else:
        source, found = None, {}
    if connectivity is None:
        connectivity = default_connectivity(dataset)
        if connectivity is None:
            raise InputError(
                f"{sp.path}: cannot locate the connectivity graphs - pass --connectivity"
            )
    store = ConnectivityStore(connectivity)
    tables = {s: ScanTables(store.graph(s)) for s in sorted({e.entry["scan"] for e in episodes})}
    check_connectivity(sp, store)

    records: list[dict] = []
    for e in episodes:
        T = tables[e.entry["scan"]]
        _check_viewpoints(T, e)
        _check_deleted_edges(T, e)
        nav = NavEpisode(T, e.entry, graph)
        _check_walk(nav, e)
        scorer = Scorer(nav)
        for iid in e.instr_ids:
            if baseline == "oracle":
                traj, where = nav.trajectory(nav.reference), f"oracle ({iid})"
            elif baseline == "stop":
                traj, where = [[nav.start, nav.heading, 0.0]], f"stop ({iid})"
            else:
                i, traj = found[iid]
                where = f"{source}: entry {i} (instr_id {iid})"
            rec = {"instr_id": iid, "path_id": e.entry["path_id"], "scan": nav.scan,
                   "setting": e.setting}
            if e.group is not None:
                rec["deletions"], rec["detours"] = e.group
            rec.update(scorer.score(traj, where))
            records.append(rec)

    summary = _summary(records, sp, dataset, source, baseline, graph, len(episodes))
    if any(e.group is not None for e in episodes):
        summary["groups"] = _groups(records)
    written = None
    if per_episode is not None:
        written = Path(per_episode)
        if written.name.removesuffix(".gz").endswith(".jsonl"):
            data = b"".join(dumps_data(_sorted(r)) for r in records)
        else:
            data = dumps_meta(records)
        write_atomic(written, data)
    return EvalResult(summary, records, written)


def _sorted(record: dict) -> dict:
    return {k: record[k] for k in sorted(record)}


def _mean(values) -> float:
    values = list(values)
    return math.fsum(values) / len(values)


def _metrics(records) -> dict:
    m = {
        "TL": _mean(r["trajectory_length"] for r in records),
        "NE": _mean(r["nav_error"] for r in records),
    }
    for key, field_ in _PER_EPISODE_RATES.items():
        m[key] = 100.0 * _mean(float(r[field_]) for r in records)
    return {k: m[k] for k in METRICS}


def _groups(records) -> list[dict]:
    """The per-based records split by ``(K, detours)``: one summary per group, in order.

    A singular-form (one-deletion) entry is in the group ``K = 1``, one detour.
    """
    by: dict[tuple[int, int], list[dict]] = {}
    for r in records:
        if r["setting"] == PER_BASED:
            by.setdefault((r.get("deletions", 1), r.get("detours", 1)), []).append(r)
    return [
        {
            "deletions": k,
            "detours": d,
            "num_episodes": len(rs),
            "metrics": _metrics(rs),
            "invalid_moves": sum(r["num_invalid_moves"] for r in rs),
            "deleted_edge_moves": sum(r["deleted_edge_moves"] for r in rs),
        }
        for (k, d), rs in sorted(by.items())
    ]


def _summary(records, sp: Split, dataset, source, baseline, graph, num_paths) -> dict:
    n = len(records)
    metrics_ = _metrics(records)
    settings = {r["setting"] for r in records}
    reasons = {"deleted_edge": 0, "not_neighbour": 0}
    for r in records:
        for mv in r["invalid_moves"]:
            reasons[mv["reason"]] += 1
    summary = {
        "split": sp.name,
        "file": str(sp.path),
        "dataset": str(dataset),
        "results": source,
        "baseline": baseline,
        "graph": graph,
        "setting": settings.pop() if len(settings) == 1 else "mixed",
        "num_episodes": n,
        "num_paths": num_paths,
        "num_per_free": sum(r["setting"] == PER_FREE for r in records),
        "num_per_based": sum(r["setting"] == PER_BASED for r in records),
        "metrics": metrics_,
        "units": dict(UNITS),
        "success_distance": metrics.SUCCESS_DISTANCE,
        "invalid_moves": {
            "total": sum(r["num_invalid_moves"] for r in records),
            "episodes": sum(r["num_invalid_moves"] > 0 for r in records),
            **reasons,
        },
        "deleted_edge_moves": sum(r["deleted_edge_moves"] for r in records),
        "unreachable_goal": sum(not r["goal_reachable"] for r in records),
    }
    return summary


def render_table(summary: dict) -> str:
    """The summary as a Markdown table (TL, NE in metres; rates in percent): one row, and one
    more per group of ``summary["groups"]`` where there are several deletions (``K >= 2``).

    >>> s = {"split": "val_seen", "setting": "per-based", "graph": "episode", "num_episodes": 3,
    ...      "metrics": dict.fromkeys(METRICS, 100.0) | {"TL": 9.5, "NE": 0.0},
    ...      "invalid_moves": {"total": 0}}
    >>> print(render_table(s))
    | split | setting | graph | episodes | TL | NE | SR | OSR | SPL | SPL_gt | nDTW | SDTW | CLS | invalid moves |
    | --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |
    | val_seen | per-based | episode | 3 | 9.50 | 0.00 | 100.00 | 100.00 | 100.00 | 100.00 | 100.00 | 100.00 | 100.00 | 0 |
    >>> s["groups"] = [{"deletions": 2, "detours": 1, "num_episodes": 3, "invalid_moves": 0,
    ...                 "metrics": s["metrics"]}]
    >>> print(render_table(s).splitlines()[-1])
    | val_seen | per-based, K 2, 1 detour | episode | 3 | 9.50 | 0.00 | 100.00 | 100.00 | 100.00 | 100.00 | 100.00 | 100.00 | 100.00 | 0 |
    """
    head = ["split", "setting", "graph", "episodes", *METRICS, "invalid moves"]

    def row(setting: str, n: int, m: dict, invalid: int) -> list[str]:
        return [summary["split"], setting, summary["graph"], str(n),
                *(f"{m[k]:.2f}" for k in METRICS), str(invalid)]

    rows = [row(summary["setting"], summary["num_episodes"], summary["metrics"],
                summary["invalid_moves"]["total"])]
    for g in summary.get("groups", ()):
        plural = "" if g["detours"] == 1 else "s"
        rows.append(row(f"per-based, K {g['deletions']}, {g['detours']} detour{plural}",
                        g["num_episodes"], g["metrics"], g["invalid_moves"]))
    align = ["---"] * 3 + ["---:"] * (len(head) - 3)
    return "\n".join("| " + " | ".join(r) + " |" for r in (head, align, *rows))
