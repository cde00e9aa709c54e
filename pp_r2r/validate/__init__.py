"""Check a built PP-R2R dataset directory: schemas, checksums, counts and the invariants of
Algorithm 1 and Eq. 2-3, every problem at once.

:func:`validate_dataset` reads ``OUT/NAME/VERSION/`` and returns a :class:`ValidationReport`, a
list of :class:`Problem` records (file, entry index and id, field, rule, detail); it never
stops at the first one. :func:`format_text` and :func:`format_json` render a report for a
person and for a program.

What is checked
---------------
* Every file against its JSON Schema (``schemas/``, draft 2020-12, checked and worded by
  jsonschema-rs): ``manifest.json``, each split file entry by entry, each deletable-edge table,
  and ``stats.json`` when it is there (it must also come from this very manifest). The manifest
  must name the installed schemas (``schema``, ``entry_schema``, ``schema_version``).
* The manifest against the files on disk: presence, ``num_bytes``, ``sha256`` (and
  ``config_sha256`` against ``config``), ``format`` and ``compression`` against the file name,
  and every count (``num_examples``, ``num_instructions``, ``num_input_paths``,
  ``num_perturbable_paths``, ``paths_skipped``, ``steps_rejected``) recounted from the files.
* Ids (the field ``config.id_field``, ``path_id`` by default): unique in the split (unless the
  input itself repeats the id, as RxR's guides do, which the table shows), never an input id,
  and the manifest's id scheme applied to the original id and the step; the original id is an
  input path of the split (the deletable-edge table lists every input path, so this needs no
  other input).
* Each episode on its own: the deleted edge is step ``t`` of the original path; the new path
  starts and ends where the original does, never walks along the deleted edge, and is
  ``original[:t] + detour + original[m+1:]`` with the detour running from ``v_t`` to the rejoin
  node ``original[m]``, ``m > t``; the recorded radius is the manifest's ``r`` for the scan
  and, when there is one, ``nearest_alternative < r``.
* A ``--deletions K`` build (``config.deletions``, 1 when absent; ``config.consecutive``): each
  entry has the form K asks for (the singular ``perturbation`` for K = 1; for K >= 2 the plural
  one with K sorted, distinct steps, a run with ``consecutive``); each deleted edge is its
  step of the original path; the new path walks along none of them and is the original with
  the detours spliced in (:func:`pp_r2r.core.entry.splice`), the first at the first deleted step,
  each next one at the first deleted edge the original path meets from the last rejoin index
  on; ids number the set of steps (colexicographic rank); the radius rule holds for every
  deleted step. Each record of the table lists, in ``sets``,
  exactly :func:`pp_r2r.core.sets.deletion_sets` of its deletable steps, each with its verdict
  and id (every per-step ``new_path_id`` null); each qualifying set has its episode and each
  episode its set; ``sets_rejected`` and ``paths_skipped`` (``no_deletion_set``) are
  recounted. With the graphs, the detours are shortest, and the rejoin nodes the policy's, in
  the graph without all K edges, and each set's verdict (and each episode's set) keeps the goal
  reachable from every cut point exactly when the graph does.
* The deletable-edge table against itself (steps ``0..N-1``, each edge a step of the path,
  ``deletable`` exactly when there is no reason and a new id) and against the split file (each
  deletable step has its episode, each episode a deletable step, same scan and path).
* With the connectivity graphs (``connectivity=``; without them these are skipped, and the
  report says so): every path, detour and input path is a walk on the scan's graph; the
  deleted edge is an edge of it; ``distance`` and ``detour_length`` are the lengths of the path
  and the detour; the detour is a shortest path from ``v_t`` to ``m`` in the graph without the
  edge (a networkx Dijkstra, recomputed here, not the builder's search); ``m`` is the rejoin
  index of the manifest's ground-truth policy (``config.gt_policy``, ``rejoin`` when absent):
  for ``rejoin`` the nearest admissible node of ``original[t+1..N]`` (Eq. 3; ties within
  :data:`pp_r2r.core.search.LENGTH_TOL` go to the earliest), for ``local-detour`` the first
  admissible index (``t + 1`` on a simple path), for ``replan`` the goal ``N``; each entry's
  ``perturbation.policy``, where present, is the manifest's; ``nearest_alternative`` is recomputed
  from the positions; ``r`` per scan is the mean or median edge length the manifest claims;
  and every verdict of the table (deletable, ``goal_unreachable``, ``outside_radius``) is
  Algorithm 1's, recomputed from the bridges of the graph. The connectivity files must be those
  the build read (same SHA-256).
* With the input annotation files (``annotations=``): they are those the build read, the table
  lists exactly their paths, and each episode keeps every field of its input entry.

How it is built
---------------
As a linter is: each check is a small function registered with
:func:`pp_r2r.validate.registry.check`, with its scope (``manifest``, ``table``, ``record``,
``split``, ``entry``, ``counts``, ``dataset``), the rules it may report and the rules that must
have passed on the same subject before it runs; :func:`validate_dataset` drives the scopes in
one loop. The modules: :mod:`~pp_r2r.validate.report` (rules, problems, the report),
:mod:`~pp_r2r.validate.registry`, :mod:`~pp_r2r.validate.state` (what a run knows, the graphs),
:mod:`~pp_r2r.validate.manifest`, :mod:`~pp_r2r.validate.tables`,
:mod:`~pp_r2r.validate.entries`, :mod:`~pp_r2r.validate.graph_checks` and
:mod:`~pp_r2r.validate.counts`. Entries are read through :func:`pp_r2r.core.entry.cuts_of`, so
that one deletion per episode is the case ``K = 1`` of the same checks. Schemas are checked and
worded by jsonschema-rs (:mod:`pp_r2r.io.schemas`); the graph computations are
networkx's, not the builder's.

Rules
-----
Each problem names one rule of :data:`RULES`; the names are stable identifiers, and
:data:`GRAPH_RULES` are those that need the graphs. :func:`rules_table` lists which checks
report each rule, their scopes and what they require. Recorded and recomputed lengths are equal
when they differ by at most :data:`LENGTH_TOLERANCE` metres (sums in another order differ in
the last bits).

Examples
--------
An empty folder is no dataset:

>>> import tempfile
>>> with tempfile.TemporaryDirectory() as empty:
...     report = validate_dataset(empty)
>>> [(p.file, p.rule) for p in report.problems], report.valid
([('manifest.json', 'missing_file')], False)
"""

from __future__ import annotations

import gc
from pathlib import Path

from pp_r2r.errors import InputError
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.validate import counts, graph_checks, manifest, parallel  # noqa: F401 (checks)
from pp_r2r.validate.entries import EntrySubject, SplitSubject
from pp_r2r.validate.registry import CHECKS, SCOPES, run_checks
from pp_r2r.validate.report import (GRAPH_RULES, LENGTH_TOLERANCE, RULES, Problem,
                                    ValidationReport, format_json, format_text)
from pp_r2r.validate.state import Run
from pp_r2r.validate.tables import RecordSubject, TableSubject

__all__ = [
    "RULES",
    "GRAPH_RULES",
    "LENGTH_TOLERANCE",
    "Problem",
    "ValidationReport",
    "validate_dataset",
    "format_text",
    "format_json",
    "rules_table",
]


def validate_dataset(
    directory: str | Path,
    *,
    connectivity: str | Path | None = None,
    annotations: str | Path | None = None,
    workers: int | str = 1,
) -> ValidationReport:
    """Check a dataset directory written by :func:`pp_r2r.builder.build_dataset`.

    Parameters
    ----------
    directory : path
        ``OUT/NAME/VERSION``, the folder holding ``manifest.json``.
    connectivity : path, optional
        Folder of ``{scan}_connectivity.json``: enables the graph checks (:data:`GRAPH_RULES`).
    annotations : path, optional
        Folder holding the input annotation files the manifest names: checks the dataset
        against them (files not there are skipped, with a note).
    workers : int or "auto"
        Processes that check the tables' records and the entries (each process those of its
        own scans, forked from this one); ``"auto"`` (the command line's default): one per
        core, at most 8, with the graph checks and split files of 4 MiB or more together, else
        1. The report is the same for every value (:mod:`pp_r2r.validate.parallel`).

    Returns
    -------
    ValidationReport
        Every problem found, in the order of the files; ``report.valid`` when there is none.

    Raises
    ------
    InputError
        ``directory`` or ``annotations`` is not a folder.
    ConnectivityError
        ``connectivity`` is not a folder.

    Notes
    -----
    Linear in the size of the dataset, plus one Dijkstra search per detour, cut off at the
    length of the detour (the nodes nearer than that are all Eq. 3 needs).
    """
    directory = Path(directory)
    if not directory.exists():
        raise InputError(f"{directory}: dataset directory not found - pass the "
                         "OUT/NAME/VERSION folder that pp-r2r build wrote")
    if not directory.is_dir():
        raise InputError(f"{directory}: not a folder - pass a dataset directory OUT/NAME/VERSION")
    store = ConnectivityStore(connectivity) if connectivity is not None else None
    if annotations is not None and not Path(annotations).is_dir():
        raise InputError(f"annotation folder {annotations} does not exist or is not a folder")
    run = Run(directory, store, Path(annotations) if annotations is not None else None)
    run.workers = workers
    # The cyclic garbage collector would walk the millions of objects of the parsed files
    # again and again (13% of the time on the real build); validate makes next to no cycles.
    collecting = gc.isenabled()
    gc.disable()
    try:
        _drive(run)
    finally:
        if collecting:
            gc.enable()
    return run.report


def _drive(run: Run) -> None:
    """Every scope in its order: the manifest; each split's table and its records; each split
    file, its entries and its tallies; the dataset as a whole. With several processes
    (:func:`pp_r2r.validate.parallel.drive`), the same report."""
    run_checks("manifest", run)
    if run.manifest is None:
        run.splits = manifest.discover_splits(run)
    claimed = sum(sp.record["num_bytes"] for sp in run.splits
                  if isinstance(sp.record, dict) and type(sp.record.get("num_bytes")) is int)
    workers = parallel.worker_count(run.workers, claimed, graphs=run.store is not None)
    if workers > 1:
        parallel.drive(run, workers)
    else:
        _one_process(run)
    run_checks("dataset", run)
    _final_notes(run)


def _one_process(run: Run) -> None:
    for sp in run.splits:
        if sp.table_file is not None:
            run_checks("table", TableSubject(run, sp))
        for k, rec in enumerate(sp.table or ()):
            if sp.table_valid[k]:
                run_checks("record", RecordSubject(run, sp, k, rec))
    for sp in run.splits:
        split = run_checks("split", SplitSubject(run, sp))
        for i, e in enumerate(split.entries or ()):
            run_checks("entry", EntrySubject(split, i, e))
        run_checks("counts", split)


def _final_notes(run: Run) -> None:
    if run.store is None:
        run.report.notes.append(
            "graph checks skipped (walks, deleted edge in the graph, distances, shortest "
            "detours, nearest rejoin nodes, Algorithm 1's verdicts) - pass --connectivity "
            "DIR, the folder of {scan}_connectivity.json files, to run them")
    if run.manifest is not None:
        on_disk = {p.relative_to(run.dir).as_posix() for p in run.dir.rglob("*") if p.is_file()}
        extra = sorted(on_disk - run.listed)
        if extra:
            run.report.notes.append("not listed in manifest.json: " + ", ".join(extra))


def rules_table() -> str:
    """The checks as a Markdown table: each check's rules, scope, what it checks and the rules
    it needs to have passed (docs/validate.md holds it).

    >>> print(rules_table().splitlines()[2])
    | manifest_file | `missing_file`, `unreadable` | manifest | manifest.json is there and holds a JSON object. | |
    """  # noqa: E501
    rows = ["| check | rules | scope | what it checks | needs |",
            "| --- | --- | --- | --- | --- |"]
    for scope in SCOPES:
        for c in CHECKS[scope]:
            graph = " (with the graphs)" if c.graph else " (in order)" if c.in_order else ""
            needs = ", ".join(f"`{r}`" for r in c.requires)
            rows.append(f"| {c.name} | {', '.join(f'`{r}`' for r in c.rules)} | {scope}{graph} | "
                        f"{c.doc} | "
                        f"{needs} |".replace("|  |", "| |"))
    return "\n".join(rows) + "\n"
