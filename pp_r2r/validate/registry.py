"""The registry of ``validate``'s checks, as a linter has one.

A check is a small function of one *subject* (the manifest, a split's deletable-edge table, one
record of it, a split file, one entry, the split's tallies after its entries, the dataset as a
whole), registered with :func:`check`: its scope, the rules it may report, the rules that must
have passed on the same subject before it runs (``requires``; a check that reads a detour's
length needs ``walk`` to have passed), and whether it needs the scan's graph. :func:`run_checks`
runs every check of a scope on a subject, in the order they were registered; a problem a check
reports marks its rule failed on that subject.

>>> import pp_r2r.validate  # registers every check
>>> [(c.name, c.rules, c.requires) for c in CHECKS["entry"] if c.name == "distance"]
[('distance', ('distance',), ('schema', 'walk'))]
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from pp_r2r.validate.report import RULES, Problem

__all__ = ["SCOPES", "Check", "CHECKS", "check", "run_checks", "Subject"]

SCOPES = {
    "manifest": "manifest.json, once",
    "table": "a split's deletable-edge table as a file",
    "record": "one record of a deletable-edge table (one input path)",
    "split": "a split file as a file",
    "entry": "one entry (episode) of a split file",
    "counts": "a split after its entries: coverage of the table, counts, input annotations",
    "dataset": "the dataset as a whole, at the end",
}
"""The scopes, in the order a run visits them, and what one subject of each is."""


@dataclass(frozen=True)
class Check:
    """One registered check."""

    name: str
    scope: str
    fn: Callable
    rules: tuple[str, ...]
    """The rules it may report."""
    requires: tuple[str, ...]
    """Rules that must not have failed on the same subject for it to run."""
    graph: bool
    """Whether it needs the scan's graph (``--connectivity``)."""
    in_order: bool = False
    """Whether it reads or changes what the split's earlier entries left (the ids seen, the
    episodes counted). With several processes (:mod:`pp_r2r.validate.parallel`) such a check
    runs in the main process, over the entries in order, and no other check may require its
    rules; every other check of an entry runs in a worker process."""

    @property
    def doc(self) -> str:
        """The first paragraph of the check's docstring: what it checks."""
        return " ".join((self.fn.__doc__ or "").strip().split("\n\n")[0].split())


CHECKS: dict[str, list[Check]] = {scope: [] for scope in SCOPES}


def check(scope: str, rules: tuple[str, ...] | str, requires: tuple[str, ...] = (),
          graph: bool = False, in_order: bool = False):
    """Register the decorated function as a check of ``scope`` that may report ``rules``."""
    rules = (rules,) if isinstance(rules, str) else tuple(rules)
    unknown = [r for r in (*rules, *requires) if r not in RULES]
    if scope not in SCOPES or unknown:
        raise ValueError(f"check of scope {scope!r} names unknown rules {unknown}")

    def register(fn):
        CHECKS[scope].append(Check(fn.__name__, scope, fn, rules, tuple(requires), graph,
                                   in_order))
        return fn

    return register


class Subject:
    """What one check looks at, and where its problems go.

    ``file``, ``index`` and ``id`` locate the problems; ``failed`` holds the rules reported on
    the subject so far; ``graph`` is the scan's graph
    (:class:`~pp_r2r.validate.graphs.ScanTools`) where the subject has one.
    """

    graph = None
    file = ""
    index = None
    id = None
    id_field = "path_id"

    def __init__(self, run):
        self.run = run
        self.failed: set[str] = set()
        self.current: Check | None = None

    def runs(self, c: Check) -> bool:
        """Whether check ``c`` runs on this subject (its graph and its required rules)."""
        return (not c.graph or self.graph is not None) and not self.failed.intersection(
            c.requires)

    def add(self, rule: str, detail: str, field: str | None = None, **where) -> None:
        """Report a problem of ``rule`` (one of the running check's rules) on this subject;
        ``where`` overrides ``file``, ``index``, ``id`` or ``id_field``."""
        if self.current is not None and rule not in self.current.rules:
            raise AssertionError(f"check {self.current.name} reports {rule}, not one of its "
                                 f"rules {self.current.rules}")
        self.failed.add(rule)
        self.run.report.problems.append(
            Problem(where.get("file", self.file), rule, detail, where.get("index", self.index),
                    where.get("id", self.id), field, where.get("id_field", self.id_field)))


def run_checks(scope: str, subject: Subject) -> Subject:
    """Run every check of ``scope`` that runs on ``subject``, in registration order."""
    failed = subject.failed
    for c in CHECKS[scope]:
        # Subject.runs, written out: this loop runs some 25 checks on every entry
        if (not c.graph or subject.graph is not None) and (
            not c.requires or failed.isdisjoint(c.requires)
        ):
            subject.current = c
            c.fn(subject)
    subject.current = None
    return subject
