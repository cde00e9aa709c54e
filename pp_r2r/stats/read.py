"""A dataset directory read for the statistics: each split's input paths, each with the episodes
it gave, checked against the schemas and against each other.

The directory is read through :class:`pp_r2r.io.dataset.Dataset`; the manifest, every record
of a deletable-edge table and every entry are checked against ``schemas/`` with
:func:`pp_r2r.io.schemas.schema_problems`. What a schema cannot say is checked here: the
records' steps in order, each deletion set of ``K`` increasing deletable steps, the episodes in
the order of their table, the manifest's counts, the detours in path order. Every error names
the file, the entry and the field, and says what to do.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import orjson

from pp_r2r.core.ndh import as_r2r, is_ndh
from pp_r2r.core.entry import cuts_of
from pp_r2r.core.records import EntryPerturbation
from pp_r2r.core.graph import path_length, walk_problem
from pp_r2r.errors import InputError
from pp_r2r.io.dataset import Dataset, SplitFile
from pp_r2r.io.manifest import split_counts
from pp_r2r.io.schemas import first_problem, is_valid, schema_problems

__all__ = ["InputPath", "open_dataset", "read_split", "GraphLengths"]

_REMEDY = "(pp-r2r validate tells where)"
_INDEX = re.compile(r"\[(\d+)\]\.?(.*)")
_PART = re.compile(r"\[(\d+)\]|([^.\[\]]+)")


@dataclass(frozen=True)
class InputPath:
    """One input path of a split (a record of its deletable-edge table) and its episodes."""

    scan: str
    path: list
    deletable: tuple[int, ...]
    """Algorithm 1's deletable steps, each deletable on its own."""
    candidates: tuple[tuple[tuple[int, ...], str | None], ...]
    """The candidate deletion sets as ``(steps, reason)``, ``reason`` ``None`` for one that
    qualifies: with one deletion (``K = 1``) each deletable step on its own, with ``K >= 2``
    the record's ``sets``."""
    episodes: tuple[dict, ...]
    """One per qualifying set, in the table's order."""
    cuts: tuple[EntryPerturbation, ...]
    """The episodes' perturbations (:func:`pp_r2r.core.entry.cuts_of`)."""
    where: str
    """``FILE: entry N`` of the record, for messages."""

    @property
    def qualifying(self) -> list[tuple[int, ...]]:
        """The steps of each qualifying set (one episode each)."""
        return [steps for steps, reason in self.candidates if reason is None]


def _value_at(instance, path: str):
    """The value at a field path (``perturbation.detours[0]``, ``[3].steps``) of ``instance``."""
    for index, key in _PART.findall(path):
        instance = instance[int(index)] if index else instance[key]
    return instance


def _problem(file: Path, problem, instance, entry: int | None = None) -> InputError:
    """An :class:`InputError` for a schema problem of ``instance``, the content of ``file`` (or
    of its entry ``entry``): the file, the entry, the field, and the schema's words, where a
    long value they quote is called "the value"."""
    path, message = problem.path, problem.message
    shown = orjson.dumps(_value_at(instance, path)).decode()  # as the message writes it
    if len(shown) > 60 and message.startswith(shown):
        message = "the value" + message[len(shown):]
    if entry is None:  # a whole file: its problems' paths start with the entry's index
        m = _INDEX.fullmatch(path)
        if m:
            entry, path = int(m[1]), m[2]
    where = f"{file}: " + (f"entry {entry}: " if entry is not None else "")
    field = f"field '{path}': " if path else ""
    return InputError(f"{where}{field}{message} - not as pp-r2r build writes it (pp-r2r "
                      "validate lists every problem)")


def open_dataset(directory: str | os.PathLike, *, verify: bool = True) -> Dataset:
    """The dataset at ``directory``, its manifest checked against ``schemas/manifest``; with
    ``verify`` its files are checked against the manifest as they are read (see
    :class:`~pp_r2r.io.dataset.Dataset`).

    Raises :class:`~pp_r2r.errors.InputError` for a missing or unfinished directory or a
    manifest that breaks its schema (naming the field).
    """
    ds = Dataset.open(directory, verify=verify)
    problems = schema_problems("manifest", ds.manifest)
    if problems:
        p = problems[0]
        field = f"field '{p.path}': " if p.path else ""
        raise InputError(f"{ds.manifest_path}: {field}{p.message}")
    return ds


def _deletable(rec: dict, where: str) -> list[int]:
    """The deletable steps of a record whose steps are numbered ``0 .. len(path) - 2``."""
    path, steps = rec["path"], rec["steps"]
    if len(steps) != len(path) - 1:
        raise InputError(
            f"{where}: field 'steps' has {len(steps)} items for a path of {len(path)} viewpoints"
        )
    for n, s in enumerate(steps):
        if s["step"] != n:
            raise InputError(f"{where}: field 'steps[{n}].step' is {s['step']}, expected {n}")
    return [s["step"] for s in steps if s["deletable"]]


def _candidates(rec: dict, deletable: list[int], k: int, where: str) -> list[tuple]:
    """The candidate sets of a record (see :attr:`InputPath.candidates`), checked."""
    if k == 1:  # the table lists no sets: each deletable step is one, and qualifies
        return [((t,), None) for t in deletable]
    if "sets" not in rec:
        raise InputError(f"{where}: field 'sets' is missing (the manifest's config.deletions is "
                         f"{k}, so the table lists each path's candidate sets)")
    ok = set(deletable)
    out = []
    for n, c in enumerate(rec["sets"]):
        ts = c["steps"]
        if len(ts) != k or any(b <= a for a, b in zip(ts, ts[1:])):
            raise InputError(
                f"{where}: field 'sets[{n}].steps' is {ts}, expected {k} increasing step numbers "
                f"(the manifest's config.deletions is {k})"
            )
        bad = next((t for t in ts if t not in ok), None)
        if bad is not None:
            raise InputError(
                f"{where}: field 'sets[{n}].steps' holds step {bad}, which field 'steps' does not "
                "mark deletable"
            )
        out.append((tuple(ts), c["reason"]))
    return out


def _read_table(ds: Dataset, split: SplitFile) -> list:
    records = ds.read_table(split)
    problems = schema_problems("deletable_edges", records)
    if problems:
        raise _problem(split.table, problems[0], records)
    return records


def _read_episodes(ds: Dataset, split: SplitFile) -> tuple[list, list[EntryPerturbation]]:
    episodes = ds.read_entries(split)
    for j, e in enumerate(episodes):
        if not is_valid("entry", e):
            raise _problem(split.path, first_problem("entry", e), e, j)
    # PP-NDH: read in R2R's shape, the cut field's paths as path and original_path
    episodes = [as_r2r(e) if is_ndh(e) else e for e in episodes]
    cuts = [cuts_of(e["perturbation"]) for e in episodes]
    for j, c in enumerate(cuts):
        pos = 0
        for n, d in enumerate(c.detours):
            if d.step < pos:
                raise InputError(
                    f"{split.path}: entry {j}: field 'perturbation.detours[{n}].step' is "
                    f"{d.step}, before the previous detour's rejoin index {pos}"
                )
            pos = d.rejoin_index
    return episodes, cuts


def _what(k: int, article: bool = False) -> str:
    """What gives one episode, in words: a deletable step (``K = 1``) or a qualifying set."""
    return ("a " if article else "") + ("deletable step" if k == 1 else "qualifying set")


def _steps_text(steps: tuple[int, ...]) -> str:
    return f"step {steps[0]}" if len(steps) == 1 else f"steps {list(steps)}"


def _check_counts(ds: Dataset, split: SplitFile, records: list, episodes: list) -> None:
    s = split.record
    if len(records) != s["num_input_paths"] or len(episodes) != s["num_examples"]:
        raise InputError(
            f"{ds.manifest_path}: split '{split.name}': num_input_paths {s['num_input_paths']} "
            f"and num_examples {s['num_examples']}, but {split.table.name} holds {len(records)} "
            f"records and {split.path.name} {len(episodes)} entries - the directory is "
            f"inconsistent {_REMEDY}"
        )


def _check_totals(ds: Dataset, split: SplitFile, records: list, paths: list[InputPath],
                  k: int) -> None:
    """The manifest's per-split counts against the table's
    (:func:`pp_r2r.io.manifest.split_counts`, the counts validate checks too): perturbable
    paths, the sets the joint rule rejected and the paths with deletable steps but no
    qualifying set (both none for one deletion)."""
    s, mpath, table = split.record, ds.manifest_path, split.table.name
    counts = split_counts(records, [p.candidates for p in paths], lambda rec: k >= 2)
    perturbable = counts["num_perturbable_paths"]
    if perturbable != s["num_perturbable_paths"]:
        raise InputError(
            f"{mpath}: split '{split.name}': num_perturbable_paths is "
            f"{s['num_perturbable_paths']}, but {table} has {perturbable} paths with "
            f"{_what(k, True)}"
        )
    rejected, recorded = counts["sets_rejected"], s.get("sets_rejected", {})
    if recorded != rejected:
        raise InputError(
            f"{mpath}: split '{split.name}': field 'sets_rejected' is {recorded}, but the sets of "
            f"{table} reject {rejected} - the directory is inconsistent {_REMEDY}"
        )
    without = counts["paths_skipped"].get("no_deletion_set", 0)
    recorded = s["paths_skipped"].get("no_deletion_set", 0)
    if recorded != without:
        raise InputError(
            f"{mpath}: split '{split.name}': field 'paths_skipped.no_deletion_set' is {recorded}, "
            f"but {table} has {without} paths with deletable steps and no qualifying set"
        )


def read_split(ds: Dataset, split: SplitFile, k: int) -> list[InputPath]:
    """Every input path of ``split`` with its episodes, all checked (see the module).

    Episodes follow their input paths in order, one per qualifying set in the table's order:
    they are matched by position, so that any id scheme (integer, string, none) works.
    ``k`` is the manifest's ``config.deletions``.
    """
    records = _read_table(ds, split)
    episodes, cuts = _read_episodes(ds, split)
    _check_counts(ds, split, records, episodes)
    efile, tname = split.path, split.table.name
    paths, j = [], 0
    for i, rec in enumerate(records):
        where = f"{split.table}: entry {i}"
        deletable = _deletable(rec, where)
        candidates = _candidates(rec, deletable, k, where)
        qualifying = [ts for ts, reason in candidates if reason is None]
        n = len(qualifying)
        for m, (e, ts) in enumerate(zip(episodes[j : j + n], qualifying)):
            if cuts[j + m].steps != ts or e["original_path"] != rec["path"]:
                raise InputError(
                    f"{efile}: entry {j + m}: expected the episode of {_steps_text(ts)} of "
                    f"{tname} entry {i} - the split file and its deletable-edge table disagree "
                    f"{_REMEDY}"
                )
        if j + n > len(episodes):
            raise InputError(
                f"{efile}: ends before the episodes of {tname} entry {i} - the split file "
                f"and its deletable-edge table disagree {_REMEDY}"
            )
        paths.append(InputPath(rec["scan"], rec["path"], tuple(deletable), tuple(candidates),
                               tuple(episodes[j : j + n]), tuple(cuts[j : j + n]), where))
        j += n
    if j != len(episodes):
        raise InputError(
            f"{efile}: entry {j}: no {_what(k)} of {tname} left for it - the split file "
            f"and its deletable-edge table disagree {_REMEDY}"
        )
    _check_totals(ds, split, records, paths, k)
    return paths


class GraphLengths:
    """Path lengths on the connectivity graph, from the files the manifest records.

    Each scan's file is checked against the SHA-256 the manifest records
    (:meth:`pp_r2r.io.dataset.Dataset.check_connectivity`) when it is first read.
    """

    def __init__(self, ds: Dataset, connectivity: str | os.PathLike):
        from pp_r2r.io.connectivity import ConnectivityStore

        self.ds = ds
        self.store = ConnectivityStore(connectivity)
        self.checked: set[str] = set()

    def __call__(self, scan: str, path: list, where: str) -> float:
        G = self.store.graph(scan, f"{where}: field 'scan'")
        if scan not in self.checked:
            self.ds.check_connectivity(self.store)
            self.checked.add(scan)
        problem = walk_problem(G, path, scan)
        if problem is not None:
            raise InputError(f"{where}: field 'path[{problem[0]}]': {problem[1]}")
        return path_length(lambda a, b: G[a][b]["weight"], path)
