"""What one run of ``validate`` knows: the dataset directory, what its manifest says (id field,
id scheme, K, radius, policy), the splits and their tables, and the scans' graphs, with the
computations on them that the checks share (:mod:`pp_r2r.validate.graphs`)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pp_r2r.core.ids import new_id
from pp_r2r.errors import ConnectivityError, InputError
from pp_r2r.io.connectivity import ConnectivityStore, connectivity_path
from pp_r2r.io.jsonio import read_entries
from pp_r2r.io.names import is_id_shaped, name_problem
from pp_r2r.validate.graphs import ScanTools
from pp_r2r.validate.registry import Subject
from pp_r2r.validate.report import Problem, ValidationReport

__all__ = ["UNKNOWN", "Run", "SplitState", "is_number", "fmt", "safe_relative",
           "leads_out"]

UNKNOWN = object()
"""A radius the manifest does not make known."""


def is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def fmt(x) -> str:
    """A length for a person: ``5``, ``1.414214``.

    >>> fmt(5.0), fmt(2 ** 0.5), fmt(None)
    ('5', '1.414214', 'None')
    """
    if not is_number(x):
        return repr(x)
    return f"{x:.6f}".rstrip("0").rstrip(".")


def safe_relative(name) -> bool:
    """Whether ``name`` is a relative path that stays inside the directory: the one rule of
    :func:`pp_r2r.io.names.name_problem` (sub-folders allowed), which every command applies.

    >>> safe_relative("R2R_val.json"), safe_relative("../x.json"), safe_relative("/x")
    (True, False, False)
    >>> safe_relative("deletable_edges/R2R_val.json"), safe_relative("a" + chr(0))
    (True, False)
    """
    return name_problem(name, subfolders=True) is None


def leads_out(directory: Path, rel: str) -> str | None:
    """Where ``directory / rel`` leads when a symbolic link takes it out of ``directory``
    (``None`` when it stays inside): such a file is reported, never read."""
    real, base = (directory / rel).resolve(), directory.resolve()
    return None if base in real.parents else str(real)


@dataclass
class SplitState:
    """One split as the run reads it."""

    name: str
    file: str
    table_file: str | None
    record: dict | None
    """The manifest's ``splits[k]`` (``None`` without a usable manifest)."""
    position: int | None
    table: list | None = None
    table_valid: list[bool] | None = None
    table_index: dict | None = None
    """Input id -> index of its first record in the table."""
    table_count: Counter = field(default_factory=Counter)
    """Input id -> number of records (more than one when the input repeats an id)."""
    episodes: Counter = field(default_factory=Counter)
    """``(original id, steps)`` -> number of episodes in the split file."""
    views: dict = field(default_factory=dict)
    """Record index -> its :class:`~pp_r2r.validate.tables.RecordView` (made once)."""

    def table_path(self, oid):
        """The path of the table's (valid) record of input id ``oid``, or ``None``."""
        k = (self.table_index or {}).get(oid)
        return self.table[k]["path"] if k is not None and self.table_valid[k] else None


class Run(Subject):
    """One run of ``validate``: the dataset, what the manifest makes known, and the graphs.

    As a :class:`~pp_r2r.validate.registry.Subject` it is that of the ``manifest`` and
    ``dataset`` scopes.
    """

    file = "manifest.json"

    def __init__(self, directory: Path, store: ConnectivityStore | None,
                 annotations: Path | None):
        super().__init__(self)
        self.dir = directory
        self.store = store
        self.annotations = annotations
        self.report = ValidationReport(directory, [], graph_checks=store is not None)
        self.manifest: dict | None = None
        self.manifest_sha256: str | None = None
        self.id_field = "path_id"
        self.path_field = "planner_path"
        """NDH: the manifest's ``config.path_field`` (the path an input entry's table record
        holds)."""
        self.radius_mode: Any = UNKNOWN
        self.gt_policy: str | None = "rejoin"
        """The manifest's ``config.gt_policy`` (``rejoin`` when absent; ``None`` when it is
        not a policy, and the schema says so: the rejoin node is then not checked)."""
        self.deletions: int | None = None
        """The manifest's ``config.deletions`` K (1 when absent; ``None`` without a usable
        manifest or config, when each entry and table record is read in its own form)."""
        self.consecutive = False
        self.radius_per_scan: dict | None = None
        self.manifest_scans: dict[str, dict] | None = None
        self.splits: list[SplitState] = []
        self.input_ids: set = set()
        self.listed: set[str] = {"manifest.json", "stats.json"}
        self._graphs: dict[str, ScanTools | None] = {}
        self.workers: int | str = 1
        """Processes (:mod:`pp_r2r.validate.parallel`)."""
        self.reporting = True
        """Whether :meth:`graph` reports what loading a scan's graph found: a worker process
        reports nothing; the main process does, at the scan's first use in the run's order."""
        self._found: dict[str, tuple[list[Problem], bool]] = {}
        """Scan -> what loading its graph found, and whether it loaded, until it is reported."""

    @property
    def original_key(self) -> str:
        """The field holding an episode's original id."""
        return "original_path_id" if self.id_field == "path_id" else f"original_{self.id_field}"

    def problem(self, file: str, rule: str, detail: str, index=None, id=None, field=None,
                id_field: str | None = None) -> None:
        """Report a problem found outside any check (reading files, loading graphs)."""
        self.report.problems.append(
            Problem(file, rule, detail, index, id, field, id_field or self.id_field))

    def is_multi(self, rec: dict) -> bool:
        """Whether a deletable-edge record is of a ``--deletions K >= 2`` build (with ``sets``):
        by the manifest's K, or without one by the record itself."""
        return "sets" in rec if self.deletions is None else self.deletions >= 2

    @staticmethod
    def new_id(original, steps: tuple[int, ...]):
        """The id scheme's id for ``original`` and ``steps`` (:func:`pp_r2r.core.ids.new_id`),
        ``None`` where the scheme numbers none (an id or a step out of its range)."""
        try:
            return new_id(original, steps)
        except (ValueError, TypeError):
            return None

    def read_array(self, rel: str, sub: Subject) -> list | None:
        """The JSON array in ``rel``; ``None`` (reported as ``unreadable`` on ``sub``) if not."""
        try:
            return read_entries(self.dir / rel)
        except InputError as err:
            sub.add("unreadable", str(err).removeprefix(f"{self.dir / rel}: "))
            return None

    def expected_radius(self, scan):
        """The manifest's ``r`` for ``scan``: a float, ``None`` (no rule), or ``UNKNOWN``."""
        mode = self.radius_mode
        if mode is UNKNOWN or mode == "none":
            return None if mode == "none" else UNKNOWN
        if is_number(mode):
            return float(mode)
        if isinstance(self.radius_per_scan, dict) and is_number(self.radius_per_scan.get(scan)):
            return self.radius_per_scan[scan]
        return UNKNOWN

    # -- the graphs

    def graph(self, scan) -> ScanTools | None:
        """The scan's graph, or ``None`` (reported once) when there is none to check against."""
        if self.store is None or not is_id_shaped(scan):
            return None  # a scan id of another shape is the schema's to report
        if scan not in self._graphs:
            start = len(self.report.problems)
            self.adopt(scan, self._load_graph(scan), self.report.problems[start:])
            del self.report.problems[start:]
        if self.reporting and scan in self._found:
            problems, loaded = self._found.pop(scan)
            self.report.problems += problems
            self.report.scans_checked += loaded
        return self._graphs.get(scan)

    def adopt(self, scan: str, graph: ScanTools | None, problems: list[Problem]) -> None:
        """Take the graph of ``scan`` (``None``: none to check against), loaded here or by a
        worker process, and what loading it found, reported at the scan's first use."""
        self._graphs[scan] = graph
        self._found[scan] = problems, graph is not None

    def _load_graph(self, scan: str) -> ScanTools | None:
        path = connectivity_path(self.store.directory, scan)
        if not path.is_file():
            self.problem(str(path), "unknown_scan", f"scan {scan}: no {path.name} in "
                         f"{self.store.directory} - its graph checks are skipped")
            return None
        try:
            G = self.store.graph(scan)
        except ConnectivityError as err:
            self.problem(str(path), "unreadable", str(err))
            return None
        f = next(f for f in self.store.files if f.scan == scan)
        rec = (self.manifest_scans or {}).get(scan)
        if isinstance(rec, dict) and (rec.get("sha256"), rec.get("num_bytes")) != (
            f.sha256, f.num_bytes
        ):
            self.problem(str(path), "input_checksum",
                         f"scan {scan}: {f.num_bytes} bytes, SHA-256 {f.sha256}, but the build "
                         f"read {rec.get('num_bytes')} bytes, SHA-256 {rec.get('sha256')} - "
                         "pass the connectivity folder the dataset was built from")
        return ScanTools(G)
