"""A split's entries checked by several processes, with the report of one.

The checks of an entry look at that entry, its table record and its scan's graph; only those
registered ``in_order`` (the ids seen so far, the episodes counted) read or change what the
split's earlier entries left. So the entries are dealt out by scan (each scan's entries, and its
searches, to one worker process, the largest scans first to the least loaded), each worker runs
every check of each of its entries as :func:`~pp_r2r.validate.registry.run_checks` would and
sends back the problems each check reported, and the main process then goes over the entries
in order: it takes each check's problems from the worker, in the order of the registry, and
runs the ``in_order`` checks itself. Since no check requires the rules of an ``in_order`` one,
a worker decides which checks run exactly as one process would, and the report is the same
bytes for every number of processes (``tests/test_validate_parallel.py``).

The workers are forked when the split has been read, so they start with everything the run
knows (the manifest, the tables, the graphs already loaded) and return only problems: on a
valid dataset, next to nothing. A graph first loaded by a worker is reported by it (within its
entry's schema check, as in one process); the main process then loads it again, quietly, for
what comes after.
"""

from __future__ import annotations

import multiprocessing
import os
import signal

from pp_r2r.validate.entries import EntrySubject, SplitSubject, entry_schema
from pp_r2r.validate.registry import CHECKS

__all__ = ["MIN_ENTRIES", "MAX_WORKERS", "usable", "worker_count", "check_entries"]

MIN_ENTRIES = 4000
"""``workers="auto"`` shares out only splits of at least this many entries: forking and
merging cost more than they save below it."""
MAX_WORKERS = 8

_SPLIT: SplitSubject | None = None
"""The split being checked, for the forked workers."""


def usable() -> bool:
    """Whether worker processes can be forked here (not on Windows)."""
    return "fork" in multiprocessing.get_all_start_methods()


def worker_count(workers: int | str, n_entries: int) -> int:
    """The processes for a split of ``n_entries``: ``workers``, or for ``"auto"`` one per core
    (at most :data:`MAX_WORKERS`) from :data:`MIN_ENTRIES` entries on, else 1.

    >>> worker_count(3, 10), worker_count("auto", 10)
    (3, 1)
    """
    if workers != "auto":
        return workers
    if n_entries < MIN_ENTRIES:
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(cores or 1, MAX_WORKERS))


def _check_registry() -> None:
    """No check may require the rules of an ``in_order`` check, which the workers cannot
    decide; an ``in_order`` check needs no graph (the main process loads none)."""
    entry = CHECKS["entry"]
    ordered = {r for c in entry if c.in_order for r in c.rules}
    bad = [c.name for c in entry if ordered.intersection(c.requires) or (c.in_order and c.graph)]
    if bad:
        raise AssertionError(f"entry checks {bad} break the rule of pp_r2r.validate.parallel")


def shares(entries: list, n: int) -> list[list[int]]:
    """The entry indices of each of ``n`` workers: whole scans, the largest first, each to the
    worker with the fewest entries so far (entries without a scan id go with the scan ``None``).

    >>> shares([{"scan": "a"}, {"scan": "b"}, {"scan": "a"}, 5], 2)
    [[0, 2], [1, 3]]
    """
    by_scan: dict = {}
    for i, e in enumerate(entries):
        scan = e.get("scan") if isinstance(e, dict) else None
        by_scan.setdefault(scan if isinstance(scan, str) else None, []).append(i)
    parts: list[list[int]] = [[] for _ in range(n)]
    for indices in sorted(by_scan.values(), key=len, reverse=True):
        min(parts, key=len).extend(indices)
    return [sorted(p) for p in parts]


def _outcomes(indices: list[int]) -> tuple[dict, list[str], int]:
    """Every check but the ``in_order`` ones of the entries ``indices``, the report left as it
    was. Returns, by entry, the problems of each check that reported some (``(position in the
    registry, problems)``); and the scans whose graphs were loaded, with their count."""
    split = _SPLIT
    run, entries, checks = split.run, split.entries, CHECKS["entry"]
    report = run.report
    problems, start, loaded, counted = report.problems, len(report.problems), set(run._graphs), \
        report.scans_checked
    out: dict[int, list] = {}
    for i in indices:
        s = EntrySubject(split, i, entries[i])
        failed = s.failed
        for pos, c in enumerate(checks):
            if not c.in_order and (not c.graph or s.graph is not None) and (
                not c.requires or failed.isdisjoint(c.requires)
            ):
                n = len(problems)
                s.current = c
                c.fn(s)
                if len(problems) > n:
                    out.setdefault(i, []).append((pos, problems[n:]))
    del problems[start:]
    new, report.scans_checked = report.scans_checked - counted, counted
    return out, sorted(set(run._graphs) - loaded), new


def _start() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to report


def check_entries(split: SplitSubject, workers: int) -> None:
    """Check every entry of ``split`` with ``workers`` processes (this one and ``workers - 1``
    forked ones), the report as one process makes it (the problems appended to the run's
    report in the same order)."""
    global _SPLIT
    _check_registry()
    run = split.run
    mine, *theirs = shares(split.entries, workers)
    _SPLIT = split
    try:
        with multiprocessing.get_context("fork").Pool(workers - 1, initializer=_start) as pool:
            pending = pool.map_async(_outcomes, theirs, chunksize=1)
            results = [_outcomes(mine), *pending.get()]
    finally:
        _SPLIT = None
    outcomes: dict[int, list] = {}
    for found, scans, counted in results:
        outcomes.update(found)
        run.report.scans_checked += counted
        for scan in scans:
            if scan not in run._graphs:
                run.load_quietly(scan)
    _merge(split, outcomes)


def _merge(split: SplitSubject, outcomes: dict[int, list]) -> None:
    """The problems found, entry by entry in the registry's order, with the ``in_order`` checks
    run here between them."""
    run, checks = split.run, CHECKS["entry"]
    ordered = [c for c in checks if c.in_order]
    problems = run.report.problems
    run.replaying = True  # prepare() finds the graphs loaded or reported already
    try:
        for i, e in enumerate(split.entries):
            s = EntrySubject(split, i, e)
            if i not in outcomes:  # every check passed: the schema's prepared the entry
                s.prepare()
                for c in ordered:
                    s.current = c
                    c.fn(s)
                continue
            found, failed = dict(outcomes[i]), s.failed
            for pos, c in enumerate(checks):
                if c.in_order:
                    if not c.requires or failed.isdisjoint(c.requires):
                        s.current = c
                        c.fn(s)
                elif pos in found:
                    problems.extend(found[pos])
                    failed.update(p.rule for p in found[pos])
                if c.fn is entry_schema and "schema" not in failed:
                    s.prepare()  # what the check does for a valid entry
    finally:
        run.replaying = False
