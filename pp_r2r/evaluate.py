"""Score R2R-format predictions on an R2R or PP-R2R split (``pp-r2r eval``).

This module reads and writes the files; the scoring itself is :mod:`pp_r2r.core.scoring`
(whose docstring pins every choice: agent path, invalid moves, several deletions, unreachable
viewpoints) on the environment of :mod:`pp_r2r.core.navigation`, with the metrics of
:mod:`pp_r2r.core.metrics`.

Inputs
------
* A **split**: a dataset directory and a split name (the manifest's ``splits[].name`` gives the
  file), or a split file directly (a JSON array, JSON Lines or gzipped), read through
  :mod:`pp_r2r.io.dataset`. An entry with a ``perturbation`` is a **per-based** episode
  (PP-R2R), checked against ``schemas/entry.schema.json``; one without is **per-free** (plain
  R2R), checked as ``build`` checks its input entries. Each entry has one instruction id
  ``f"{path_id}_{k}"`` per instruction ``k``, as the R2R and EnvDrop loaders build them.
* **Predictions** in the R2R submission format:
  ``[{"instr_id": "<path_id>_<k>", "trajectory": [[viewpoint, heading, elevation], ...]}]``,
  one per instruction id, each trajectory starting at the episode's start. Or a baseline:
  ``oracle`` walks the reference path, ``stop`` stays at the start.
* **NDH** (CVDN's entries, PP-NDH or not: see :mod:`pp_r2r.core.ndh`): one instruction per
  entry, named by its ``inst_idx``, as CVDN's predictions name it
  (``[{"inst_idx": 1000000108001, "trajectory": [...]}]``; an ``instr_id`` of ``"<inst_idx>"``
  is read too). The reference path is the chosen one (``path_field``); Goal Progress and the
  success in the goal region (``end_panos``) are added, on the same scoring graph.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterable, NamedTuple, Sequence

from pp_r2r.core.entry import INSTRUCTION_FIELDS, cuts_of, instruction_count
from pp_r2r.core.ids import instr_ids
from pp_r2r.core.navigation import ScanTables
from pp_r2r.core.ndh import DEFAULT_PATH_FIELD, ID_FIELD, PATH_FIELDS, as_r2r, cut_field, is_ndh
from pp_r2r.core.ndh_scoring import ndh_means
from pp_r2r.core.scoring import (
    INVALID_MOVES,
    METRICS,
    PER_BASED,
    PER_FREE,
    UNITS,
    summarize,
)
from pp_r2r.errors import AnnotationError, EvalError, InputError
from pp_r2r.io.annotations import is_path, check_entry, describe_entry
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.dataset import Dataset, open_source
from pp_r2r.io.files import LIMITS, read_user_content
from pp_r2r.io.jsonio import dumps_data, dumps_meta, parse_entries, read_entries, write_atomic
from pp_r2r.io.names import check_id, id_text, printable
from pp_r2r.io.schemas import first_problem, is_valid
from pp_r2r.results.episodes import Episode as _Episode
from pp_r2r.results.episodes import per_free, score_episodes
from pp_r2r.results.groups import BY, group_key, group_records
from pp_r2r.results.subsets import Subset, match_ids, read_ids
from pp_r2r.results.tables import graph_label, render_table

__all__ = [
    "METRICS",
    "UNITS",
    "BASELINES",
    "GRAPHS",
    "INVALID_MOVES",
    "PER_FREE",
    "PER_BASED",
    "EvalResult",
    "Run",
    "open_run",
    "score_run",
    "Scored",
    "check_options",
    "evaluate",
    "graph_label",
    "render_table",
]

BASELINES = ("oracle", "stop")
GRAPHS = ("episode", "full")


@dataclass
class EvalResult:
    """The summary (see :func:`evaluate`) and one record per scored instruction."""

    summary: dict
    episodes: list[dict] = field(default_factory=list)
    per_episode: Path | None = None

    @property
    def num_invalid_moves(self) -> int:
        return self.summary["invalid_moves"]["total"]


@dataclass(frozen=True)
class _Split:
    name: str
    path: Path
    entries: list
    dataset: Dataset | None


def _open_split(dataset, split: str | None, verify: bool) -> _Split:
    ds, splits = open_source(dataset, split, verify=verify)
    if Path(dataset).is_dir() and split is None:
        names = ", ".join(s.name for s in splits)
        raise InputError(f"{dataset}: name the split to score, one of: {names}")
    s = splits[0]
    return _Split(s.name, s.path, read_entries(s.path) if ds is None else ds.read_entries(s), ds)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check_entry(file: str, i: int, entry, path_field: str) -> str:
    """``where`` of a well-formed entry (see the module's Inputs), else an AnnotationError."""
    ndh = is_ndh(entry)  # NDH: an object with a scan, the chosen path and an inst_idx
    id_field = ID_FIELD if ndh else "path_id"  # R2R: a scan, a path and a path_id
    check_entry(file, i, entry, id_field, (cut_field(entry) or path_field) if ndh else "path")
    where = describe_entry(file, i, entry, id_field)
    if "perturbation" in entry and not is_valid("entry", entry):
        p = first_problem("entry", entry)
        raise AnnotationError(f"{where}: field '{p.path}': {_short(p.message, 200)}")
    if ndh:
        if not is_path(entry.get("end_panos")):
            raise AnnotationError(f"{where}: field 'end_panos' is missing or not a non-empty "
                                  "list (a test split cannot be scored)")
        return where
    if "instructions" in entry and not isinstance(entry["instructions"], list):
        raise AnnotationError(f"{where}: field 'instructions' is missing or not a list")
    if not any(field in entry for field in INSTRUCTION_FIELDS):
        raise AnnotationError(f"{where}: no instruction to score (no field 'instructions', "
                              "'instruction' or 'dialog_history')")
    if not _is_number(entry.get("heading", 0.0)):
        raise AnnotationError(f"{where}: field 'heading' is not a finite number")
    return where


def _episodes(split: _Split, path_field: str) -> list[_Episode]:
    file = str(split.path)
    out = []
    seen: dict = {}
    for i, entry in enumerate(split.entries):
        where = _check_entry(file, i, entry, path_field)
        ndh = is_ndh(entry)
        if ndh:  # scored as an R2R entry whose path is the chosen one (CVDN's ids: inst_idx)
            entry = as_r2r(entry, path_field)
        pid, name = entry["path_id"], ID_FIELD if ndh else "path_id"
        if pid in seen:
            raise AnnotationError(f"{where}: field '{name}' repeats the {name} of entry {seen[pid]}")
        seen[pid] = i
        cuts = cuts_of(entry["perturbation"]) if "perturbation" in entry else None
        ids = [str(pid)] if ndh else instr_ids(pid, instruction_count(entry))
        out.append(_Episode(i, entry, where, ids, cuts))
    return out


def _trajectories(
    predictions: list, source: str, known: dict[str, _Episode], split: _Split,
    outside: frozenset = frozenset(),
) -> dict[str, tuple[int, list]]:
    """``instr_id -> (entry index in the predictions, trajectory)``, checked for structure;
    the predictions of instructions ``outside`` the ``--ids`` subset are left out."""
    found: dict[str, tuple[int, list]] = {}
    for i, item in enumerate(predictions):
        if not isinstance(item, dict):
            raise EvalError(
                f"{source}: entry {i}: expected an object with 'instr_id' and 'trajectory'"
            )
        iid = item.get("instr_id", _inst_idx(item))
        if not isinstance(iid, str):
            raise EvalError(f"{source}: entry {i}: field 'instr_id' is missing or not a string")
        if iid in outside:
            continue
        where = f"{source}: entry {i} (instr_id {printable(iid)})"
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
                    f"{where}: field 'trajectory[{k}]' is {_short(repr(step))}, expected "
                    "[viewpoint, heading, elevation] (a viewpoint id and finite numbers)"
                )
            check_id(step[0], f"{where}: field 'trajectory[{k}][0]'", "viewpoint id")
        found[iid] = (i, traj)
    missing = [iid for iid in known if iid not in found]
    if missing:
        shown = ", ".join(map(printable, missing[:5])) + (", ..." if len(missing) > 5 else "")
        raise EvalError(
            f"{source}: {len(missing)} of {len(known)} instructions of split {split.name} have "
            f"no prediction: {shown}"
        )
    return found


def _inst_idx(item: dict) -> str | None:
    """CVDN's predictions name an NDH entry by ``inst_idx`` (an integer), not ``instr_id``."""
    return id_text(item.get(ID_FIELD))


def _short(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _prediction_id(item) -> str | None:
    if not isinstance(item, dict):
        return None
    iid = item.get("instr_id", _inst_idx(item))
    return iid if isinstance(iid, str) else None


def _read_predictions(results, run: Run, free: bool = False) -> Scored:
    """The trajectories of ``results`` (a :class:`Scored` without records). Per-free
    predictions may name the originals' R2R instructions instead (:func:`_by_original`)."""
    if isinstance(results, (str, os.PathLike)):
        source = str(results)
        predictions = parse_entries(read_user_content(
            results, "file", LIMITS["predictions"]), results)
    else:
        source, predictions = "<predictions>", list(results)
    known = run.known
    if free and predictions and not any(_prediction_id(p) in known for p in predictions):
        return Scored(source, [], *_by_original(predictions, source, run), True)
    skipped = sum(_prediction_id(p) in run.outside for p in predictions) if run.outside else 0
    found = _trajectories(predictions, source, known, run.split, run.outside)
    return Scored(source, [], found, skipped, False)


def _by_original(predictions: list, source: str, run: Run) -> tuple[dict, int]:
    """``(trajectories, predictions not scored)`` of per-free predictions named by the R2R
    instruction of each entry's original (``<original_path_id>_<k>``): one prediction is
    scored on every episode of its path; those of paths without an episode are counted."""
    wanted: dict[str, list[str]] = {}
    for e in run.episodes:
        original = e.entry.get("original_path_id")
        if original is None:
            raise AnnotationError(f"{e.where}: field 'original_path_id' is missing - per-free "
                                  "predictions name an entry's original by it")
        pid = str(e.entry["path_id"])
        for iid in e.instr_ids:  # "<path_id>_<k>" (or the NDH inst_idx alone)
            wanted.setdefault(f"{original}{iid[len(pid):]}", []).append(iid)
    outside = frozenset(i for i in map(_prediction_id, predictions)
                        if i is not None and i not in wanted)
    found = _trajectories(predictions, source, dict.fromkeys(wanted), run.split, outside)
    skipped = sum(_prediction_id(p) in outside for p in predictions)
    return {iid: found[o] for o, iids in wanted.items() for iid in iids}, skipped


@dataclass
class Run:
    """A split opened for scoring (:func:`open_run`): its episodes, only those of the ``--ids``
    subset where there is one, and the instruction ids left ``outside`` it."""

    dataset: str
    split: _Split
    episodes: list[_Episode]
    path_field: str
    connectivity: str | os.PathLike | None = None
    subset: Subset | None = None
    outside: frozenset = frozenset()
    _tables: dict | None = None

    @property
    def known(self) -> dict[str, _Episode]:
        return {iid: ep for ep in self.episodes for iid in ep.instr_ids}

    def tables(self) -> dict[str, ScanTables]:
        """The scans' tables, read once (the connectivity checked against the manifest)."""
        if self._tables is None:
            self._tables = _tables(self.split, self.episodes, self.connectivity)
        return self._tables

    def group_keys(self, by: str) -> dict:
        """``path_id -> (order, label)`` of each episode's ``--by`` group."""
        tables = self.tables() if by == "detour" else {}

        def length(scan):
            T = tables[scan]
            return lambda a, b: T.weights[T.index[a]][T.index[b]]

        return {e.entry["path_id"]: group_key(by, e.entry, e.where,
                                              length(e.entry["scan"]) if tables else None)
                for e in self.episodes}


def open_run(dataset, split: str | None = None, *, connectivity=None, verify: bool = True,
             path_field: str | None = None, ids=None) -> Run:
    """The split to score (see :func:`evaluate` for the parameters), restricted to ``ids``
    (an ``--ids`` file or a list of ids, :mod:`pp_r2r.results.subsets`) where given."""
    sp = _open_split(dataset, split, verify)
    config = sp.dataset.manifest.get("config", {}) if sp.dataset is not None else {}
    path_field = path_field or config.get("path_field", DEFAULT_PATH_FIELD)
    episodes = _episodes(sp, path_field)
    if not any(ep.instr_ids for ep in episodes):
        raise EvalError(f"{sp.path}: split {sp.name} has no instructions to score")
    run = Run(str(dataset), sp, episodes, path_field, connectivity)
    if ids is None:
        return run
    subset = match_ids(read_ids(ids), [(str(e.entry["path_id"]), e.instr_ids)
                                       for e in episodes], sp.name)
    kept = [replace(e, instr_ids=[i for i in e.instr_ids if i in subset.chosen])
            for e in episodes]
    run.episodes = [e for e in kept if e.instr_ids]
    run.subset = subset
    run.outside = frozenset(i for e in episodes for i in e.instr_ids) - subset.chosen
    return run


class Scored(NamedTuple):
    """What :func:`score_run` scored."""

    source: str | None
    records: list[dict]
    found: dict
    """``instr_id -> (index in the predictions, trajectory)``."""
    skipped: int
    """Predictions not scored: outside the ``--ids`` subset, or (per-free predictions named by
    the originals) of R2R paths without an episode."""
    by_original: bool = False
    """Per-free predictions named by the originals' R2R instruction ids."""


def score_run(run: Run, results=None, baseline: str | None = None, *, graph: str = "episode",
              invalid_moves: str = "refuse", progress=None, free: bool = False) -> Scored:
    """The records of ``results`` (or ``baseline``) on ``run``; with ``free``, on each entry's
    per-free episode (:func:`pp_r2r.results.episodes.per_free`), where the predictions may
    name each instruction by the split's ``instr_id`` or by its original's R2R one
    (``<original_path_id>_<k>``, as an agent run on the R2R split names it)."""
    episodes = [per_free(e) for e in run.episodes] if free else run.episodes
    read = Scored(None, [], {}, 0) if results is None else _read_predictions(results, run, free)
    records = score_episodes(episodes, run.tables(), read.found, read.source, baseline, graph,
                             invalid_moves, progress or _no_progress)
    return read._replace(records=records)


def check_options(graph: str = "episode", invalid_moves: str = "refuse",
                  path_field: str | None = None) -> None:
    """``ValueError`` for an option outside its choices."""
    if graph not in GRAPHS:
        raise ValueError(f"graph must be one of {GRAPHS}, not {graph!r}")
    if invalid_moves not in INVALID_MOVES:
        raise ValueError(f"invalid_moves must be one of {INVALID_MOVES}, not {invalid_moves!r}")
    if path_field is not None and path_field not in PATH_FIELDS:
        raise ValueError(f"path_field must be one of {PATH_FIELDS}, not {path_field!r}")


def _tables(sp: _Split, episodes: list[_Episode], connectivity) -> dict[str, ScanTables]:
    if connectivity is None:
        connectivity = None if sp.dataset is None else sp.dataset.connectivity()
        if connectivity is None:
            raise InputError(
                f"{sp.path}: cannot locate the connectivity graphs - pass --connectivity"
            )
    store = ConnectivityStore(connectivity)
    tables = {s: ScanTables(store.graph(s)) for s in sorted({e.entry["scan"] for e in episodes})}
    if sp.dataset is not None:
        sp.dataset.check_connectivity(store)
    return tables


def _no_progress(items, label):
    return items


def _write_records(path, records: list[dict]) -> Path:
    written = Path(path)
    if written.name.removesuffix(".gz").endswith(".jsonl"):
        data = b"".join(dumps_data({k: r[k] for k in sorted(r)}) for r in records)
    else:
        data = dumps_meta(records)
    write_atomic(written, data)
    return written


def evaluate(
    dataset: str | os.PathLike,
    split: str | None = None,
    results: str | os.PathLike | Sequence | None = None,
    *,
    connectivity: str | os.PathLike | None = None,
    graph: str = "episode",
    baseline: str | None = None,
    per_episode: str | os.PathLike | None = None,
    invalid_moves: str = "refuse",
    progress: Callable[[Sequence, str], Iterable] | None = None,
    verify: bool = True,
    path_field: str | None = None,
    ids: str | os.PathLike | Sequence[str] | None = None,
    by: str | None = None,
) -> EvalResult:
    """Score predictions (or a baseline) on a split.

    Parameters
    ----------
    dataset, split
        The split to score: a dataset directory and the split's name, or a split file (see
        :func:`pp_r2r.io.dataset.open_source`).
    results : path or list, optional
        Predictions in the R2R submission format: a file, or the loaded list.
    connectivity : path, optional
        The connectivity folder; default the one the dataset's manifest locates
        (:meth:`pp_r2r.io.dataset.Dataset.connectivity`).
    graph : {"episode", "full"}
        Score per-based episodes on their perturbed graph (default) or on the scan's graph.
    baseline : {"oracle", "stop"}, optional
        Score a baseline instead of ``results``.
    per_episode : path, optional
        Write one record per instruction there (a JSON array, or JSON Lines for ``.jsonl``),
        atomically, once everything is scored.
    invalid_moves : {"refuse", "fail", "count"}
        What a move along a deleted edge does to the scores: refused, the trajectory scored
        as if the agent had stopped where the move began (default); the same stop and every
        rate zero; or only counted, the move charged its detour (see
        :mod:`pp_r2r.core.scoring`).
    progress : callable, optional
        ``progress(paths, label)`` wraps the loop over the split's entries (a progress bar);
        the identity by default.
    verify : bool
        Refuse a split file of a dataset that is not the one its manifest lists (size and
        SHA-256, :class:`pp_r2r.io.dataset.Dataset`); ``False`` reads it anyway. A split file
        that no manifest lists is read as it is.
    path_field : {"planner_path", "player_path", "trusted_path"}, optional
        NDH entries: the reference path of SR, OSR, NE... for entries that are not PP-NDH
        episodes (an episode's is its cut field); default the manifest's ``config.path_field``,
        else ``planner_path``. NDH summaries add ``ndh`` (:data:`pp_r2r.core.ndh_scoring.NDH_METRICS`:
        Goal Progress and success in the goal region) and ``path_field``.
    ids : path or list of str, optional
        Score only these instructions (:mod:`pp_r2r.results.subsets`: instr_ids or path_ids);
        predictions of the split's other instructions are not scored, and counted. The
        summary gains ``subset``: how many ids matched, which did not.
    by : {"cut", "step", "detour", "deletions", "scan"}, optional
        Also score by group (:mod:`pp_r2r.results.groups`): the summary gains ``by``.

    Returns
    -------
    EvalResult
        ``summary`` is :func:`pp_r2r.core.scoring.summarize`'s, with what was scored in front
        (``split``, ``file``, ``dataset``, ``results``, ``baseline``, ``graph``).

    Raises
    ------
    InputError, AnnotationError, ConnectivityError
        A missing or malformed split, dataset entry or connectivity file.
    ChecksumMismatch
        With ``verify``: the split file is not the one the dataset's manifest lists.
    EvalError
        A missing, unknown or repeated ``instr_id``, or a malformed trajectory.
    OutputError
        ``per_episode`` cannot be written.

    Nothing is written unless everything could be scored.
    """
    check_options(graph, invalid_moves, path_field)
    if (results is None) == (baseline is None):
        raise ValueError("give either results or a baseline")
    if baseline is not None and baseline not in BASELINES:
        raise ValueError(f"baseline must be one of {BASELINES}, not {baseline!r}")
    if by is not None and by not in BY:
        raise ValueError(f"by must be one of {BY}, not {by!r}")
    run = open_run(dataset, split, connectivity=connectivity, verify=verify,
                   path_field=path_field, ids=ids)
    source, records, _, skipped, _ = score_run(run, results, baseline, graph=graph,
                                               invalid_moves=invalid_moves, progress=progress)
    summary = {"split": run.split.name, "file": str(run.split.path), "dataset": str(dataset),
               "results": source, "baseline": baseline, "graph": graph,
               **summarize(records, invalid_moves=invalid_moves, num_paths=len(run.episodes))}
    if all("goal_progress" in r for r in records):
        summary |= {"path_field": run.path_field, "ndh": ndh_means(records)}
    if run.subset is not None:
        summary["subset"] = run.subset.as_dict(skipped)
    if by is not None:
        summary["by"] = group_records(by, records, run.group_keys(by))
    written = None if per_episode is None else _write_records(per_episode, records)
    return EvalResult(summary, records, written)
