"""``validate`` with several processes, and the report of one.

A check of a table record or of an entry looks at that record or entry, the split's table and
the scan's graph; only those registered ``in_order`` (the ids seen so far, the episodes
counted) read or change what the split's earlier entries left. So :func:`drive` forks the
worker processes, and each process, this one and the workers, reads the tables and the split
files as one process does, then takes the records and entries of one scan after another (the
largest scans first, each scan to the first process free, so that each scan's graph is loaded
and searched by one process) and runs every check but the ``in_order`` ones on them, keeping
the problems each check reported. This process then goes over the records and the entries in
the order one process would, takes each check's problems from the process that ran it, in the
order of the registry, runs the ``in_order`` checks, and reports what loading a graph found at
the scan's first use. Since no check may require the rules of an ``in_order`` one, a process
decides which checks run exactly as one process would, and the report is the same bytes for
every number of processes (``tests/test_validate_parallel.py``, and every corruption of
``tests/test_validate.py``).

The workers send back only problems (on a valid dataset, next to nothing) and the graphs they
loaded, which the dataset's own checks need (the radius per scan).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from typing import Iterable, Iterator

from pp_r2r.errors import InputError
from pp_r2r.validate.entries import EntrySubject, SplitSubject, entry_schema
from pp_r2r.validate.graphs import ScanTools
from pp_r2r.validate.registry import CHECKS, Subject, run_checks
from pp_r2r.validate.report import ValidationReport
from pp_r2r.validate.state import Run
from pp_r2r.validate.tables import RecordSubject, TableSubject

__all__ = ["AUTO_MIN_BYTES", "MAX_WORKERS", "drive", "scan_groups", "usable", "worker_count"]

AUTO_MIN_BYTES = 4 << 20
"""``workers="auto"`` uses several processes only for split files of at least this many bytes
together (some 3,000 R2R episodes): below it, forking costs more than it saves."""
MAX_WORKERS = 8

_RUN: tuple | None = None
"""What the forked workers check: the run (forked before the files are read) and the counter of
the scans taken."""


def usable() -> bool:
    """Whether worker processes can be forked here (not on Windows)."""
    return "fork" in multiprocessing.get_all_start_methods()


def worker_count(workers: int | str, split_bytes: int, graphs: bool = True) -> int:
    """The processes for split files of ``split_bytes`` together: ``workers``, or for
    ``"auto"`` one per core (at most :data:`MAX_WORKERS`) from :data:`AUTO_MIN_BYTES` on with
    the graph checks (``graphs``), else 1: without them an entry's checks are too light to pay
    for the processes (the real ``none`` build: the same 1.3 s of wall time with two, 1.7 s of
    CPU against 1.3 s).

    >>> worker_count(3, 10), worker_count("auto", 10), worker_count("auto", 1 << 30, False)
    (3, 1, 1)
    """
    if not usable():
        return 1  # no fork (Windows): one process, whatever was asked
    if workers != "auto":
        return workers
    if split_bytes < AUTO_MIN_BYTES or not graphs:
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(cores or 1, MAX_WORKERS))


def _check_registry() -> None:
    """No check may require the rules of an ``in_order`` check, which the shares cannot decide;
    an ``in_order`` check needs no graph."""
    for scope in ("record", "entry"):
        ordered = {r for c in CHECKS[scope] if c.in_order for r in c.rules}
        bad = [c.name for c in CHECKS[scope]
               if ordered.intersection(c.requires) or (c.in_order and c.graph)]
        if bad:
            raise AssertionError(f"{scope} checks {bad} break the rule of "
                                 "pp_r2r.validate.parallel")


def scan_groups(items: list[tuple]) -> list[list]:
    """The keys of ``(scan, key)`` items by scan, the largest scan first (ties in the order
    they come): the units the processes take, one at a time, until none is left.

    >>> scan_groups([("a", 0), ("b", 1), ("a", 2), (None, 3), ("b", 4), ("c", 5)])
    [[0, 2], [1, 4], [3], [5]]
    """
    by_scan: dict = {}
    for scan, key in items:
        by_scan.setdefault(scan, []).append(key)
    return sorted(by_scan.values(), key=len, reverse=True)


def _taken(counter, groups: list[list]) -> Iterator[list]:
    """The groups this process takes: the next one not yet taken by any process (``counter``,
    shared by all of them), until none is left; a slower process takes fewer."""
    while True:
        with counter.get_lock():
            g = counter.value
            counter.value += 1
        if g >= len(groups):
            return
        yield groups[g]


@contextlib.contextmanager
def _captured(report: ValidationReport) -> Iterator[list]:
    """The problems reported inside the block, kept apart (to be put in their place later)."""
    problems, report.problems = report.problems, []
    try:
        yield report.problems
    finally:
        report.problems = problems


def drive(run: Run, workers: int) -> None:
    """What :func:`pp_r2r.validate._drive` does after the manifest, with ``workers``
    processes."""
    _check_registry()
    report = run.report
    tables, splits, outcomes = _share_out(run, workers)
    ordered = {scope: [c for c in CHECKS[scope] if c.in_order] for scope in ("record", "entry")}
    for q, (sp, problems) in enumerate(zip(run.splits, tables)):
        report.problems += problems
        for k, rec in enumerate(sp.table or ()):
            if sp.table_valid[k]:
                _replay("record", RecordSubject(run, sp, k, rec), outcomes.get(("r", q, k)),
                        ordered["record"])
    for q, (split, problems) in enumerate(splits):
        report.problems += problems
        for i, e in enumerate(split.entries or ()):
            _replay("entry", EntrySubject(split, i, e), outcomes.get(("e", q, i)),
                    ordered["entry"])
        run_checks("counts", split)


def _read(run: Run) -> tuple[list[list], list[tuple[SplitSubject, list]]]:
    """The tables and split files read (their checks run), the problems of each kept apart."""
    tables, splits = [], []
    for sp in run.splits:
        with _captured(run.report) as problems:
            if sp.table_file is not None:
                run_checks("table", TableSubject(run, sp))
        tables.append(problems)
    for sp in run.splits:
        with _captured(run.report) as problems:
            splits.append((run_checks("split", SplitSubject(run, sp)), problems))
    return tables, splits


def _work(run: Run, splits: list[SplitSubject]) -> list[tuple]:
    """``(scan, key)`` of every record and entry to check: ``("r", split, index)`` for a
    (schema-valid) table record, ``("e", split, index)`` for an entry."""
    items = []
    for q, sp in enumerate(run.splits):
        items += [(rec["scan"], ("r", q, k)) for k, rec in enumerate(sp.table or ())
                  if sp.table_valid[k]]
    for q, split in enumerate(splits):
        items += [(e.get("scan") if isinstance(e, dict) and isinstance(e.get("scan"), str)
                   else None, ("e", q, i)) for i, e in enumerate(split.entries or ())]
    return items


def _share_out(run: Run, workers: int) -> tuple[list, list, dict]:
    """:func:`_read`'s tables and splits, and the problems of every check that found some, by
    record or entry: ``key -> [(position in the registry, problems)]``.

    The ``workers - 1`` worker processes are forked first, and each reads the files again
    itself, as this process does (in the same time, on another core), rather than share this
    process's memory and copy every page it touches. Then every process takes scan after scan
    (:func:`scan_groups`, :func:`_taken`) until none is left, so that one on a slower or busier
    core takes fewer."""
    global _RUN
    if run.store is not None:
        import networkx  # noqa: F401 (imported once, before the fork, not in every process)
    ctx = multiprocessing.get_context("fork")
    counter = ctx.Value("i", 0)
    _RUN = run, counter
    run.reporting = False
    try:
        with ctx.Pool(workers - 1, initializer=_start) as pool:
            pending = pool.map_async(_share, range(1, workers), chunksize=1)
            tables, splits = _read(run)
            outcomes, _, n = _outcomes_taken(run, [split for split, _ in splits], counter)
            for m, found, graphs in pending.get():
                if m != n:
                    raise InputError(f"{run.dir}: the dataset changed while it was validated "
                                     f"({n} records and entries read, then {m})")
                outcomes.update(found)
                for scan, (G, problems) in graphs.items():
                    run.adopt(scan, None if G is None else ScanTools(G), problems)
    finally:
        _RUN, run.reporting = None, True
    return tables, splits, outcomes


def _share(_: int) -> tuple[int, dict, dict]:
    """In a worker (one task each): the files read, then :func:`_outcomes_taken`; with the
    number of records and entries read (the main process compares it with its own)."""
    run, counter = _RUN
    _, splits = _read(run)
    found, graphs, n = _outcomes_taken(run, [split for split, _ in splits], counter)
    return n, found, graphs


def _outcomes_taken(run: Run, splits: list[SplitSubject], counter) -> tuple[dict, dict, int]:
    """:func:`_outcomes` of the scans this process takes; and the number of items read."""
    items = _work(run, splits)
    keys = (key for group in _taken(counter, scan_groups(items)) for key in group)  # lazily:
    return (*_outcomes(run, splits, keys), len(items))  # the next scan when one is done


def _start() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to report


def _outcomes(run: Run, splits: list[SplitSubject], keys: Iterable[tuple]) -> tuple[dict, dict]:
    """Every check but the ``in_order`` ones of the records and entries ``keys``, the report
    left as it was: ``key -> [(position in the registry, problems)]`` of those with problems;
    and the graphs loaded on the way, ``scan -> (networkx graph or None, what loading it
    found)`` (sent back whole: unpickling the 90 scans' graphs takes some 0.03 s, parsing
    their files 0.2 s)."""
    problems, start, out = run.report.problems, len(run.report.problems), {}
    before = set(run._graphs)
    for key in keys:
        kind, q, i = key
        if kind == "r":
            scope, s = "record", RecordSubject(run, run.splits[q], i, run.splits[q].table[i])
        else:
            scope, s = "entry", EntrySubject(splits[q], i, splits[q].entries[i])
        failed = s.failed
        for pos, c in enumerate(CHECKS[scope]):
            if not c.in_order and (not c.graph or s.graph is not None) and (
                not c.requires or failed.isdisjoint(c.requires)
            ):
                n = len(problems)
                s.current = c
                c.fn(s)
                if len(problems) > n:
                    out.setdefault(key, []).append((pos, problems[n:]))
    del problems[start:]
    graphs = {scan: (None if g is None else g.G, run._found.get(scan, ((), False))[0])
              for scan, g in run._graphs.items() if scan not in before}
    return out, graphs


def _replay(scope: str, s: Subject, found: list | None, ordered: list) -> None:
    """The checks of ``scope`` on ``s`` in the registry's order: the problems a share found,
    and the ``in_order`` checks (``ordered``) run here."""
    if not found:  # every check passed: the schema's prepared the entry, nothing failed
        if scope == "entry":
            s.prepare_key()
        for c in ordered:
            s.current = c
            c.fn(s)
        s.current = None
        return
    found = dict(found)
    failed, problems = s.failed, s.run.report.problems
    for pos, c in enumerate(CHECKS[scope]):
        if c.in_order:
            if s.runs(c):
                s.current = c
                c.fn(s)
        elif pos in found:
            problems += found[pos]
            failed.update(p.rule for p in found[pos])
        if c.fn is entry_schema and "schema" not in failed:
            s.prepare_key()  # what the check does for a valid entry (its graph reported here)
    s.current = None
