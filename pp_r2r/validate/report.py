"""What ``validate`` reports: the rules, a :class:`Problem` per violation, the
:class:`ValidationReport`, and the report as text (grouped by rule) or JSON."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from pp_r2r.errors import ValidationError
from pp_r2r.io.jsonio import dumps_meta, is_jsonl

__all__ = ["RULES", "GRAPH_RULES", "LENGTH_TOLERANCE", "Problem", "ValidationReport",
           "format_text", "format_json"]

LENGTH_TOLERANCE = 1e-6
"""Recorded and recomputed lengths (metres) this close are equal."""

RULES: dict[str, str] = {
    "missing_file": "a file the manifest lists, or manifest.json itself, is not there",
    "unreadable": "a file is not valid JSON (or JSON Lines, or gzip), or not an array",
    "schema": "a file or an entry breaks its JSON Schema",
    "schema_version": "the manifest names schemas other than the installed ones",
    "manifest": "the manifest contradicts itself (a file outside the directory, a split listed "
    "twice, format against the file name, r per scan against the radius setting)",
    "size": "a file's size is not the manifest's num_bytes",
    "checksum": "a file's SHA-256 is not the manifest's (config_sha256 not that of config, "
    "stats.json made from another manifest)",
    "count": "a count in the manifest is not the count in the files (sets_rejected too, for "
    "--deletions K >= 2)",
    "input_checksum": "a connectivity or annotation file given to validate is not the one the "
    "build read",
    "unknown_scan": "a scan has no connectivity file, or is not among the manifest's inputs",
    "duplicate_id": "an id occurs twice in a split file or a deletable-edge table",
    "id_clash": "a new id is also an input id",
    "id_scheme": "an id is not the manifest's id scheme applied to the original id and step "
    "(for K >= 2: the colexicographic rank of the steps, or the steps in a string id), or the "
    "manifest records another scheme than this pp_r2r's",
    "unknown_original": "the original id is not an input path of the split",
    "input_mismatch": "an episode or table record differs from its input annotation entry",
    "opa_mismatch": "the deletable-edge table and the split file disagree (for K >= 2: a "
    "qualifying set without its episode, an episode of a set the table lacks or rejects)",
    "table": "a deletable-edge record contradicts itself (a step along an edge the walk took "
    "before that is not edge_walked_before, or the reverse; for K >= 2: sets not every "
    "candidate set of K of its deletable steps in order, a per-step new_path_id that is not "
    "null)",
    "deletions": "an entry's perturbation does not have the form config.deletions K asks for: "
    "the singular form for K = 1, the plural form with K sorted, distinct steps for K >= 2 (a "
    "run of consecutive steps with config.consecutive)",
    "deleted_edge_not_on_path": "a deleted edge is not step t of the original path",
    "uses_deleted_edge": "the new path walks along a deleted edge",
    "endpoints": "the new path does not start and end where the original path does",
    "composition": "the path is not original[:t] + detour + original[m+1:], or the detour does "
    "not run from v_t to the rejoin node original[m], m > t (for K >= 2: the path is not the "
    "original with the detours spliced in, or the detours are not where the walk along it "
    "meets the deleted edges: the first deleted step, then the first deleted edge at or after "
    "the last rejoin index)",
    "walk": "a path is not a walk on the scan's graph",
    "deleted_edge_not_in_graph": "the deleted edge is not an edge of the scan's graph",
    "distance": "distance is not the length of the path",
    "detour_length": "detour_length is not the length of the detour",
    "detour_not_shortest": "the detour is not a shortest path from v_t to the rejoin node in the "
    "graph without the deleted edge (without all K deleted edges for K >= 2, where a detour "
    "along another deleted edge is none)",
    "rejoin_not_nearest": "the rejoin node is not the ground-truth policy's: for rejoin, another "
    "node of original[t+1..N] is nearer to v_t without the edge (Eq. 3; ties go to the "
    "earliest); for local-detour the rejoin index is not t+1; for replan it is not the goal "
    "(without all K deleted edges for K >= 2)",
    "policy": "an entry's perturbation.policy is not the manifest's config.gt_policy",
    "reachability": "a table verdict on whether the goal stays reachable contradicts the graph "
    "(of a step, or for K >= 2 of a set: from each cut point without all K edges), or an "
    "episode's deleted edges cut a cut point off the goal",
    "radius": "the manifest's radius rule does not hold, or r or nearest_alternative is wrong "
    "(for K >= 2: for some deleted step, nearest_alternatives[i])",
}
"""Every rule a :class:`Problem` can name, with what it means."""

GRAPH_RULES = frozenset(
    {"walk", "deleted_edge_not_in_graph", "distance", "detour_length", "detour_not_shortest",
     "rejoin_not_nearest", "reachability"}
)
"""Rules checked only with the connectivity graphs (``radius`` is checked more fully with them,
and they bring ``input_checksum`` and ``unknown_scan`` checks of their own)."""


@dataclass(frozen=True)
class Problem:
    """One violation: where it is, which rule it breaks, and how."""

    file: str
    """File relative to the dataset directory (or the path of an input file)."""
    rule: str
    """One of :data:`RULES`."""
    detail: str
    index: int | None = None
    """Index of the entry in its file (0-based; JSON Lines show it as ``line index + 1``)."""
    id: int | str | None = None
    """That entry's id (the value of :attr:`id_field`)."""
    field: str | None = None
    """The field, as a dotted path (``perturbation.detour[2]``), where one applies."""
    id_field: str = "path_id"

    def location(self) -> str:
        """``FILE: entry I (path_id X)``, ``FILE: line N (...)`` or ``FILE``.

        >>> Problem("R2R_val.json", "distance", "...", 3, 17).location()
        'R2R_val.json: entry 3 (path_id 17)'
        >>> Problem("rxr.jsonl", "walk", "...", 0).location()
        'rxr.jsonl: line 1'
        """
        where = self.file
        if self.index is not None:
            where += f": line {self.index + 1}" if is_jsonl(self.file) else f": entry {self.index}"
            if self.id is not None:
                where += f" ({self.id_field} {self.id})"
        return where

    def describe(self) -> str:
        """One line for a person: ``location: rule: detail``."""
        return f"{self.location()}: {self.rule}: {self.detail}"

    def to_dict(self) -> dict:
        return {"file": self.file, "index": self.index, "id": self.id, "id_field": self.id_field,
                "field": self.field, "rule": self.rule, "detail": self.detail}


@dataclass
class ValidationReport:
    """What :func:`pp_r2r.validate.validate_dataset` found."""

    directory: Path
    problems: list[Problem]
    files_checked: int = 0
    entries_checked: int = 0
    input_paths_checked: int = 0
    graph_checks: bool = False
    scans_checked: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def valid(self) -> bool:
        return not self.problems

    def rule_counts(self) -> dict[str, int]:
        """Problems per rule, in the order of :data:`RULES`."""
        counts = Counter(p.rule for p in self.problems)
        return {r: counts[r] for r in RULES if counts[r]}

    def by_rule(self) -> dict[str, list[Problem]]:
        """The problems of each rule, in the order of :data:`RULES` (each in report order)."""
        groups: dict[str, list[Problem]] = {r: [] for r in self.rule_counts()}
        for p in self.problems:
            groups[p.rule].append(p)
        return groups

    def summary(self) -> str:
        """``checked 9 files, 22981 episodes, 7189 input paths; graph checks on 90 scans``."""
        n = self.scans_checked
        graph = f"graph checks on {n} scan{'s' * (n != 1)}" if self.graph_checks else (
            "graph checks skipped")
        return (f"checked {self.files_checked} files, {self.entries_checked} episodes, "
                f"{self.input_paths_checked} input paths; {graph}")

    def to_dict(self) -> dict:
        return {
            "directory": str(self.directory),
            "valid": self.valid,
            "num_problems": len(self.problems),
            "rules": self.rule_counts(),
            "problems": [p.to_dict() for p in self.problems],
            "checked": {"files": self.files_checked, "episodes": self.entries_checked,
                        "input_paths": self.input_paths_checked,
                        "graph_checks": self.graph_checks, "scans": self.scans_checked},
            "notes": list(self.notes),
        }

    def raise_if_invalid(self) -> None:
        """Raise :class:`~pp_r2r.errors.ValidationError` if there is any problem."""
        if self.problems:
            n = len(self.problems)
            raise ValidationError(f"{n} problem{'s' * (n != 1)} found in {self.directory}")


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'s' * (n != 1)}"


def format_text(report: ValidationReport, limit: int | None = None) -> str:
    """The report for a person: the problems grouped by rule (a heading with the rule, its count
    and what it means, then one line per problem, at most ``limit`` of them), the notes, then a
    summary line. A valid report is the notes and the summary line.

    >>> r = ValidationReport(Path("out/x/1.0.0"), [Problem("manifest.json", "count", "a"),
    ...                                          Problem("manifest.json", "count", "b")])
    >>> print(format_text(r, limit=1), end="")
    count: 2 problems - a count in the manifest is not the count in the files (sets_rejected too, for --deletions K >= 2)
      manifest.json: a
      ... 1 more count problem not shown (--limit 1; --format json lists them all)
    out/x/1.0.0: 2 problems (count 2) - checked 0 files, 0 episodes, 0 input paths; graph checks skipped
    """  # noqa: E501
    lines = []
    for rule, problems in report.by_rule().items():
        lines.append(f"{rule}: {_plural(len(problems), 'problem')} - {RULES[rule]}")
        shown = problems if limit is None else problems[:limit]
        lines += [f"  {p.location()}: {p.detail}" for p in shown]
        if len(shown) < len(problems):
            lines.append(f"  ... {_plural(len(problems) - len(shown), f'more {rule} problem')} "
                         f"not shown (--limit {limit}; --format json lists them all)")
    lines += [f"note: {n}" for n in report.notes]
    if report.valid:
        lines.append(f"{report.directory}: valid - {report.summary()}")
    else:
        rules = ", ".join(f"{r} {c}" for r, c in report.rule_counts().items())
        lines.append(f"{report.directory}: {_plural(len(report.problems), 'problem')} ({rules}) - "
                     f"{report.summary()}")
    return "\n".join(lines) + "\n"


def format_json(report: ValidationReport) -> str:
    """The report for a program: indented JSON with sorted keys (see ``to_dict``); every
    problem, whatever limit the text report has."""
    return dumps_meta(report.to_dict()).decode()
