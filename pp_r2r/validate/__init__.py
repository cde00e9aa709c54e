"""Check a built PP-R2R dataset directory: schemas, checksums, counts and the invariants of
Algorithm 1 and Eq. 2-3, every problem at once.

:func:`validate_dataset` reads ``OUT/NAME/VERSION/`` and returns a :class:`ValidationReport`, a
list of :class:`Problem` records (file, entry index and id, field, rule, detail); it never
stops at the first one. :func:`format_text` and :func:`format_json` render a report for a
person and for a program.

What is checked
---------------
* Every file against its JSON Schema (``schemas/``, draft 2020-12, with the ``jsonschema``
  library): ``manifest.json``, each split file entry by entry, each deletable-edge table, and
  ``stats.json`` when it is there (it must also come from this very manifest). The manifest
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
  exactly :func:`pp_r2r.core.perturb.deletion_sets` of its deletable steps, each with its verdict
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
  :data:`pp_r2r.core.perturb.LENGTH_TOL` go to the earliest), for ``local-detour`` the first
  admissible index (``t + 1`` on a simple path), for ``replan`` the goal ``N``; each entry's
  ``perturbation.policy``, where present, is the manifest's; ``nearest_alternative`` is recomputed
  from the positions; ``r`` per scan is the mean or median edge length the manifest claims;
  and every verdict of the table (deletable, ``goal_unreachable``, ``outside_radius``) is
  Algorithm 1's, recomputed from the bridges of the graph. The connectivity files must be those
  the build read (same SHA-256).
* With the input annotation files (``annotations=``): they are those the build read, the table
  lists exactly their paths, and each episode keeps every field of its input entry.

Rules
-----
Each problem names one rule of :data:`RULES`; the names are stable identifiers, and
:data:`GRAPH_RULES` are those that need the graphs. Recorded and recomputed lengths are equal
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

import hashlib
import math
import statistics
from collections import Counter
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path, PurePosixPath
from typing import Any

import jsonschema
import networkx as nx
import orjson
import referencing
import referencing.jsonschema

from pp_r2r.io.connectivity import ConnectivityStore, connectivity_path
from pp_r2r.core.entry import Detour, splice
from pp_r2r.errors import ConnectivityError, InputError, ValidationError
from pp_r2r.io.jsonio import dumps_meta, is_gzip, is_jsonl, read_entries
from pp_r2r.core.perturb import LENGTH_TOL, POLICIES, deletion_sets
from pp_r2r.io.schemas import schema_dir

__all__ = [
    "RULES",
    "GRAPH_RULES",
    "LENGTH_TOLERANCE",
    "Problem",
    "ValidationReport",
    "validate_dataset",
    "format_text",
    "format_json",
]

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
    "(for K >= 2: the colexicographic rank of the steps, or the steps in a string id)",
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

_SKIP_SINGLE = "single_viewpoint"
_SKIP_NONE_DELETABLE = "no_deletable_step"
_SKIP_NO_SET = "no_deletion_set"
_ADDED = ("original_path_id", "original_path", "original_distance", "perturbation")
_DEFAULT_SCHEME = (10**12, 1000)
_UNKNOWN = object()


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
        """``FILE: entry I (path_id X)``, ``FILE: line N (...)`` or ``FILE``."""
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
    """What :func:`validate_dataset` found."""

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


def format_text(report: ValidationReport) -> str:
    """The report for a person: one line per problem, the notes, then a summary line."""
    lines = [p.describe() for p in report.problems]
    lines += [f"note: {n}" for n in report.notes]
    if report.valid:
        lines.append(f"{report.directory}: valid - {report.summary()}")
    else:
        n = len(report.problems)
        rules = ", ".join(f"{r} {c}" for r, c in report.rule_counts().items())
        lines.append(f"{report.directory}: {n} problem{'s' * (n != 1)} ({rules}) - "
                     f"{report.summary()}")
    return "\n".join(lines) + "\n"


def format_json(report: ValidationReport) -> str:
    """The report for a program: indented JSON with sorted keys (see ``to_dict``)."""
    return dumps_meta(report.to_dict()).decode()


def validate_dataset(
    directory: str | Path,
    *,
    connectivity: str | Path | None = None,
    annotations: str | Path | None = None,
) -> ValidationReport:
    """Check a dataset directory written by :func:`pp_r2r.build.build_dataset`.

    Parameters
    ----------
    directory : path
        ``OUT/NAME/VERSION``, the folder holding ``manifest.json``.
    connectivity : path, optional
        Folder of ``{scan}_connectivity.json``: enables the graph checks (:data:`GRAPH_RULES`).
    annotations : path, optional
        Folder holding the input annotation files the manifest names: checks the dataset
        against them (files not there are skipped, with a note).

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
    Linear in the size of the dataset, plus one Dijkstra search per episode, cut off at the
    length of its detour (the nodes nearer than that are all Eq. 3 needs).
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise InputError(f"{directory}: not a folder - pass a dataset directory OUT/NAME/VERSION")
    store = ConnectivityStore(connectivity) if connectivity is not None else None
    if annotations is not None and not Path(annotations).is_dir():
        raise InputError(f"annotation folder {annotations} does not exist or is not a folder")
    checker = _Checker(directory, store, Path(annotations) if annotations is not None else None)
    checker.run()
    return checker.report


# --- schemas -----------------------------------------------------------------------------------


class _NotInlinable(Exception):
    pass


def _inline_local_refs(schema: dict) -> dict:
    """``schema`` with each ``{"$ref": "#/$defs/NAME", ...}`` replaced by NAME's keywords.

    The same constraints, resolved once instead of at every instance. Only plain local
    references are inlined; a schema with anything else (a reference to another file, dynamic
    references, anchors, embedded ``$id``, ``unevaluated*``) raises :class:`_NotInlinable` and is
    used as it is.

    >>> s = {"$defs": {"vp": {"type": "string"}}, "items": {"$ref": "#/$defs/vp", "minLength": 1}}
    >>> _inline_local_refs(s)
    {'items': {'type': 'string', 'minLength': 1}}
    """
    defs = schema.get("$defs", {})
    rest = orjson.dumps({k: v for k, v in schema.items() if k != "$id"}).decode()
    for word in ("$id", "$dynamicRef", "$recursiveRef", "$anchor", "$dynamicAnchor",
                 "unevaluatedProperties", "unevaluatedItems"):
        if f'"{word}"' in rest:
            raise _NotInlinable(word)

    def walk(node, depth):
        if depth > 16:
            raise _NotInlinable("reference cycle")
        if isinstance(node, list):
            return [walk(x, depth) for x in node]
        if not isinstance(node, dict):
            return node
        out = {k: walk(v, depth) for k, v in node.items() if not (depth == 0 and k == "$defs")}
        ref = out.pop("$ref", None)
        if ref is None:
            return out
        if not (isinstance(ref, str) and ref.startswith("#/$defs/") and ref[8:] in defs):
            raise _NotInlinable(f"reference {ref!r}")
        target = walk(defs[ref[8:]], depth + 1)
        if not isinstance(target, dict) or set(target) & set(out):
            return {"allOf": [target, out]}
        return {**target, **out}

    return walk(schema, 0)


_PLAIN = jsonschema.Draft202012Validator.VALIDATORS


_SCALARS = (str, int)  # floats rarely repeat


def _passes(validator, schema, instance) -> bool:
    """Whether ``instance`` satisfies ``schema``: jsonschema's own keyword functions, run
    without building a sub-validator for every value (valid only on a schema without
    references, which :func:`_inline_local_refs` makes). The verdict on a string or integer
    is remembered per schema: viewpoint ids recur in every path of a scan."""
    if schema is True or schema is False:
        return schema
    if type(instance) in _SCALARS:
        key = (id(schema), type(instance), instance)
        hit = _SCALAR_VERDICTS.get(key)
        if hit is None or hit[0] is not schema:
            hit = _SCALAR_VERDICTS[key] = (schema, _run_keywords(validator, schema, instance))
        return hit[1]
    return _run_keywords(validator, schema, instance)


_SCALAR_VERDICTS: dict = {}
"""``(id(subschema), type, value) -> (subschema, verdict)``; holding the subschema keeps its id
from being reused for another one."""


def _run_keywords(validator, schema, instance) -> bool:
    keywords = validator.VALIDATORS
    for k, v in schema.items():
        fn = keywords.get(k)
        if fn is not None:
            for _ in fn(validator, v, instance, schema) or ():
                return False
    return True


# A value that passes gets no error; one that fails goes through jsonschema's own keyword
# function, so the errors (messages, paths) are exactly jsonschema's.


def _items(validator, items, instance, schema):
    if validator.is_type(instance, "array"):
        prefix = len(schema.get("prefixItems", ()))
        if all(_passes(validator, items, x) for x in instance[prefix:]):
            return
    yield from _PLAIN["items"](validator, items, instance, schema)


def _properties(validator, properties, instance, schema):
    if not validator.is_type(instance, "object"):
        return
    failing = {name: sub for name, sub in properties.items()
               if name in instance and not _passes(validator, sub, instance[name])}
    if failing:
        yield from _PLAIN["properties"](validator, failing, instance, schema)


def _one_of(validator, subschemas, instance, schema):
    if sum(_passes(validator, s, instance) for s in subschemas) == 1:
        return
    yield from _PLAIN["oneOf"](validator, subschemas, instance, schema)


_FastValidator = jsonschema.validators.extend(
    jsonschema.Draft202012Validator,
    {"items": _items, "properties": _properties, "oneOf": _one_of},
)


@cache
def _schemas() -> dict[str, dict]:
    """Every ``schemas/*.schema.json`` of this installation, by name (``entry``, ...)."""
    return {
        p.name.removesuffix(".schema.json"): orjson.loads(p.read_bytes())
        for p in sorted(schema_dir().glob("*.schema.json"))
    }


@cache
def _validator(name: str):
    """A draft 2020-12 validator for ``schemas/{name}.schema.json`` (refs to the others resolve)."""
    schemas = _schemas()
    if name not in schemas:
        raise RuntimeError(f"{name}.schema.json is not in {schema_dir()}: a broken installation")
    schema = schemas[name]
    checker = jsonschema.Draft202012Validator.FORMAT_CHECKER
    try:
        return _FastValidator(_inline_local_refs(schema), format_checker=checker)
    except _NotInlinable:
        registry = referencing.Registry().with_resources(
            (s["$id"], referencing.Resource.from_contents(s, referencing.jsonschema.DRAFT202012))
            for s in schemas.values() if isinstance(s.get("$id"), str)
        )
        return jsonschema.Draft202012Validator(schema, registry=registry, format_checker=checker)


# --- small helpers -----------------------------------------------------------------------------


def _dotted(path) -> str | None:
    """``['perturbation', 'detour', 2]`` -> ``perturbation.detour[2]``."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or None


def _short(text: str, limit: int = 200) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _fmt(x) -> str:
    """A length for a person: ``5``, ``1.414214``.

    >>> _fmt(5.0), _fmt(2 ** 0.5), _fmt(None)
    ('5', '1.414214', 'None')
    """
    if not _is_number(x):
        return repr(x)
    return f"{x:.6f}".rstrip("0").rstrip(".")


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _is_id(x) -> bool:
    return (isinstance(x, int) and not isinstance(x, bool)) or (isinstance(x, str) and x != "")


def _file_digest(path: Path) -> tuple[int, str]:
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            h.update(chunk)
            size += len(chunk)
    return size, h.hexdigest()


def _safe_relative(name) -> bool:
    """Whether ``name`` is a relative path that stays inside the directory."""
    if not isinstance(name, str) or not name or "\\" in name:
        return False
    p = PurePosixPath(name)
    return not p.is_absolute() and ".." not in p.parts and name == str(p)


def _table_name(split_file: str) -> str:
    stem = split_file.removesuffix(".gz").removesuffix(".jsonl").removesuffix(".json")
    return f"deletable_edges/{stem}.json"


def _walk_problem(G: nx.Graph, path) -> tuple[int, str] | None:
    """``(index, why)`` of the first place ``path`` leaves the graph, or ``None``."""
    scan = G.graph.get("scan")
    for k, vp in enumerate(path):
        if vp not in G:
            what = "an excluded" if vp in G.graph.get("excluded", ()) else "not a"
            return k, f"{vp} is {what} viewpoint of scan {scan}"
    for k in range(1, len(path)):
        if not G.has_edge(path[k - 1], path[k]):
            return k, f"{path[k]} is not a navigable neighbour of {path[k - 1]} in scan {scan}"
    return None


def _check_walks(G: nx.Graph, walks: dict, add) -> dict[str, bool]:
    """``walk``: each of ``walks`` (field name -> path) is a walk on ``G``; which ones are."""
    ok = {}
    for name, p in walks.items():
        bad = _walk_problem(G, p)
        ok[name] = bad is None
        if bad is not None:
            add("walk", f"{name}[{bad[0]}]: {bad[1]}", f"{name}[{bad[0]}]")
    return ok


def _length(G: nx.Graph, path) -> float:
    return math.fsum(G[a][b].get("weight", 1) for a, b in zip(path, path[1:]))


def _nearest_alternative(G: nx.Graph, u, v) -> float | None:
    """Distance from ``v`` to the nearest neighbour of ``u`` other than ``v`` (positions)."""
    pv = G.nodes[v]["position"]
    d = [math.dist(G.nodes[n]["position"], pv) for n in G[u] if n != v]
    return min(d) if d else None


# --- the checker -------------------------------------------------------------------------------


@dataclass
class _Split:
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
    """``(original id, step)`` -> number of episodes in the split file (``(original id,
    steps)`` for a ``--deletions K`` build)."""
    _sets: dict = field(default_factory=dict)

    def sets_of(self, k: int) -> dict:
        """Steps -> set of table record ``k``'s ``sets`` (the first, if one is listed twice)."""
        if k not in self._sets:
            by = self._sets[k] = {}
            for x in self.table[k].get("sets") or ():
                by.setdefault(tuple(x["steps"]), x)
        return self._sets[k]


class _Checker:
    def __init__(self, directory: Path, store: ConnectivityStore | None, annotations: Path | None):
        self.dir = directory
        self.store = store
        self.annotations = annotations
        self.report = ValidationReport(directory, [], graph_checks=store is not None)
        self.manifest: dict | None = None
        self.manifest_sha256: str | None = None
        self.id_field = "path_id"
        self.scheme = _DEFAULT_SCHEME
        self.radius_mode: Any = _UNKNOWN
        self.gt_policy: str | None = "rejoin"
        """The manifest's ``config.gt_policy`` (``rejoin`` when absent; ``None`` when it is
        not a policy, and the schema says so: the rejoin node is then not checked)."""
        self.deletions: int | None = None
        """The manifest's ``config.deletions`` K (1 when absent; ``None`` without a usable
        manifest or config, when each entry and table record is read in its own form)."""
        self.consecutive = False
        """The manifest's ``config.consecutive`` (false when absent)."""
        self.radius_per_scan: dict | None = None
        self.manifest_scans: dict[str, dict] | None = None
        self.input_ids: set = set()
        self._graphs: dict[str, nx.Graph | None] = {}
        self._bridges: dict[str, set] = {}
        self._components: dict[tuple, set] = {}
        self._sets_reached: dict[tuple, int | None] = {}
        self._listed: set[str] = {"manifest.json", "stats.json"}

    @property
    def original_key(self) -> str:
        """The field holding an episode's original id."""
        return "original_path_id" if self.id_field == "path_id" else f"original_{self.id_field}"

    def new_id(self, original, step):
        """The id scheme: ``offset + original * stride + step``, or ``"{original}-p{step}"``.

        ``step`` is a step, or the tuple of steps of a ``--deletions K`` episode: an integer
        id then adds their colexicographic rank ``sum(C(t_i, i))`` (the step itself for one),
        a string id lists them, ``"{original}-p{t_1}-{t_2}"``.
        """
        if isinstance(step, tuple):
            if isinstance(original, str):
                return f"{original}-p" + "-".join(map(str, step))
            step = sum(math.comb(t, i) for i, t in enumerate(sorted(step), 1))
        if isinstance(original, int) and not isinstance(original, bool):
            offset, stride = self.scheme
            return offset + original * stride + step
        if isinstance(original, str):
            return f"{original}-p{step}"
        return None

    def is_multi(self, rec: dict) -> bool:
        """Whether a deletable-edge record is of a ``--deletions K >= 2`` build (with ``sets``):
        by the manifest's K, or without one by the record itself."""
        if self.deletions is None:
            return "sets" in rec
        return self.deletions >= 2

    # -- plumbing

    def add(self, file: str, rule: str, detail: str, index=None, id=None, field=None,
            id_field: str | None = None) -> None:
        assert rule in RULES, rule
        self.report.problems.append(
            Problem(file, rule, detail, index, id, field, id_field or self.id_field))

    def schema_errors(self, name: str, instance, file: str, index=None, id=None) -> int:
        """Report each schema error of ``instance``; the number reported."""
        n = 0
        for err in _validator(name).iter_errors(instance):
            path = _dotted(err.absolute_path)
            self.add(file, "schema", f"{path or 'top level'}: {_short(err.message)}", index, id,
                     path)
            n += 1
        return n

    def check_file(self, rel: str, expected: dict | None, where: str | None) -> bool:
        """Presence, size and SHA-256 of ``rel`` against the manifest's ``expected``."""
        self._listed.add(rel)
        path = self.dir / rel
        if not path.is_file():
            listed = f" (manifest.json lists it at {where})" if where else ""
            self.add(rel, "missing_file", f"{rel} is not in the dataset directory{listed}")
            return False
        self.report.files_checked += 1
        if not isinstance(expected, dict):
            return True
        size, sha = _file_digest(path)
        if _is_number(expected.get("num_bytes")) and size != expected["num_bytes"]:
            self.add(rel, "size", f"{size} bytes, but manifest.json says {expected['num_bytes']}",
                     field=f"{where}.num_bytes")
        if isinstance(expected.get("sha256"), str) and sha != expected["sha256"]:
            self.add(rel, "checksum", f"SHA-256 is {sha}, but manifest.json says "
                     f"{expected['sha256']}", field=f"{where}.sha256")
        return True

    def read_array(self, rel: str) -> list | None:
        try:
            return read_entries(self.dir / rel)
        except InputError as err:
            detail, prefix = str(err), f"{self.dir / rel}: "
            self.add(rel, "unreadable", detail.removeprefix(prefix))
            return None

    def graph(self, scan) -> nx.Graph | None:
        """The scan's graph, or ``None`` (reported once) when there is none to check against."""
        if self.store is None or not isinstance(scan, str):
            return None
        if scan in self._graphs:
            return self._graphs[scan]
        G = None
        path = connectivity_path(self.store.directory, scan)
        if not path.is_file():
            self.add(str(path), "unknown_scan", f"scan {scan}: no {path.name} in "
                     f"{self.store.directory} - its graph checks are skipped")
        else:
            try:
                G = self.store.graph(scan)
            except ConnectivityError as err:
                self.add(str(path), "unreadable", str(err))
        if G is not None:
            self.report.scans_checked += 1
            f = next(f for f in self.store.files if f.scan == scan)
            rec = (self.manifest_scans or {}).get(scan)
            if isinstance(rec, dict) and (rec.get("sha256"), rec.get("num_bytes")) != (
                f.sha256, f.num_bytes
            ):
                self.add(str(path), "input_checksum",
                         f"scan {scan}: {f.num_bytes} bytes, SHA-256 {f.sha256}, but the build "
                         f"read {rec.get('num_bytes')} bytes, SHA-256 {rec.get('sha256')} - "
                         "pass the connectivity folder the dataset was built from")
        self._graphs[scan] = G
        return G

    def expected_radius(self, scan):
        """The manifest's ``r`` for ``scan``: a float, ``None`` (no rule), or ``_UNKNOWN``."""
        mode = self.radius_mode
        if mode is _UNKNOWN:
            return _UNKNOWN
        if mode == "none":
            return None
        if _is_number(mode):
            return float(mode)
        if isinstance(self.radius_per_scan, dict) and _is_number(self.radius_per_scan.get(scan)):
            return self.radius_per_scan[scan]
        return _UNKNOWN

    def reachable(self, scan: str, G: nx.Graph, u, v, goal) -> bool:
        """Whether ``goal`` is reachable from ``u`` in ``G`` without edge ``(u, v)``.

        The path from ``u`` to ``goal`` is a walk on ``G``, so only a bridge can cut them apart.
        """
        if goal == u:
            return True
        if scan not in self._bridges:
            self._bridges[scan] = {frozenset(e) for e in nx.bridges(G)}
        if frozenset((u, v)) not in self._bridges[scan]:
            return True
        key = (scan, u, v)
        if key not in self._components:
            seen, stack = {u}, [u]
            while stack:
                x = stack.pop()
                for y in G[x]:
                    if y not in seen and {x, y} != {u, v}:
                        seen.add(y)
                        stack.append(y)
            self._components[key] = seen
        return goal in self._components[key]

    def unreached(self, scan: str, G: nx.Graph, path, steps: tuple) -> int | None:
        """The first step ``t`` of ``steps`` (from the end) whose cut point ``path[t]`` cannot
        reach the goal in ``G`` without the edges of all ``steps``; ``None`` when every one can.

        The nodes known to reach the goal grow backwards along the path (an edge of it that is
        not cut leads on to them) and with every search: a search from a cut point stops at
        the first of them it meets, which is usually a few edges away.
        """
        key = (scan, tuple(path), steps)
        if key in self._sets_reached:
            return self._sets_reached[key]
        cut = set()
        for t in steps:
            cut.add((path[t], path[t + 1]))
            cut.add((path[t + 1], path[t]))
        need, known, bad = set(steps), {path[-1]}, None
        for j in range(len(path) - 2, -1, -1):
            a = path[j]
            if a in known:
                continue
            if (a, path[j + 1]) not in cut and path[j + 1] in known:
                known.add(a)
            elif j in need:
                seen, stack, found = {a}, [a], False
                while stack and not found:
                    x = stack.pop()
                    for y in G[x]:
                        if y in seen or (x, y) in cut:
                            continue
                        if y in known:
                            found = True
                            break
                        seen.add(y)
                        stack.append(y)
                if not found:
                    bad = j
                    break
                known |= seen
        self._sets_reached[key] = bad
        return bad

    # -- the run

    def run(self) -> None:
        splits = self.check_manifest()
        for sp in splits:
            self.load_table(sp)
            self.input_ids.update(sp.table_index or ())
        for sp in splits:
            self.check_split(sp)
        self.check_radius_per_scan()
        self.check_stats()
        self.final_notes()

    # -- the manifest

    def check_manifest(self) -> list[_Split]:
        path = self.dir / "manifest.json"
        if not path.is_file():
            self.add("manifest.json", "missing_file",
                     "manifest.json is not there - is this a dataset directory OUT/NAME/VERSION, "
                     "and did its build finish?")
            return self.discover_splits()
        self.report.files_checked += 1
        raw = path.read_bytes()
        self.manifest_sha256 = hashlib.sha256(raw).hexdigest()
        try:
            m = orjson.loads(raw)
        except orjson.JSONDecodeError as err:
            self.add("manifest.json", "unreadable", f"not valid JSON ({err})")
            return self.discover_splits()
        if not isinstance(m, dict):
            self.add("manifest.json", "unreadable",
                     f"top level is a {type(m).__name__}, expected an object")
            return self.discover_splits()
        self.manifest = m
        self.schema_errors("manifest", m, "manifest.json")
        for key, name in (("schema", "manifest"), ("entry_schema", "entry")):
            want = _schemas()[name].get("$id")
            if key in m and m[key] != want:
                self.add("manifest.json", "schema_version",
                         f"names {name} schema {m[key]!r}, this pp_r2r has {want!r}", field=key)
        want = _schemas()["manifest"].get("schema_version")
        if "schema_version" in m and m["schema_version"] != want:
            self.add("manifest.json", "schema_version",
                     f"schema_version is {m['schema_version']!r}, this pp_r2r's schemas are "
                     f"{want!r} - validate with a pp_r2r of that schema version",
                     field="schema_version")

        config = m.get("config")
        if isinstance(config, dict):
            got = hashlib.sha256(dumps_meta(config)).hexdigest()
            if isinstance(m.get("config_sha256"), str) and got != m["config_sha256"]:
                self.add("manifest.json", "checksum",
                         f"config_sha256 is {m['config_sha256']}, but config hashes to {got}",
                         field="config_sha256")
            scheme = config.get("id_scheme")
            if isinstance(scheme, dict) and all(
                isinstance(scheme.get(k), int) and not isinstance(scheme.get(k), bool)
                for k in ("offset", "stride")
            ):
                self.scheme = (scheme["offset"], scheme["stride"])
            if isinstance(config.get("id_field"), str) and config["id_field"]:
                self.id_field = config["id_field"]
            policy = config.get("gt_policy", "rejoin")
            self.gt_policy = policy if policy in POLICIES else None
            k = config.get("deletions", 1)
            if isinstance(k, int) and not isinstance(k, bool) and k >= 1:
                self.deletions = k
            self.consecutive = config.get("consecutive", False) is True
            radius = config.get("radius")
            if radius in ("none", "mean", "median") or (_is_number(radius) and radius > 0):
                self.radius_mode = radius
        self.radius_per_scan = m.get("radius_per_scan")
        inputs = m.get("inputs")
        conn = inputs.get("connectivity") if isinstance(inputs, dict) else None
        if isinstance(conn, list):
            self.manifest_scans = {
                c["scan"]: c for c in conn if isinstance(c, dict) and isinstance(c.get("scan"), str)
            }
        self.check_radius_config()

        splits: list[_Split] = []
        seen: dict[str, dict] = {"name": {}, "file": {}}
        raw_splits = m.get("splits")
        for k, s in enumerate(raw_splits if isinstance(raw_splits, list) else []):
            if not isinstance(s, dict):
                continue
            where = f"splits[{k}]"
            file = s.get("file")
            if not _safe_relative(file) or file == "manifest.json" or "/" in file:
                self.add("manifest.json", "manifest",
                         f"{where}.file {file!r} is not a file name in the dataset directory",
                         field=f"{where}.file")
                continue
            for what in ("name", "file"):
                value = s.get(what)
                if isinstance(value, str):
                    if value in seen[what]:
                        self.add("manifest.json", "manifest", f"{where}.{what} {value!r} is also "
                                 f"that of splits[{seen[what][value]}]", field=f"{where}.{what}")
                    else:
                        seen[what][value] = k
            fmt = "jsonl" if is_jsonl(file) else "json"
            if "format" in s and s["format"] != fmt:
                self.add("manifest.json", "manifest", f"{where}.format is {s['format']!r}, but "
                         f"{file} is read as {fmt}", field=f"{where}.format")
            comp = "gzip" if is_gzip(file) else None
            if "compression" in s and s["compression"] != comp:
                self.add("manifest.json", "manifest", f"{where}.compression is "
                         f"{s['compression']!r}, but {file} is read as {comp!r}",
                         field=f"{where}.compression")
            table = s.get("deletable_edges")
            table_file = table.get("file") if isinstance(table, dict) else None
            if table_file is not None and (not _safe_relative(table_file)
                                           or table_file in ("manifest.json", file)):
                self.add("manifest.json", "manifest",
                         f"{where}.deletable_edges.file {table_file!r} is not a file in the "
                         "dataset directory", field=f"{where}.deletable_edges.file")
                table_file = None
            name = s["name"] if isinstance(s.get("name"), str) else file
            splits.append(_Split(name, file, table_file, s, k))
        return splits

    def discover_splits(self) -> list[_Split]:
        """Without a usable manifest: the split files and tables that are on disk."""
        out = []
        for p in sorted(self.dir.iterdir()):
            if p.is_file() and p.name not in ("manifest.json", "stats.json") and (
                p.name.removesuffix(".gz").endswith((".json", ".jsonl"))
            ):
                out.append(_Split(p.name, p.name, _table_name(p.name), None, None))
        return out

    def check_radius_config(self) -> None:
        mode, per_scan = self.radius_mode, self.radius_per_scan
        if mode is _UNKNOWN:
            return
        if mode == "none":
            if per_scan is not None:
                self.add("manifest.json", "manifest",
                         "config.radius is none, but radius_per_scan is not null",
                         field="radius_per_scan")
            return
        if not isinstance(per_scan, dict):
            self.add("manifest.json", "manifest",
                     f"config.radius is {mode}, but radius_per_scan gives no r per scan",
                     field="radius_per_scan")
            self.radius_per_scan = None
            return
        if self.manifest_scans is not None and set(per_scan) != set(self.manifest_scans):
            missing = sorted(set(self.manifest_scans) - set(per_scan))
            extra = sorted(set(per_scan) - set(self.manifest_scans))
            self.add("manifest.json", "manifest",
                     "radius_per_scan and inputs.connectivity name different scans"
                     + (f"; no r for {', '.join(missing)}" if missing else "")
                     + (f"; r for unread {', '.join(extra)}" if extra else ""),
                     field="radius_per_scan")
        if _is_number(mode):
            for scan, r in per_scan.items():
                if r != mode:
                    self.add("manifest.json", "radius",
                             f"radius_per_scan gives r = {_fmt(r)} m for scan {scan}, but "
                             f"config.radius is {_fmt(mode)} m", field=f"radius_per_scan.{scan}")

    def check_radius_per_scan(self) -> None:
        """``mean`` / ``median``: r per scan recomputed from the graph's edge lengths."""
        if self.store is None or self.radius_mode not in ("mean", "median"):
            return
        for scan, r in sorted((self.radius_per_scan or {}).items()):
            G = self.graph(scan)
            if G is None or not _is_number(r):
                continue
            lengths = [w for _, _, w in G.edges(data="weight", default=1)]
            if not lengths:
                want = 0.0
            elif self.radius_mode == "mean":
                want = math.fsum(lengths) / len(lengths)
            else:
                want = float(statistics.median(lengths))
            if not math.isclose(r, want, rel_tol=1e-9, abs_tol=1e-12):
                self.add("manifest.json", "radius",
                         f"radius_per_scan gives r = {_fmt(r)} m for scan {scan}, but the "
                         f"{self.radius_mode} edge length of its graph is {_fmt(want)} m",
                         field=f"radius_per_scan.{scan}")

    # -- deletable-edge tables

    def load_table(self, sp: _Split) -> None:
        if sp.table_file is None:
            return  # the manifest's schema errors say why
        where = f"splits[{sp.position}].deletable_edges" if sp.position is not None else None
        expected = sp.record.get("deletable_edges") if sp.record else None
        if not self.check_file(sp.table_file, expected, where):
            return
        table = self.read_array(sp.table_file)
        if table is None:
            return
        self.report.input_paths_checked += len(table)
        valid = [True] * len(table)
        for err in _validator("deletable_edges").iter_errors(table):
            path = list(err.absolute_path)
            k = path[0] if path and isinstance(path[0], int) else None
            if k is not None:
                valid[k] = False
            rest = _dotted(path[1:] if k is not None else path)
            rid = table[k].get("path_id") if k is not None and isinstance(table[k], dict) else None
            self.add(sp.table_file, "schema", f"{rest or 'top level'}: {_short(err.message)}", k,
                     rid, rest, "path_id")
        sp.table, sp.table_valid, sp.table_index = table, valid, {}
        for k, rec in enumerate(table):
            if isinstance(rec, dict) and _is_id(rec.get("path_id")):
                sp.table_count[rec["path_id"]] += 1
                sp.table_index.setdefault(rec["path_id"], k)
            if valid[k]:
                self.check_table_record(sp, k, rec)

    def check_table_record(self, sp: _Split, k: int, rec: dict) -> None:
        pid, path, steps, scan = rec["path_id"], rec["path"], rec["steps"], rec["scan"]

        def add(rule, detail, fld=None):
            self.add(sp.table_file, rule, detail, k, pid, fld, "path_id")

        first = sp.table_index[pid]
        if first != k and (sp.table[first].get("scan"), sp.table[first].get("path")) != (
            scan, path
        ):
            add("duplicate_id", f"path_id {pid} is also that of entry {first}, with another "
                "path", "path_id")
        if self.manifest_scans is not None and scan not in self.manifest_scans:
            add("unknown_scan", f"scan {scan} is not among the manifest's inputs.connectivity",
                "scan")
        issues = []
        numbers = [s["step"] for s in steps]
        if numbers != list(range(len(path) - 1)):
            issues.append(f"steps are numbered {numbers}, expected 0..{len(path) - 2} for a path "
                          f"of {len(path)} viewpoints")
        multi = self.is_multi(rec)
        for j, s in enumerate(steps):
            t = s["step"]
            if t < len(path) - 1 and s["edge"] != [path[t], path[t + 1]]:
                issues.append(f"steps[{j}].edge {s['edge']} is not step {t} "
                              f"{[path[t], path[t + 1]]} of the path")
            if s["deletable"] != (s["reason"] is None):
                issues.append(f"steps[{j}] has deletable {s['deletable']} and reason "
                              f"{s['reason']!r}")
            if multi:
                if s["new_path_id"] is not None:
                    issues.append(f"steps[{j}].new_path_id is {s['new_path_id']!r}, but with "
                                  "several deletions per episode every step's new_path_id is "
                                  "null (the episodes are per set)")
                continue
            if s["deletable"] != (s["new_path_id"] is not None):
                issues.append(f"steps[{j}] has deletable {s['deletable']} and new_path_id "
                              f"{s['new_path_id']!r}")
            new, want = s["new_path_id"], self.new_id(pid, t)
            if new is not None and new != want:
                add("id_scheme", f"steps[{j}].new_path_id is {new!r}, the id scheme gives "
                    f"{want!r}", f"steps[{j}].new_path_id")
        if issues:
            add("table", "; ".join(issues), "steps")
        if multi:
            issues = self.check_sets(rec, add)
            if issues:
                add("table", "; ".join(issues), "sets")
        elif "sets" in rec:
            add("table", f"has sets, but config.deletions is {self.deletions}: a build with one "
                "deletion per episode lists none", "sets")

        G = self.graph(scan)
        if G is None:
            return
        bad = _walk_problem(G, path)
        if bad is not None:
            add("walk", f"path[{bad[0]}]: {bad[1]}", f"path[{bad[0]}]")
            return
        r = self.expected_radius(scan)
        goal = path[-1]
        for j, s in enumerate(steps):
            t = s["step"]
            if t >= len(path) - 1:
                continue
            u, v = path[t], path[t + 1]
            reason, fld = s["reason"], f"steps[{j}]"
            walked = {u, v} in [{a, b} for a, b in zip(path[:t], path[1:t + 1])]
            if walked != (reason == "edge_walked_before"):
                add("table", f"step {t} ({u}, {v}) is marked {reason or 'deletable'}, but the "
                    f"walk goes along that edge {'before' if walked else 'first at'} step {t} "
                    "(a later step along an edge already walked is edge_walked_before)", fld)
            if walked:
                continue
            ok = self.reachable(scan, G, u, v, goal)
            if s["deletable"] and not ok:
                add("reachability", f"step {t} ({u}, {v}) is marked deletable, but without that "
                    f"edge the goal {goal} cannot be reached from {u}", fld)
            elif reason == "goal_unreachable" and ok:
                add("reachability", f"step {t} ({u}, {v}) is marked goal_unreachable, but the "
                    f"goal {goal} stays reachable from {u} without the edge", fld)
            elif reason == "outside_radius":
                if not ok:
                    add("reachability", f"step {t} ({u}, {v}) is marked outside_radius, but the "
                        "goal is unreachable without the edge (reachability is tested first: "
                        "goal_unreachable)", fld)
                elif r is None:
                    add("radius", f"step {t} is marked outside_radius, but the dataset has no "
                        "radius rule (config.radius none)", fld)
                elif r is not _UNKNOWN:
                    alt = _nearest_alternative(G, u, v)
                    if alt is not None and alt < r:
                        add("radius", f"step {t} ({u}, {v}) is marked outside_radius, but "
                            f"another neighbour of {u} lies {_fmt(alt)} m from {v}, within "
                            f"r = {_fmt(r)} m", fld)
        for q, x in enumerate((rec.get("sets") or ()) if multi else ()):
            ts = tuple(x["steps"])
            if not ts or max(ts) >= len(path) - 1:
                continue  # no set of this path's steps (the table issue says so)
            bad = self.unreached(scan, G, path, ts)
            if x["reason"] is None and bad is not None:
                add("reachability", f"set {list(ts)} qualifies (reason null), but without its "
                    f"{len(ts)} edges the goal {goal} cannot be reached from {path[bad]}, the "
                    f"cut point of step {bad}", f"sets[{q}]")
            elif x["reason"] is not None and bad is None:
                add("reachability", f"set {list(ts)} is marked {x['reason']}, but without its "
                    f"{len(ts)} edges the goal {goal} stays reachable from every cut point",
                    f"sets[{q}]")

    def check_sets(self, rec: dict, add) -> list[str]:
        """A ``--deletions K`` record's ``sets`` against its own steps: the issues (for the
        ``table`` rule); id scheme problems are added here."""
        sets, K = rec.get("sets"), self.deletions
        if sets is None:
            return [f"no sets, but config.deletions is {K}: the record lists every candidate "
                    f"set of {K} deletable steps with its verdict"]
        issues = []
        got = [tuple(x["steps"]) for x in sets]
        if K is not None:
            deletable = [s["step"] for s in rec["steps"] if s["deletable"]]
            want = deletion_sets(deletable, K, self.consecutive)
            if got != want:
                have, wanted = set(got), set(want)
                missing = [x for x in want if x not in have]
                extra = [x for x in got if x not in wanted]
                parts = [f"{name} " + ", ".join(str(list(x)) for x in group)
                         for name, group in (("missing", missing), ("not candidates", extra))
                         if group]
                if not parts:
                    parts = ["a set is listed twice" if len(have) < len(got)
                             else "not in lexicographic order"]
                what = (f"runs of {K} consecutive deletable steps" if self.consecutive
                        else f"sets of {K} of the deletable steps")
                issues.append(f"sets are not the {what} {deletable} in lexicographic order: "
                              + "; ".join(parts))
        for q, x in enumerate(sets):
            new = x["new_path_id"]
            if (x["reason"] is None) != (new is not None):
                issues.append(f"sets[{q}] has reason {x['reason']!r} and new_path_id {new!r}")
            want_id = self.new_id(rec["path_id"], got[q])
            if new is not None and new != want_id:
                add("id_scheme", f"sets[{q}].new_path_id is {new!r}, the id scheme gives "
                    f"{want_id!r}", f"sets[{q}].new_path_id")
        return issues

    # -- split files

    def check_split(self, sp: _Split) -> None:
        where = f"splits[{sp.position}]" if sp.position is not None else None
        present = self.check_file(sp.file, sp.record, where)
        entries = self.read_array(sp.file) if present else None
        if entries is None:
            return
        self.report.entries_checked += len(entries)
        seen: dict = {}
        for i, e in enumerate(entries):
            nid = e.get(self.id_field) if isinstance(e, dict) else None
            if self.schema_errors("entry", e, sp.file, i, nid if _is_id(nid) else None):
                # count it, so that its step is not also reported missing
                pert = e.get("perturbation") if isinstance(e, dict) else None
                step = pert.get("step") if isinstance(pert, dict) else None
                if isinstance(pert, dict) and isinstance(pert.get("steps"), list) and all(
                    isinstance(t, int) for t in pert["steps"]
                ):
                    step = tuple(pert["steps"])
                oid = e.get(self.original_key) if isinstance(e, dict) else None
                if isinstance(step, (int, tuple)) and _is_id(oid):
                    sp.episodes[(oid, step)] += 1
                continue
            if "steps" in e["perturbation"]:
                self.check_multi_entry(sp, i, e, seen)
                continue
            if self.deletions is not None and self.deletions != 1:
                self.add(sp.file, "deletions", f"perturbation has the singular form (one "
                         f"deleted edge), but config.deletions is {self.deletions}: the plural "
                         f"form (steps, deleted_edges, detours, ...) with {self.deletions} steps",
                         i, nid if _is_id(nid) else None, "perturbation")
            self.check_entry(sp, i, e, seen)
        self.check_table_covered(sp)
        self.check_counts(sp, entries)
        self.check_inputs(sp, entries)

    def check_entry(self, sp: _Split, i: int, e: dict, seen: dict) -> None:
        idf, okey = self.id_field, self.original_key
        nid, oid, scan = e.get(idf), e.get(okey), e["scan"]
        path, orig, pert = e["path"], e["original_path"], e["perturbation"]
        t, m = pert["step"], pert["rejoin_index"]
        detour, edge = pert["detour"], pert["deleted_edge"]
        u, v = edge

        def add(rule, detail, fld=None):
            self.add(sp.file, rule, detail, i, nid if _is_id(nid) else None, fld)

        self.check_ids(sp, i, e, seen, t, f"step {t}", add)

        # the table
        def step_issues(rec: dict, k: int) -> list[str]:
            s = next((s for s in rec["steps"] if s["step"] == t), None)
            if s is None:
                return [f"the table's entry {k} has no step {t}"]
            if not s["deletable"]:
                return [f"the table marks step {t} of path {oid!r} not deletable ({s['reason']})"]
            if s["new_path_id"] != nid:
                return [f"the table gives step {t} of path {oid!r} the id {s['new_path_id']!r}"]
            return []

        self.check_table_link(sp, e, add, step_issues)

        # the episode on its own
        on_path = t < len(orig) - 1 and [orig[t], orig[t + 1]] == edge
        if not on_path:
            step = (f"step {t} of the original path is {[orig[t], orig[t + 1]]}"
                    if t < len(orig) - 1 else
                    f"the original path of {len(orig)} viewpoints has no step {t}")
            add("deleted_edge_not_on_path", f"deleted edge {edge}, but {step}",
                "perturbation.deleted_edge")
        if path[0] != orig[0] or path[-1] != orig[-1]:
            add("endpoints", f"path runs {path[0]} -> {path[-1]}, the original path "
                f"{orig[0]} -> {orig[-1]}", "path")
        cut = {(u, v), (v, u)}
        used = [k for k in range(len(path) - 1) if (path[k], path[k + 1]) in cut]
        if used:
            k = used[0]
            add("uses_deleted_edge", f"path[{k}] -> path[{k + 1}] ({path[k]} -> {path[k + 1]}) "
                "walks along the deleted edge", f"path[{k}]")
        issues = []
        if not t < m < len(orig):
            issues.append(f"rejoin_index {m} is not an index of the original path after step {t}")
        else:
            if pert["rejoin_node"] != orig[m]:
                issues.append(f"rejoin_node {pert['rejoin_node']} is not original_path[{m}] "
                              f"{orig[m]}")
            if path != orig[:t] + detour + orig[m + 1:]:
                issues.append(f"path is not original_path[:{t}] + detour + "
                              f"original_path[{m + 1}:]")
        if t < len(orig) and detour[0] != orig[t]:
            issues.append(f"detour starts at {detour[0]}, not at original_path[{t}] {orig[t]}")
        if detour[-1] != pert["rejoin_node"]:
            issues.append(f"detour ends at {detour[-1]}, not at rejoin_node "
                          f"{pert['rejoin_node']}")
        composed = not issues
        if issues:
            add("composition", "; ".join(issues), "perturbation")
        # the policy and the radius rule, as recorded
        radius_issues, r = self.check_recorded(scan, pert, add)
        alt = pert["nearest_alternative"]

        # on the graph
        G = self.graph(scan)
        if G is not None:
            walks = {"path": path, "perturbation.detour": detour}
            if not _is_id(oid) or orig != self.table_path(sp, oid):  # else checked there
                walks["original_path"] = orig
            ok = _check_walks(G, walks, add)
            in_graph = G.has_edge(u, v)
            if not in_graph:
                add("deleted_edge_not_in_graph", f"({u}, {v}) is not an edge of scan {scan}",
                    "perturbation.deleted_edge")
            if ok["path"]:
                length = _length(G, path)
                if abs(e["distance"] - length) > LENGTH_TOLERANCE:
                    add("distance", f"distance is {_fmt(e['distance'])}, but the path is "
                        f"{_fmt(length)} m long", "distance")
            dlength = None
            if ok["perturbation.detour"]:
                dlength = _length(G, detour)
                if abs(pert["detour_length"] - dlength) > LENGTH_TOLERANCE:
                    add("detour_length", f"detour_length is {_fmt(pert['detour_length'])}, but "
                        f"the detour is {_fmt(dlength)} m long", "perturbation.detour_length")
            if u in G and v in G:
                real = _nearest_alternative(G, u, v)
                if (real is None) != (alt is None) or (
                    real is not None and abs(real - alt) > LENGTH_TOLERANCE
                ):
                    radius_issues.append(f"nearest_alternative is {_fmt(alt)}, but the nearest "
                                         f"other neighbour of {u} lies {_fmt(real)} m from {v}")
                alt = real
            detour_cut = any((a, b) in cut for a, b in zip(detour, detour[1:]))
            if all(ok.values()) and in_graph and on_path and composed and not detour_cut:
                self.check_nearest(sp, i, e, G, dlength)
        if r is not None and r is not _UNKNOWN and (alt is None or not alt < r):
            radius_issues.append(f"no other neighbour of {u} lies within r = {_fmt(r)} m of "
                                 f"{v} (the nearest: {_fmt(alt)} m)")
        if radius_issues:
            add("radius", "; ".join(radius_issues), "perturbation")

    def check_recorded(self, scan: str, pert: dict, add) -> tuple[list[str], float | None]:
        """``policy``: an entry's ``perturbation.policy`` is the manifest's. Returns the radius
        issues so far (``perturbation.radius`` not the manifest's ``r`` for the scan) and the
        ``r`` to check the rule with (the manifest's, where it is known)."""
        if "policy" in pert and self.gt_policy is not None and pert["policy"] != self.gt_policy:
            add("policy", f"perturbation.policy is {pert['policy']}, but the manifest's "
                f"config.gt_policy is {self.gt_policy}", "perturbation.policy")
        radius_issues = []
        want_r, r = self.expected_radius(scan), pert["radius"]
        if want_r is not _UNKNOWN and r != want_r:
            radius_issues.append(f"perturbation.radius is {_fmt(r)}, but the manifest's r for "
                                 f"scan {scan} is {_fmt(want_r)}")
            r = want_r
        return radius_issues, r

    def check_table_link(self, sp: _Split, e: dict, add, episode_issues) -> None:
        """``unknown_original`` / ``opa_mismatch``: the table's record of an episode's original
        path holds its scan and path, and ``episode_issues(record, index)`` says what is wrong
        with the record's step (or set) of the episode."""
        oid, scan = e.get(self.original_key), e["scan"]
        if sp.table_index is None or not _is_id(oid):
            return
        k = sp.table_index.get(oid)
        if k is None:
            add("unknown_original", f"{self.original_key} {oid!r} is not an input path of split "
                f"{sp.name} ({sp.table_file} does not list it)", self.original_key)
            return
        if not sp.table_valid[k]:
            return
        rec, issues = sp.table[k], []
        if rec["scan"] != scan:
            issues.append(f"scan is {scan}, the table's entry {k} has {rec['scan']}")
        if rec["path"] != e["original_path"]:
            issues.append(f"original_path is not the path of the table's entry {k}")
        issues += episode_issues(rec, k)
        if issues:
            add("opa_mismatch", "; ".join(issues))

    def check_multi_entry(self, sp: _Split, i: int, e: dict, seen: dict) -> None:
        """:meth:`check_entry` for the plural form of ``--deletions K``: every deleted edge, the
        detours in the order the walk along the original path meets them, and each detour
        shortest, and its rejoin node the policy's, in the graph without all K edges."""
        okey = self.original_key
        nid, oid, scan = e.get(self.id_field), e.get(okey), e["scan"]
        path, orig, pert = e["path"], e["original_path"], e["perturbation"]
        steps, edges, detours = tuple(pert["steps"]), pert["deleted_edges"], pert["detours"]
        n, named = len(orig), f"steps {list(steps)}"

        def add(rule, detail, fld=None):
            self.add(sp.file, rule, detail, i, nid if _is_id(nid) else None, fld)

        # the form config.deletions asks for
        K, form = self.deletions, []
        if K == 1:
            form.append(f"perturbation has the plural form ({len(steps)} steps), but "
                        "config.deletions is 1: the singular form (step, deleted_edge, ...)")
        elif K is not None and len(steps) != K:
            form.append(f"perturbation has {len(steps)} steps, but config.deletions is {K}")
        if list(steps) != sorted(set(steps)):
            form.append(f"steps {list(steps)} are not sorted and distinct")
        elif self.consecutive and K != 1 and list(steps) != list(
            range(steps[0], steps[0] + len(steps))
        ):
            form.append(f"steps {list(steps)} are not a run of consecutive steps, but "
                        "config.consecutive is true")
        if form:
            add("deletions", "; ".join(form), "perturbation.steps")

        self.check_ids(sp, i, e, seen, steps, named, add)

        # the table
        def set_issues(rec: dict, k: int) -> list[str]:
            if not isinstance(rec.get("sets"), list):
                return [f"the table's entry {k} lists no sets"]
            x = sp.sets_of(k).get(steps)
            if x is None:
                return [f"the table's entry {k} has no set {list(steps)}"]
            if x["reason"] is not None:
                return [f"the table marks set {list(steps)} of path {oid!r} not deletable "
                        f"({x['reason']})"]
            if x["new_path_id"] != nid:
                return [f"the table gives set {list(steps)} of path {oid!r} the id "
                        f"{x['new_path_id']!r}"]
            return []

        self.check_table_link(sp, e, add, set_issues)

        # the episode on its own
        on_path = len(edges) == len(steps)
        if not on_path:
            add("deleted_edge_not_on_path", f"{len(edges)} deleted_edges for {len(steps)} steps",
                "perturbation.deleted_edges")
        for q, (t, edge) in enumerate(zip(steps, edges)):
            if not (t < n - 1 and [orig[t], orig[t + 1]] == edge):
                on_path = False
                step = (f"step {t} of the original path is {[orig[t], orig[t + 1]]}"
                        if t < n - 1 else
                        f"the original path of {n} viewpoints has no step {t}")
                add("deleted_edge_not_on_path", f"deleted_edges[{q}] is {edge}, but {step}",
                    f"perturbation.deleted_edges[{q}]")
        if path[0] != orig[0] or path[-1] != orig[-1]:
            add("endpoints", f"path runs {path[0]} -> {path[-1]}, the original path "
                f"{orig[0]} -> {orig[-1]}", "path")
        # the cut edges: those of the deleted steps (the recorded ones where a step is none)
        cut = set()
        for a, b in ([orig[t], orig[t + 1]] for t in steps) if max(steps) < n - 1 else edges:
            cut.update(((a, b), (b, a)))
        used = next((k for k in range(len(path) - 1) if (path[k], path[k + 1]) in cut), None)
        if used is not None:
            k = used
            add("uses_deleted_edge", f"path[{k}] -> path[{k + 1}] ({path[k]} -> {path[k + 1]}) "
                "walks along a deleted edge", f"path[{k}]")

        # the detours: the walk along the original path leaves it at the first deleted step,
        # then, from each rejoin index on, at the next deleted edge it meets
        issues, shaped, pos, lost = [], [], 0, False
        for j, d in enumerate(detours):
            s, m, dpath, mine = d["step"], d["rejoin_index"], d["path"], []
            where, unchecked = f"detours[{j}]", lost
            if j == 0:
                if s != min(steps):
                    mine.append(f"{where} leaves at step {s}, but the first deleted step is "
                                f"{min(steps)}")
            elif not lost:
                want = next((q for q in range(pos, n - 1) if (orig[q], orig[q + 1]) in cut),
                            None)
                if want is None:
                    mine.append(f"{where} leaves at step {s}, but from original_path[{pos}] on "
                                "the original path walks along no deleted edge")
                elif s != want:
                    mine.append(f"{where} leaves at step {s}, but from original_path[{pos}] on "
                                f"the original path meets a deleted edge first at step {want}")
            if not s < m < n:
                mine.append(f"{where}.rejoin_index {m} is not an index of the original path "
                            f"after step {s}")
                lost = True
            elif d["rejoin_node"] != orig[m]:
                mine.append(f"{where}.rejoin_node {d['rejoin_node']} is not "
                            f"original_path[{m}] {orig[m]}")
            if s < n and dpath[0] != orig[s]:
                mine.append(f"{where} starts at {dpath[0]}, not at original_path[{s}] {orig[s]}")
            if dpath[-1] != d["rejoin_node"]:
                mine.append(f"{where} ends at {dpath[-1]}, not at its rejoin_node "
                            f"{d['rejoin_node']}")
            shaped.append(not (mine or unchecked))
            issues += mine
            pos = max(pos, m)
        if not lost:
            left = next((q for q in range(pos, n - 1) if (orig[q], orig[q + 1]) in cut), None)
            if left is not None:
                issues.append(f"after the last detour (rejoin index {pos}) the original path "
                              f"walks along the deleted edge of step {left}, but no detour "
                              "leaves it there")
        try:
            spliced = splice(orig, [Detour(d["step"], d["rejoin_index"], d["rejoin_node"],
                                           tuple(d["path"]), d["length"]) for d in detours])
        except ValueError as err:
            issues.append(f"the detours overlap: {err}")
        else:
            if path != spliced:
                issues.append("path is not the original path with the detours spliced in "
                              "(original_path[:s_1] + detours[0].path[:-1] + "
                              "original_path[m_1:s_2] + ... + original_path[m_last:])")
        if issues:
            add("composition", "; ".join(issues), "perturbation.detours")
        # the policy and the radius rule, per deleted step, as recorded
        radius_issues, r = self.check_recorded(scan, pert, add)
        alts = list(pert["nearest_alternatives"])
        if len(alts) != len(edges):
            radius_issues.append(f"{len(alts)} nearest_alternatives for {len(edges)} deleted "
                                 "edges")
            alts = (alts + [None] * len(edges))[:len(edges)]

        # on the graph
        G = self.graph(scan)
        if G is not None:
            walks = {"path": path}
            walks.update((f"perturbation.detours[{j}].path", d["path"])
                         for j, d in enumerate(detours))
            if not _is_id(oid) or orig != self.table_path(sp, oid):  # else checked there
                walks["original_path"] = orig
            ok = _check_walks(G, walks, add)
            in_graph = True
            for q, (a, b) in enumerate(edges):
                if not G.has_edge(a, b):
                    in_graph = False
                    add("deleted_edge_not_in_graph", f"({a}, {b}) is not an edge of scan {scan}",
                        f"perturbation.deleted_edges[{q}]")
            if ok["path"]:
                length = _length(G, path)
                if abs(e["distance"] - length) > LENGTH_TOLERANCE:
                    add("distance", f"distance is {_fmt(e['distance'])}, but the path is "
                        f"{_fmt(length)} m long", "distance")
            dlengths = []
            for j, d in enumerate(detours):
                dlengths.append(None)
                if ok[f"perturbation.detours[{j}].path"]:
                    dlengths[j] = _length(G, d["path"])
                    if abs(d["length"] - dlengths[j]) > LENGTH_TOLERANCE:
                        add("detour_length", f"detours[{j}].length is {_fmt(d['length'])}, but "
                            f"the detour is {_fmt(dlengths[j])} m long",
                            f"perturbation.detours[{j}].length")
            for q, (a, b) in enumerate(edges):
                if a in G and b in G:
                    real = _nearest_alternative(G, a, b)
                    alt = alts[q]
                    if (real is None) != (alt is None) or (
                        real is not None and abs(real - alt) > LENGTH_TOLERANCE
                    ):
                        radius_issues.append(f"nearest_alternatives[{q}] is {_fmt(alt)}, but the "
                                             f"nearest other neighbour of {a} lies {_fmt(real)} "
                                             f"m from {b}")
                    alts[q] = real
            if on_path and in_graph:
                bad = self.unreached(scan, G, orig, steps)
                if bad is not None:
                    add("reachability", f"without the {len(steps)} deleted edges the goal "
                        f"{orig[-1]} cannot be reached from original_path[{bad}] {orig[bad]}, "
                        f"the cut point of step {bad}", "perturbation.steps")
            if all(ok.values()) and in_graph and on_path:
                def weight(a, b, d):
                    return None if (a, b) in cut else d.get("weight", 1)

                for j, d in enumerate(detours):
                    if not shaped[j]:
                        continue
                    s, dpath = d["step"], d["path"]
                    own = {(orig[s], orig[s + 1]), (orig[s + 1], orig[s])}
                    along = [(a, b) for a, b in zip(dpath, dpath[1:]) if (a, b) in cut]
                    if any(x in own for x in along):
                        continue  # no detour at all: uses_deleted_edge says so
                    self.check_detour(sp.file, i, nid if _is_id(nid) else None, G, orig, s,
                                      d["rejoin_index"], dlengths[j], weight,
                                      f"perturbation.detours[{j}].path",
                                      f"perturbation.detours[{j}].rejoin_index",
                                      "without the deleted edges", f"the edge of step {s}",
                                      along[0] if along else None)
        if r is not None and r is not _UNKNOWN:
            for (a, b), alt in zip(edges, alts):
                if alt is None or not alt < r:
                    radius_issues.append(f"no other neighbour of {a} lies within r = {_fmt(r)} m "
                                         f"of {b} (the nearest: {_fmt(alt)} m)")
        if radius_issues:
            add("radius", "; ".join(radius_issues), "perturbation")

    def check_ids(self, sp: _Split, i: int, e: dict, seen: dict, key, named: str, add) -> None:
        """An episode's ids: present, unique, no input id, the id scheme's for the original id
        and ``key`` (the step, or the tuple of steps; ``named`` says it for a person)."""
        idf, okey = self.id_field, self.original_key
        nid, oid = e.get(idf), e.get(okey)
        if not (_is_id(nid) and _is_id(oid)):
            bad = idf if not _is_id(nid) else okey
            add("id_scheme", f"field '{bad}' is missing or not an integer or string id "
                f"(config.id_field is {idf})", bad)
            return
        if nid in seen and sp.table_count[oid] < 2:
            add("duplicate_id", f"{idf} {nid} is also that of entry {seen[nid]}", idf)
        seen.setdefault(nid, i)
        if nid in self.input_ids:
            add("id_clash", f"{idf} {nid!r} is also the id of an input path", idf)
        want = self.new_id(oid, key)
        if nid != want:
            add("id_scheme", f"{idf} {nid!r} is not the id scheme's {want!r} for "
                f"{okey} {oid!r} and {named}", idf)
        if idf != "path_id" and _is_id(e.get("original_path_id")):
            want = self.new_id(e["original_path_id"], key)
            if e.get("path_id") != want:
                add("id_scheme", f"path_id {e.get('path_id')!r} is not the id scheme's "
                    f"{want!r} for original_path_id {e['original_path_id']!r} and {named}",
                    "path_id")
        sp.episodes[(oid, key)] += 1

    def table_path(self, sp: _Split, oid):
        k = (sp.table_index or {}).get(oid)
        return sp.table[k]["path"] if k is not None and sp.table_valid[k] else None

    def check_nearest(self, sp: _Split, i: int, e: dict, G: nx.Graph, dlength: float) -> None:
        """Eq. 2-3: the detour is shortest and the rejoin node the policy's (for ``rejoin``, the
        nearest), in G minus the edge."""
        pert = e["perturbation"]
        u, v = pert["deleted_edge"]

        def weight(a, b, d):
            return None if {a, b} == {u, v} else d.get("weight", 1)

        self.check_detour(sp.file, i, e.get(self.id_field), G, e["original_path"], pert["step"],
                          pert["rejoin_index"], dlength, weight, "perturbation.detour",
                          "perturbation.rejoin_index", "without the edge")

    def check_detour(self, file: str, i: int, nid, G: nx.Graph, orig, t: int, m: int,
                     dlength: float, weight, detour_field: str, rejoin_field: str,
                     without: str, edge_name: str = "the deleted edge",
                     crossing: tuple | None = None) -> None:
        """A detour from ``orig[t]`` to ``orig[m]`` of length ``dlength`` is a shortest path, and
        ``m`` the policy's rejoin index, in ``G`` with the edges ``weight`` hides (``without``
        says which, and ``edge_name`` names the edge of step ``t``, for a person). ``crossing``:
        a deleted edge the detour walks along (not that of step ``t``), which makes it no path
        of that graph at all."""
        u = orig[t]
        # every node nearer to u than the end of the detour is settled within this cutoff
        dist = nx.single_source_dijkstra_path_length(
            G, u, cutoff=None if crossing else dlength + LENGTH_TOLERANCE, weight=weight
        )
        target = orig[m]
        if crossing is not None:
            if target in dist:
                best = nx.dijkstra_path(G, u, target, weight=weight)
                shortest = f"the shortest is {' -> '.join(best)}, {_fmt(dist[target])} m"
            else:
                shortest = f"{target} cannot be reached from {u} at all"
            self.add(file, "detour_not_shortest",
                     f"the detour from {u} to {target} walks along the deleted edge "
                     f"({crossing[0]}, {crossing[1]}), so it is no path {without}: {shortest}",
                     i, nid, detour_field)
        elif dlength > dist[target] + LENGTH_TOLERANCE:
            best = nx.dijkstra_path(G, u, target, weight=weight)
            self.add(file, "detour_not_shortest",
                     f"the detour from {u} to {target} is {_fmt(dlength)} m, but "
                     f"{' -> '.join(best)} is {_fmt(dist[target])} m {without}",
                     i, nid, detour_field)
        # rejoin candidates: indices j > t whose remaining path does not use the edge again
        cut = {(u, orig[t + 1]), (orig[t + 1], u)}
        admissible, tail_cut = [], False
        for j in range(len(orig) - 1, t, -1):
            if j < len(orig) - 1 and (orig[j], orig[j + 1]) in cut:
                tail_cut = True
            if not tail_cut:
                admissible.append(j)
        policy = self.gt_policy
        if policy is None:
            return
        expected = None
        if policy == "local-detour":
            expected = admissible[-1]  # the first candidate: t + 1 on a simple path
        elif policy == "replan":
            expected = len(orig) - 1
        else:
            reach = [(dist[orig[j]], j) for j in admissible if orig[j] in dist]
            if reach:  # (empty only when m is no candidate and every candidate lies farther)
                nearest = min(d for d, _ in reach)
                expected = min(j for d, j in reach if d <= nearest + LENGTH_TOL)
        if expected != m and policy != "rejoin":
            self.add(file, "rejoin_not_nearest",
                     f"rejoins at original_path[{m}] {orig[m]}, but the {policy} policy "
                     f"rejoins at original_path[{expected}] {orig[expected]}",
                     i, nid, rejoin_field)
        elif expected != m:
            why = [] if m in admissible else [
                f"index {m} is no candidate (the original path uses {edge_name} after it)"]
            if expected is not None:
                why.insert(0, f"original_path[{expected}] {orig[expected]} is nearer to {u} "
                           f"{without} ({_fmt(dist[orig[expected]])} m, the detour "
                           f"{_fmt(dlength)} m)")
            self.add(file, "rejoin_not_nearest",
                     f"rejoins at original_path[{m}] {orig[m]}, but " + "; ".join(why),
                     i, nid, rejoin_field)

    def check_table_covered(self, sp: _Split) -> None:
        """Every deletable step of the table has its episode in the split file."""
        if sp.table is None:
            return
        left = Counter(sp.episodes)
        for k, rec in enumerate(sp.table):
            if not sp.table_valid[k]:
                continue
            if self.is_multi(rec):
                for q, x in enumerate(rec.get("sets") or ()):
                    if x["reason"] is not None:
                        continue
                    key = (rec["path_id"], tuple(x["steps"]))
                    if left[key] > 0:
                        left[key] -= 1
                    else:
                        self.add(sp.table_file, "opa_mismatch",
                                 f"set {x['steps']} qualifies (episode {x['new_path_id']!r}), "
                                 f"but {sp.file} has no episode for it", k, rec["path_id"],
                                 f"sets[{q}]", "path_id")
                continue
            for j, s in enumerate(rec["steps"]):
                if not s["deletable"]:
                    continue
                key = (rec["path_id"], s["step"])
                if left[key] > 0:
                    left[key] -= 1
                else:
                    self.add(sp.table_file, "opa_mismatch",
                             f"step {s['step']} is deletable (episode {s['new_path_id']!r}), but "
                             f"{sp.file} has no episode for it", k, rec["path_id"],
                             f"steps[{j}]", "path_id")

    def check_counts(self, sp: _Split, entries: list) -> None:
        rec = sp.record
        if rec is None:
            return
        where = f"splits[{sp.position}]"

        def compare(key, got, what):
            want = rec.get(key)
            if want is not None and want != got:
                self.add("manifest.json", "count", f"{where}.{key} is {want}, but {what} {got}",
                         field=f"{where}.{key}")

        compare("num_examples", len(entries), f"{sp.file} has")
        instructions = sum(len(e["instructions"]) for e in entries
                           if isinstance(e, dict) and isinstance(e.get("instructions"), list))
        compare("num_instructions", instructions, f"{sp.file} holds")
        if sp.table is None:
            return
        compare("num_input_paths", len(sp.table), f"{sp.table_file} lists")
        if not all(sp.table_valid):
            return
        perturbable, skipped, rejected, sets_rejected = 0, Counter(), Counter(), Counter()
        for r in sp.table:
            n = sum(s["deletable"] for s in r["steps"])
            if self.is_multi(r):  # an episode per qualifying set
                sets = r.get("sets") or ()
                made = sum(x["reason"] is None for x in sets)
                sets_rejected.update(x["reason"] for x in sets if x["reason"] is not None)
                perturbable += made > 0
                if len(r["path"]) == 1:
                    skipped[_SKIP_SINGLE] += 1
                elif not made:
                    skipped[_SKIP_NO_SET if n else _SKIP_NONE_DELETABLE] += 1
            else:
                perturbable += n > 0
                if len(r["path"]) == 1:
                    skipped[_SKIP_SINGLE] += 1
                elif n == 0:
                    skipped[_SKIP_NONE_DELETABLE] += 1
            rejected.update(s["reason"] for s in r["steps"] if not s["deletable"])
        compare("num_perturbable_paths", perturbable, f"{sp.table_file} has")
        compare("paths_skipped", dict(sorted(skipped.items())), f"{sp.table_file} gives")
        compare("steps_rejected", dict(sorted(rejected.items())), f"{sp.table_file} gives")
        compare("sets_rejected", dict(sorted(sets_rejected.items())), f"{sp.table_file} gives")
        if self.deletions is not None and self.deletions >= 2 and "sets_rejected" not in rec:
            self.add("manifest.json", "count", f"{where}.sets_rejected is missing, but "
                     f"config.deletions is {self.deletions} and {sp.table_file} gives "
                     f"{dict(sorted(sets_rejected.items()))}", field=f"{where}.sets_rejected")

    # -- input annotations

    def check_inputs(self, sp: _Split, entries: list) -> None:
        if self.annotations is None or self.manifest is None:
            return
        inputs = self.manifest.get("inputs")
        listed = inputs.get("annotations") if isinstance(inputs, dict) else None
        source = next((a for a in listed or () if isinstance(a, dict) and a.get("split") == sp.name
                       and _safe_relative(a.get("file"))), None)
        if source is None:
            self.report.notes.append(f"split {sp.name}: the manifest names no input file, so it "
                                     "was not checked against one")
            return
        path = self.annotations / source["file"]
        if not path.is_file():
            self.report.notes.append(f"split {sp.name}: {source['file']} is not in "
                                     f"{self.annotations}, so it was not checked against its input")
            return
        self.report.files_checked += 1
        size, sha = _file_digest(path)
        if (size, sha) != (source.get("num_bytes"), source.get("sha256")):
            self.add(str(path), "input_checksum",
                     f"{size} bytes, SHA-256 {sha}, but the build read {source.get('num_bytes')} "
                     f"bytes, SHA-256 {source.get('sha256')}")
        try:
            original = read_entries(path)
        except InputError as err:
            self.add(str(path), "unreadable", str(err))
            return
        idf, okey = self.id_field, self.original_key
        by_id: dict = {}
        for x in original:
            if isinstance(x, dict) and _is_id(x.get(idf)):
                by_id.setdefault(x[idf], []).append(x)
        if sp.table is not None:
            have = Counter(r.get("path_id") for r in sp.table if isinstance(r, dict))
            want = Counter(x.get(idf) for x in original if isinstance(x, dict))
            if have != want:
                self.add(sp.table_file, "input_mismatch",
                         f"lists {sum(have.values())} paths, {sum((have - want).values())} of "
                         f"them not in {source['file']}, which has {sum(want.values())} "
                         f"({sum((want - have).values())} not listed)")
            for k, r in enumerate(sp.table):
                if sp.table_valid[k] and r["path_id"] in by_id and not any(
                    (r["path"], r["scan"]) == (x.get("path"), x.get("scan"))
                    for x in by_id[r["path_id"]]
                ):
                    self.add(sp.table_file, "input_mismatch", f"path or scan is not that of "
                             f"the input entry in {source['file']}", k, r["path_id"],
                             id_field="path_id")
        replaced = {idf: okey, "path": "original_path", "distance": "original_distance"}
        if idf != "path_id":
            replaced["path_id"] = "original_path_id"
        new_fields = set(_ADDED) | {okey, "path", "distance", "path_id"}
        for i, e in enumerate(entries):
            if not isinstance(e, dict) or not _is_id(e.get(okey)):
                continue
            nid = e.get(idf) if _is_id(e.get(idf)) else None
            candidates = by_id.get(e[okey])
            if candidates is None:
                if sp.table_index is not None and e[okey] not in sp.table_index:
                    continue  # reported with the table
                self.add(sp.file, "unknown_original", f"{okey} {e[okey]!r} is not an "
                         f"{idf} of {source['file']}", i, nid, okey)
                continue
            best = None
            for x in candidates:
                issues = []
                for key, value in x.items():
                    if key in replaced:
                        if e.get(replaced[key]) != value:
                            issues.append(f"{replaced[key]} is not the input's {key}")
                    elif key not in e:
                        issues.append(f"field '{key}' of the input entry is missing")
                    elif e[key] != value:
                        issues.append(f"field '{key}' is not the input entry's")
                extra = sorted(set(e) - set(x) - new_fields)
                issues += [f"field '{key}' is not in the input entry" for key in extra]
                if not issues:
                    break
                best = best or issues
            else:
                self.add(sp.file, "input_mismatch", "; ".join(best), i, nid)

    # -- the rest

    def check_stats(self) -> None:
        if not (self.dir / "stats.json").is_file():
            return
        if "stats" not in _schemas():
            self.report.notes.append("stats.json not checked: this pp_r2r has no stats schema")
            return
        self.report.files_checked += 1
        try:
            stats = orjson.loads((self.dir / "stats.json").read_bytes())
        except orjson.JSONDecodeError as err:
            self.add("stats.json", "unreadable", f"not valid JSON ({err})")
            return
        self.schema_errors("stats", stats, "stats.json")
        source = stats.get("source") if isinstance(stats, dict) else None
        made_from = source.get("manifest_sha256") if isinstance(source, dict) else None
        if isinstance(made_from, str) and self.manifest_sha256 and made_from != (
            self.manifest_sha256
        ):
            self.add("stats.json", "checksum", f"source.manifest_sha256 is {made_from}, but "
                     f"manifest.json is {self.manifest_sha256}: stats.json is from another "
                     "build - rerun pp-r2r stats", field="source.manifest_sha256")

    def final_notes(self) -> None:
        if self.store is None:
            self.report.notes.append(
                "graph checks skipped (walks, deleted edge in the graph, distances, shortest "
                "detours, nearest rejoin nodes, Algorithm 1's verdicts) - pass --connectivity "
                "DIR, the folder of {scan}_connectivity.json files, to run them")
        if self.manifest is not None:
            on_disk = {p.relative_to(self.dir).as_posix() for p in self.dir.rglob("*")
                       if p.is_file()}
            extra = sorted(on_disk - self._listed)
            if extra:
                self.report.notes.append("not listed in manifest.json: " + ", ".join(extra))
