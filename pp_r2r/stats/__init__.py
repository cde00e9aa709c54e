"""Statistics of a PP-R2R dataset: the paper's Tables 1-3 and the numbers around them.

:func:`dataset_stats` reads a dataset directory (what ``pp-r2r build`` writes);
:func:`r2r_stats` builds one from R2R-format files into a temporary folder first. Both return
plain, JSON-ready data (schema ``schemas/stats.schema.json``), which :func:`render` turns into
Markdown, CSV, LaTeX (booktabs) or JSON; :func:`compare_with_paper` sets each published value
of Tables 1-3 beside the computed one.

Definitions
-----------
steps
    The number of viewpoints of a path: R2R's "steps" (Table 1's 6.0), so a path of 6
    viewpoints has 6 steps. (A *step* ``t`` of Algorithm 1 is an edge; a path of 6 viewpoints
    has 5 of them, and those are what Tables 2 and 3 count.)
Table 1
    *R2R*: every input path of the split, i.e. every record of its deletable-edge table: their
    number, viewpoints and distance. The distance of a perturbed path is its input
    ``distance`` (carried by its episodes as ``original_distance``). A path with no deletable
    step has no episode, so its length is measured on the connectivity graph when one is given
    (which checks that the graph files are those the manifest records); without one the R2R
    distance is unknown (``None``) and a note says why. *PP-R2R*: trajectories are the
    perturbable paths (at least one deletable step); steps and distance are over every
    perturbed episode.
Table 2
    ``k``, the number of deletable steps of each perturbable path: its summary and histogram,
    and the shares of paths with ``k <= 2``, ``3 <= k <= 4`` and ``k >= 5`` (the paper's
    "1-2 / 2-4 / 4-6", read as in SPEC section 4), keyed ``1-2``, ``3-4``, ``5+``.
Table 3
    The share of perturbable paths with a deletable step in the beginning, middle and end
    third of the path, thirds as :func:`viewpoint_thirds` and :func:`step_thirds` pin them.
Detours (beyond the paper; per episode, episode ``t`` of original path ``p``)
    *extra steps* ``len(path) - len(original_path)``; *extra metres*
    ``distance - original_distance`` (the input ``distance`` is rounded to 0.01 m in R2R, so
    this carries up to 0.005 m of that rounding); *rejoin offset* ``rejoin_index - t``, 1 when
    the detour rejoins at ``v_{t+1}``, the far end of the deleted edge; *rejoin at goal* when
    the rejoin node is the last of ``p``; *backtracking* when the detour passes through a
    viewpoint of ``p[0..t-1]``, one the agent had already left.
Summaries
    Every mean comes with the count, minimum, median and maximum (:func:`summary`); shares are
    percentages (0-100) with their count (:func:`share`).

Several deleted edges (``pp-r2r build --deletions K``, ``K >= 2``)
-----------------------------------------------------------------
The paper's tables are for ``K = 1``; for a ``K = 1`` dataset every number, title and byte of
the output is as above. For ``K >= 2`` (every ``--gt-policy``, with or without
``--consecutive``; read from the manifest's ``config.deletions``, ``consecutive`` and
``gt_policy``) each table's title names the setting, ``config`` carries it, and:

Perturbable path
    A path with at least one episode, i.e. one *qualifying set*: a candidate set of ``K``
    deletable steps (every ``K``-subset of them, or only runs with ``--consecutive``) whose
    joint removal keeps the goal reachable from each cut point (the manifest's
    ``num_perturbable_paths``). Its ``k`` is then at least ``K``.
Table 1
    Unchanged in meaning: PP-R2R steps and distance are over every episode, each with its
    ``K`` deletions.
Table 2
    ``k`` still counts Algorithm 1's deletable steps (each deletable on its own) of each
    perturbable path. Added, ``sets``: the qualifying sets per perturbable path (summary,
    histogram and the shares of paths with ``1``, ``2-3``, ``4-7``, ``8-15`` and ``16+`` sets,
    :data:`SET_BINS`), the candidate sets considered over all paths of the split (the records'
    ``sets`` in the deletable-edge table), the share of them the joint rule rejected (by
    reason: the manifest's ``sets_rejected``) and the paths with deletable steps but no
    qualifying set (``paths_skipped.no_deletion_set``).
Table 3
    A path counts for a third when one of its *deleted* steps (a step of one of its episodes'
    sets) lies in it (for ``K = 1`` every deletable step is deleted by its own episode, so this
    is the rule above). Added, ``deleted_steps``: every deleted step of every episode (``K`` per
    episode) by the thirds it lies in (a step across a boundary counts in both).
Detours
    One episode may take fewer than ``K`` detours (a rejoin or replan detour can pass a later
    deleted step). The rejoin offset (``rejoin_index - step``), rejoin next / goal and
    backtracking are per *detour*; a detour backtracks when it passes through a viewpoint the
    perturbation-aware path had already left before the detour's start (the original path
    before the first cut, earlier detours included). For ``K = 1`` a detour is an episode and
    these are the definitions above. Added: ``detours`` (their number), detours per episode,
    and ``detour_length``, the length of each detour in metres.
Comparison with the paper
    Only Table 1's R2R cells (the input paths) mean the same for ``K >= 2``; every other row
    is kept with ``comparable: false`` and no difference or match.
"""

from __future__ import annotations

import csv
import io
import math
import os
import statistics
import tempfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence, TypeVar

import orjson

from pp_r2r._version import __version__
from pp_r2r.core.entry import Cuts, cuts_of
from pp_r2r.errors import InputError
from pp_r2r.io.jsonio import dumps_meta, read_entries, sha256_bytes, write_atomic
from pp_r2r.core.paper import PUBLISHED

__all__ = [
    "STATS_SCHEMA_ID",
    "STATS_SCHEMA_VERSION",
    "PARTS",
    "BINS",
    "SET_BINS",
    "TABLES",
    "FORMATS",
    "TABLE3_DEFINITION",
    "TABLE3_DEFINITION_MULTI",
    "SETS_DEFINITION",
    "DETOURS_DEFINITION_MULTI",
    "CSV_COLUMNS",
    "NA",
    "DisplayTable",
    "StatsReport",
    "summary",
    "share",
    "histogram",
    "deletable_bin",
    "set_bin",
    "deletion_setting",
    "viewpoint_thirds",
    "step_thirds",
    "dataset_stats",
    "r2r_stats",
    "input_kind",
    "collect_stats",
    "select",
    "compare_with_paper",
    "display_tables",
    "render_markdown",
    "render_csv",
    "render_latex",
    "render_json",
    "render",
    "stats_report",
]

T = TypeVar("T")

STATS_SCHEMA_VERSION = "1.0.0"
STATS_SCHEMA_ID = "https://pp-r2r.github.io/schemas/1.0.0/stats.schema.json"

PARTS = ("beginning", "middle", "end")
"""The thirds of a path, in path order."""
BINS = ("1-2", "3-4", "5+")
"""Table 2's classes of ``k``, the number of deletable steps of a perturbable path."""
SET_BINS = ("1", "2-3", "4-7", "8-15", "16+")
"""``--deletions K >= 2``: classes of the number of qualifying deletion sets of a perturbable
path, doubling in width."""
TABLES = ("1", "2", "3", "detours", "scans", "all")
"""What ``--table`` selects: the paper's Tables 1-3, the detour statistics, the per-scan counts."""
FORMATS = ("markdown", "csv", "latex", "json")

TABLE3_DEFINITION = (
    "Thirds: viewpoint i (0-based) of an n-viewpoint path lies in third floor((6i+3)/(2n)) "
    "(0 beginning, 1 middle, 2 end), the third that holds the centre of its 1/n share of the "
    "path; a step (edge) lies in every third that holds one of its two viewpoints; a path counts "
    "for a third when one of its deletable steps lies in it. For 6 viewpoints the thirds are "
    "viewpoints 1-2, 3-4 and 5-6, as in the paper's footnote."
)

TABLE3_DEFINITION_MULTI = (
    "Thirds as for one deletion: viewpoint i (0-based) of an n-viewpoint path lies in third "
    "floor((6i+3)/(2n)) and a step in every third that holds one of its two viewpoints. With "
    "K deletions a path counts for a third when one of its deleted steps (a step of one of its "
    "episodes' sets) lies in it; deleted steps: every deleted step of every episode, counted in "
    "each third it lies in (shares of all deleted steps, so they add up to 100% or more)."
)
SETS_DEFINITION = (
    "Candidate sets: every set of K deletable steps of a path (with --consecutive only runs of "
    "K consecutive steps); a set qualifies when, with all its K edges removed, the goal stays "
    "reachable from each cut point, and gives one episode. Qualifying sets are counted per "
    "perturbable path (a path with one at least); candidate and rejected sets over every path "
    "of the split."
)
DETOURS_DEFINITION_MULTI = (
    "With K deletions an episode takes one detour per deleted step its ground truth meets (a "
    "rejoin or replan detour may pass later deleted steps, so there may be fewer than K). "
    "Rejoin offset, rejoin next / goal and backtracking are per detour; a detour backtracks "
    "when it passes through a viewpoint the perturbation-aware path had left before the "
    "detour's start. Detour length: metres of each detour."
)

_SECTIONS = {"1": "table1", "2": "table2", "3": "table3", "detours": "detours"}


def _identity(iterable: Iterable[T], label: str) -> Iterable[T]:
    return iterable


# --- pure building blocks --------------------------------------------------------------------


def summary(values: Iterable[float]) -> dict:
    """Count, mean, minimum, median and maximum of ``values`` (``None`` when there are none).

    The mean is computed with :func:`math.fsum`, so it does not depend on the order of the
    values beyond the last bit.

    >>> summary([3, 1, 2, 10])
    {'count': 4, 'mean': 4.0, 'min': 1, 'median': 2.5, 'max': 10}
    >>> summary([1, 3])["median"], summary([1.0, 3.0])["median"]
    (2, 2.0)
    >>> summary([])
    {'count': 0, 'mean': None, 'min': None, 'median': None, 'max': None}
    """
    v = list(values)
    if not v:
        return {"count": 0, "mean": None, "min": None, "median": None, "max": None}
    mid = statistics.median(v)
    if all(isinstance(x, int) for x in v) and float(mid).is_integer():
        mid = int(mid)  # the median of [1, 3] is 2, like that of [1, 2, 3]
    return {"count": len(v), "mean": math.fsum(v) / len(v), "min": min(v), "median": mid,
            "max": max(v)}


def share(count: int, total: int) -> dict:
    """``count`` of ``total`` as a count and a percentage (``None`` of nothing).

    >>> share(1, 8), share(0, 0)
    ({'count': 1, 'pct': 12.5}, {'count': 0, 'pct': None})
    """
    return {"count": count, "pct": 100 * count / total if total else None}


def histogram(values: Iterable[int]) -> list[dict]:
    """How often each value occurs, in increasing order of value.

    >>> histogram([2, 1, 2])
    [{'value': 1, 'count': 1}, {'value': 2, 'count': 2}]
    """
    return [{"value": v, "count": n} for v, n in sorted(Counter(values).items())]


def deletable_bin(k: int) -> str:
    """Table 2's class of a path with ``k >= 1`` deletable steps: ``1-2``, ``3-4`` or ``5+``.

    >>> [deletable_bin(k) for k in (1, 2, 3, 4, 5, 6)]
    ['1-2', '1-2', '3-4', '3-4', '5+', '5+']
    """
    if k < 1:
        raise ValueError(f"a perturbable path has at least one deletable step, not {k}")
    return BINS[0] if k <= 2 else BINS[1] if k <= 4 else BINS[2]


def set_bin(n: int) -> str:
    """The class of a perturbable path with ``n >= 1`` qualifying deletion sets (:data:`SET_BINS`).

    >>> [set_bin(n) for n in (1, 2, 3, 4, 7, 8, 15, 16, 45)]
    ['1', '2-3', '2-3', '4-7', '4-7', '8-15', '8-15', '16+', '16+']
    """
    if n < 1:
        raise ValueError(f"a perturbable path has at least one qualifying set, not {n}")
    return SET_BINS[min(n.bit_length() - 1, len(SET_BINS) - 1)]


def deletion_setting(config: dict) -> tuple[int, bool, str]:
    """``(K, consecutive, gt_policy)`` of a manifest's (or a statistics') ``config``.

    Datasets built before ``--deletions`` and ``--gt-policy`` existed are ``K = 1``, not
    consecutive, ``rejoin``.

    >>> deletion_setting({"radius": "none"})
    (1, False, 'rejoin')
    >>> deletion_setting({"deletions": 3, "consecutive": True, "gt_policy": "replan"})
    (3, True, 'replan')
    """
    return (config.get("deletions", 1), bool(config.get("consecutive", False)),
            config.get("gt_policy", "rejoin"))


def viewpoint_thirds(n: int) -> list[str]:
    """The third (beginning, middle, end) of each viewpoint of an ``n``-viewpoint path.

    Viewpoint ``i`` (0-based) lies in third ``floor((6i + 3) / (2n))``: the third of the path
    that holds the centre of its ``1/n`` share. The paper defines only ``n = 6`` (viewpoints
    1-2, 3-4, 5-6); this rule gives that and is the same read from either end (reversing the
    path swaps beginning and end), no viewpoint sits on a boundary, and the beginning and the
    end always get as many viewpoints as each other.

    >>> viewpoint_thirds(6)
    ['beginning', 'beginning', 'middle', 'middle', 'end', 'end']
    >>> [viewpoint_thirds(n).count("middle") for n in (4, 5, 6, 7)]
    [2, 1, 2, 3]
    """
    if n < 0:
        raise ValueError(f"a path cannot have {n} viewpoints")
    return [PARTS[(6 * i + 3) // (2 * n)] for i in range(n)]


def step_thirds(n: int) -> list[tuple[str, ...]]:
    """The thirds each step ``t`` (edge ``v_t v_{t+1}``) of an ``n``-viewpoint path lies in.

    A step lies in every third that holds one of its two viewpoints (see
    :func:`viewpoint_thirds`), so a step across a boundary lies in both thirds: deleting it cuts
    the path in both. Every step lies in one or two thirds; from 3 viewpoints on, every third
    has a step.

    >>> step_thirds(6)
    [('beginning',), ('beginning', 'middle'), ('middle',), ('middle', 'end'), ('end',)]
    >>> step_thirds(2)
    [('beginning', 'end')]
    """
    parts = viewpoint_thirds(n)
    return [tuple(p for p in PARTS if p in (parts[t], parts[t + 1])) for t in range(n - 1)]


# --- reading a dataset directory ------------------------------------------------------------


def _is(value, kind: str) -> bool:
    if kind == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == "number":
        return (
            isinstance(value, (int, float))
            and not isinstance(value, bool)
            and math.isfinite(value)
        )
    return isinstance(value, {"string": str, "list": list, "object": dict, "boolean": bool}[kind])


_ARTICLE = {"integer": "an integer", "number": "a finite number", "string": "a string",
            "list": "a list", "object": "an object", "boolean": "a boolean"}


def _field(obj: dict, key: str, kind: str, where: str, prefix: str = ""):
    value = obj.get(key)
    if not _is(value, kind):
        raise InputError(f"{where}: field '{prefix}{key}' is missing or not {_ARTICLE[kind]}")
    return value


def _check_record(rec, where: str, k: int = 1) -> tuple[list[int], list[tuple]]:
    """The deletable steps of one deletable-edge record and its candidate sets.

    The candidate sets are ``(steps, reason)`` pairs, ``reason`` ``None`` for a qualifying set:
    for ``k = 1`` one ``((t,), None)`` per deletable step ``t``, for ``k >= 2`` the record's
    ``sets``, after checking them (``k`` increasing steps, each deletable).
    """
    if not isinstance(rec, dict):
        raise InputError(f"{where}: expected an object, got {type(rec).__name__}")
    _field(rec, "scan", "string", where)
    path = _field(rec, "path", "list", where)
    if not path:
        raise InputError(f"{where}: field 'path' is empty")
    steps = _field(rec, "steps", "list", where)
    if len(steps) != len(path) - 1:
        raise InputError(
            f"{where}: field 'steps' has {len(steps)} items for a path of {len(path)} viewpoints"
        )
    deletable = []
    for n, s in enumerate(steps):
        if not isinstance(s, dict):
            raise InputError(f"{where}: field 'steps[{n}]' is not an object")
        if _field(s, "step", "integer", where, f"steps[{n}].") != n:
            raise InputError(f"{where}: field 'steps[{n}].step' is {s['step']}, expected {n}")
        if _field(s, "deletable", "boolean", where, f"steps[{n}]."):
            deletable.append(n)
    if k == 1:
        return deletable, [((t,), None) for t in deletable]
    ok = set(deletable)
    candidates = []
    for n, c in enumerate(_field(rec, "sets", "list", where)):
        if not isinstance(c, dict):
            raise InputError(f"{where}: field 'sets[{n}]' is not an object")
        ts = _field(c, "steps", "list", where, f"sets[{n}].")
        if (len(ts) != k or not all(_is(t, "integer") for t in ts)
                or any(b <= a for a, b in zip(ts, ts[1:]))):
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
        reason = c.get("reason")
        if reason is not None and not isinstance(reason, str):
            raise InputError(f"{where}: field 'sets[{n}].reason' is neither null nor a string")
        candidates.append((tuple(ts), reason))
    return deletable, candidates


def _episode_cuts(e, where: str) -> Cuts:
    """The :class:`~pp_r2r.core.entry.Cuts` of one episode, after checking the fields used."""
    if not isinstance(e, dict):
        raise InputError(f"{where}: expected an object, got {type(e).__name__}")
    for key, kind in (("path", "list"), ("distance", "number"), ("original_path", "list"),
                      ("original_distance", "number"), ("perturbation", "object")):
        _field(e, key, kind, where)
    p = e["perturbation"]
    pre = "perturbation."
    if "steps" in p:  # several deletions (pp_r2r.core.entry)
        ts = _field(p, "steps", "list", where, pre)
        if not ts or not all(_is(t, "integer") for t in ts):
            raise InputError(f"{where}: field 'perturbation.steps' is not a list of step numbers")
        _field(p, "deleted_edges", "list", where, pre)
        _field(p, "nearest_alternatives", "list", where, pre)
        for n, d in enumerate(_field(p, "detours", "list", where, pre)):
            if not isinstance(d, dict):
                raise InputError(f"{where}: field 'perturbation.detours[{n}]' is not an object")
            for key, kind in (("step", "integer"), ("rejoin_index", "integer"),
                              ("rejoin_node", "string"), ("path", "list"), ("length", "number")):
                _field(d, key, kind, where, f"{pre}detours[{n}].")
        if "radius" not in p:
            raise InputError(f"{where}: field 'perturbation.radius' is missing")
    else:
        for key, kind in (("step", "integer"), ("rejoin_index", "integer"), ("detour", "list"),
                          ("deleted_edge", "list"), ("rejoin_node", "string"),
                          ("detour_length", "number")):
            _field(p, key, kind, where, pre)
    try:
        return cuts_of(p)
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(f"{where}: field 'perturbation' is malformed ({err!r})") from err


def _schema_path(err) -> str:
    out = ""
    for part in err.absolute_path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _read_manifest(directory: Path) -> tuple[dict, bytes, Path]:
    import jsonschema

    from pp_r2r.io.schemas import load_schema

    if not directory.exists():
        raise InputError(
            f"{directory}: dataset directory not found - pass the OUT/NAME/VERSION folder that "
            "pp-r2r build wrote"
        )
    if not directory.is_dir():
        raise InputError(
            f"{directory}: not a directory - pass a dataset directory, or --connectivity DIR "
            "with R2R files"
        )
    path = directory / "manifest.json"
    try:
        raw = path.read_bytes()
    except FileNotFoundError as err:
        raise InputError(
            f"{directory}: no manifest.json, so not a finished dataset directory - build one "
            "with pp-r2r build"
        ) from err
    except OSError as err:
        raise InputError(f"{path}: cannot read: {err}") from err
    try:
        manifest = orjson.loads(raw)
    except orjson.JSONDecodeError as err:
        raise InputError(f"{path}: not valid JSON ({err})") from err
    schema = load_schema("manifest")
    validator = jsonschema.validators.validator_for(schema)(schema)
    err = jsonschema.exceptions.best_match(validator.iter_errors(manifest))
    if err is not None:
        where = _schema_path(err)
        raise InputError(f"{path}: " + (f"field '{where}': " if where else "") + err.message)
    return manifest, raw, path


class _GraphLengths:
    """Path lengths on the connectivity graph, from the files the manifest records."""

    def __init__(self, connectivity, manifest: dict, manifest_path: Path):
        from pp_r2r.io.connectivity import ConnectivityStore

        self.store = ConnectivityStore(connectivity)
        self.recorded = {f["scan"]: f for f in manifest["inputs"]["connectivity"]}
        self.manifest_path = manifest_path
        self.checked: set[str] = set()

    def __call__(self, scan: str, path: list, where: str) -> float:
        from pp_r2r.core.perturb import path_length

        G = self.store.graph(scan)
        if scan not in self.checked:
            f = next(f for f in self.store.files if f.scan == scan)
            rec = self.recorded.get(scan)
            if rec is None or rec["sha256"] != f.sha256:
                raise InputError(
                    f"{self.store.directory / f.file}: not the file {self.manifest_path} records "
                    "(inputs.connectivity: SHA-256 differs or scan missing) - pass the "
                    "connectivity folder the dataset was built from"
                )
            self.checked.add(scan)
        for k, (a, b) in enumerate(zip(path, path[1:])):
            if not G.has_edge(a, b):
                raise InputError(
                    f"{where}: field 'path[{k + 1}]': {b} is not a navigable neighbour of "
                    f"path[{k}] {a} in scan {scan}"
                )
        return path_length(G, path)


def _split_stats(
    split: dict, directory: Path, lengths, unknown_in: list[str], deletions: int = 1
) -> tuple[dict, list]:
    """One split's sections, and ``(scan, episodes)`` per record for the per-scan table.

    ``deletions`` is the build's number of deletions per episode (the manifest's
    ``config.deletions``, ``K``); the module's Definitions say what changes from ``K = 2`` on.
    """
    name = split["name"]
    efile = directory / split["file"]
    ofile = directory / split["deletable_edges"]["file"]
    records = read_entries(ofile)
    episodes = read_entries(efile)
    cuts = [_episode_cuts(e, f"{efile}: entry {j}") for j, e in enumerate(episodes)]

    mpath = directory / "manifest.json"
    if len(records) != split["num_input_paths"] or len(episodes) != split["num_examples"]:
        raise InputError(
            f"{mpath}: split '{name}': num_input_paths {split['num_input_paths']} and "
            f"num_examples {split['num_examples']}, but {ofile.name} holds {len(records)} "
            f"records and {efile.name} {len(episodes)} entries - the directory is inconsistent "
            "(pp-r2r validate tells where)"
        )

    # Episodes follow their input paths in order, one per qualifying set (one per deletable
    # step for k = 1) in the table's order: match them by position, so that any id scheme
    # (integer, string, none) works.
    r2r_steps, r2r_dist, ks, n_sets, per_scan = [], [], [], [], []
    parts_hit: Counter = Counter()
    step_parts: Counter = Counter()
    rejected: Counter = Counter()
    n_candidates = n_deleted = without_set = unknown = 0
    j = 0
    for i, rec in enumerate(records):
        where = f"{ofile}: entry {i}"
        deletable, candidates = _check_record(rec, where, deletions)
        qualifying = [ts for ts, reason in candidates if reason is None]
        mine = episodes[j : j + len(qualifying)]
        for n, (e, ts) in enumerate(zip(mine, qualifying)):
            if cuts[j + n].steps != ts or e["original_path"] != rec["path"]:
                what = f"step {ts[0]}" if deletions == 1 else f"steps {list(ts)}"
                raise InputError(
                    f"{efile}: entry {j + n}: expected the episode of {what} of {ofile.name} "
                    f"entry {i} - the split file and its deletable-edge table disagree "
                    "(pp-r2r validate tells where)"
                )
        if len(mine) < len(qualifying):
            raise InputError(
                f"{efile}: ends before the episodes of {ofile.name} entry {i} - the split file "
                "and its deletable-edge table disagree (pp-r2r validate tells where)"
            )
        j += len(qualifying)
        path = rec["path"]
        r2r_steps.append(len(path))
        if mine:
            r2r_dist.append(mine[0]["original_distance"])
        elif lengths is not None:
            r2r_dist.append(lengths(rec["scan"], path, where))
        else:
            unknown += 1
        per_scan.append((rec["scan"], len(qualifying)))
        if deletions > 1:
            n_candidates += len(candidates)
            rejected.update(reason for _, reason in candidates if reason is not None)
            without_set += bool(deletable) and not qualifying
        if qualifying:
            ks.append(len(deletable))
            n_sets.append(len(qualifying))
            thirds = step_thirds(len(path))
            parts_hit.update({p for ts in qualifying for t in ts for p in thirds[t]})
            if deletions > 1:
                for ts in qualifying:
                    n_deleted += len(ts)
                    for t in ts:
                        step_parts.update(thirds[t])
    if j != len(episodes):
        what = "deletable step" if deletions == 1 else "qualifying set"
        raise InputError(
            f"{efile}: entry {j}: no {what} of {ofile.name} left for it - the split file "
            "and its deletable-edge table disagree (pp-r2r validate tells where)"
        )
    if len(ks) != split["num_perturbable_paths"]:
        what = "a deletable step" if deletions == 1 else "a qualifying set"
        raise InputError(
            f"{mpath}: split '{name}': num_perturbable_paths is {split['num_perturbable_paths']}, "
            f"but {ofile.name} has {len(ks)} paths with {what}"
        )
    if deletions > 1:
        recorded = split.get("sets_rejected", {})
        if recorded != dict(rejected):
            raise InputError(
                f"{mpath}: split '{name}': field 'sets_rejected' is {recorded}, but the sets of "
                f"{ofile.name} reject {dict(sorted(rejected.items()))} - the directory is "
                "inconsistent (pp-r2r validate tells where)"
            )
        recorded = split["paths_skipped"].get("no_deletion_set", 0)
        if recorded != without_set:
            raise InputError(
                f"{mpath}: split '{name}': field 'paths_skipped.no_deletion_set' is {recorded}, "
                f"but {ofile.name} has {without_set} paths with deletable steps and no "
                "qualifying set"
            )
    if unknown:
        unknown_in.append(f"{name} {unknown} of {len(records)}")

    extra_steps = [len(e["path"]) - len(e["original_path"]) for e in episodes]
    offsets, detour_lengths, per_episode = [], [], []
    at_goal = backtracking = 0
    for j, (e, c) in enumerate(zip(episodes, cuts)):
        original, walked, pos = e["original_path"], [], 0
        per_episode.append(len(c.detours))
        for n, d in enumerate(c.detours):
            if d.step < pos:
                raise InputError(
                    f"{efile}: entry {j}: field 'perturbation.detours[{n}].step' is {d.step}, "
                    f"before the previous detour's rejoin index {pos}"
                )
            walked.extend(original[pos : d.step])
            offsets.append(d.rejoin_index - d.step)
            detour_lengths.append(d.length)
            at_goal += d.rejoin_index == len(original) - 1
            backtracking += not set(d.path[1:]).isdisjoint(walked)
            walked.extend(d.path[:-1])
            pos = d.rejoin_index
    n_ep, n_det = len(episodes), len(offsets)
    sections = {
        "table1": {
            "r2r": {
                "trajectories": len(records),
                "steps": summary(r2r_steps),
                "distance": None if unknown else summary(r2r_dist),
            },
            "pp_r2r": {
                "trajectories": len(ks),
                "episodes": n_ep,
                "steps": summary(len(e["path"]) for e in episodes),
                "distance": summary(e["distance"] for e in episodes),
            },
        },
        "table2": {
            "paths": len(ks),
            "deletable_steps": summary(ks),
            "histogram": histogram(ks),
            "bins": {b: share(sum(deletable_bin(k) == b for k in ks), len(ks)) for b in BINS},
        },
        "table3": {"paths": len(ks), **{p: share(parts_hit[p], len(ks)) for p in PARTS}},
        "detours": {
            "episodes": n_ep,
            "extra_steps": summary(extra_steps),
            "extra_steps_histogram": histogram(extra_steps),
            "extra_metres": summary(e["distance"] - e["original_distance"] for e in episodes),
            "rejoin_offset": summary(offsets),
            "rejoin_offset_histogram": histogram(offsets),
            "rejoin_at_next": share(sum(o == 1 for o in offsets), n_det),
            "rejoin_at_goal": share(at_goal, n_det),
            "backtracking": share(backtracking, n_det),
        },
    }
    if deletions > 1:
        n_rejected = sum(rejected.values())
        sections["table2"]["sets"] = {
            "per_path": summary(n_sets),
            "histogram": histogram(n_sets),
            "bins": {b: share(sum(set_bin(n) == b for n in n_sets), len(n_sets))
                     for b in SET_BINS},
            "candidates": n_candidates,
            "rejected": share(n_rejected, n_candidates),
            "rejected_by_reason": dict(sorted(rejected.items())),
            "paths_without_set": without_set,
        }
        sections["table3"]["deleted_steps"] = {
            "count": n_deleted, **{p: share(step_parts[p], n_deleted) for p in PARTS}
        }
        sections["detours"].update({
            "detours": n_det,
            "detours_per_episode": summary(per_episode),
            "detours_per_episode_histogram": histogram(per_episode),
            "detour_length": summary(detour_lengths),
        })
    out = {
        "name": name,
        "file": split["file"],
        **sections,
        "paths_skipped": split["paths_skipped"],
        "steps_rejected": split["steps_rejected"],
    }
    return out, per_scan


def dataset_stats(directory: str | os.PathLike, *, connectivity=None) -> dict:
    """Tables 1-3, detour statistics and per-scan counts of a PP-R2R dataset directory.

    Parameters
    ----------
    directory : path
        ``OUT/NAME/VERSION`` as ``pp-r2r build`` writes it: ``manifest.json``, the split files
        (JSON array or JSON Lines, maybe gzipped) and ``deletable_edges/``.
    connectivity : path, optional
        The connectivity folder the dataset was built from. Only needed for the R2R distance of
        paths with no deletable step (see the module's Definitions); its files are checked
        against the SHA-256 the manifest records.

    Returns
    -------
    dict
        JSON-ready, valid against ``schemas/stats.schema.json``: ``source``, ``config``,
        ``splits`` (per split ``table1``, ``table2``, ``table3``, ``detours``), ``scans``,
        ``radius`` and ``notes`` (``{"table", "text"}``: what a table cannot show, and why).
        For a ``--deletions K >= 2`` dataset ``config`` also holds ``deletions``,
        ``consecutive`` and ``gt_policy``, and the sections the fields of the module's
        Definitions (``table2.sets``, ``table3.deleted_steps``, the per-detour counts).

    Raises
    ------
    InputError
        The directory or a file in it is missing, not valid JSON, misses a field the statistics
        need (the message names the file, the entry and the field), or disagrees with the
        manifest's counts (for ``K >= 2`` also its ``sets_rejected`` and
        ``paths_skipped.no_deletion_set``).
    ConnectivityError
        A connectivity file is missing or malformed.
    """
    directory = Path(directory)
    manifest, raw, mpath = _read_manifest(directory)
    lengths = _GraphLengths(connectivity, manifest, mpath) if connectivity is not None else None
    unknown: list[str] = []
    deletions, consecutive, policy = deletion_setting(manifest["config"])
    splits, scans = [], {}
    for split in manifest["splits"]:
        stats, per_scan = _split_stats(split, directory, lengths, unknown, deletions)
        splits.append(stats)
        for scan, made in per_scan:
            row = scans.setdefault(
                scan, {"scan": scan, "splits": [], "num_input_paths": 0,
                       "num_perturbable_paths": 0, "num_episodes": 0}
            )
            if split["name"] not in row["splits"]:
                row["splits"].append(split["name"])
            row["num_input_paths"] += 1
            row["num_perturbable_paths"] += made > 0
            row["num_episodes"] += made
    per_scan_r = manifest["radius_per_scan"] or {}
    for row in scans.values():
        row["radius"] = per_scan_r.get(row["scan"])
    setting = manifest["config"]["radius"]
    radii = [row["radius"] for row in scans.values() if row["radius"] is not None]
    notes = []
    if unknown:
        notes.append({"table": "1", "text": (
            "R2R distance unknown where paths were not perturbed (" + ", ".join(unknown)
            + " paths): the dataset does not hold their length - pass --connectivity DIR to "
            "measure them on the graph"
        )})
    config: dict = {"radius": setting}
    definitions = {"table3": TABLE3_DEFINITION}
    if deletions > 1:  # a K = 1 dataset's output stays as it was
        config.update(deletions=deletions, consecutive=consecutive, gt_policy=policy)
        definitions = {"table2": SETS_DEFINITION, "table3": TABLE3_DEFINITION_MULTI,
                       "detours": DETOURS_DEFINITION_MULTI}
    elif policy != "rejoin":  # the paper's ground truth is rejoin: say when it is another
        config.update(gt_policy=policy)
    return {
        "schema": STATS_SCHEMA_ID,
        "schema_version": STATS_SCHEMA_VERSION,
        "generator": {"pp_r2r": __version__},
        "source": {
            "kind": "dataset",
            "name": manifest["name"],
            "version": manifest["version"],
            "manifest_sha256": sha256_bytes(raw),
            "annotations": [
                {"split": a["split"], "file": a["file"], "sha256": a["sha256"]}
                for a in manifest["inputs"]["annotations"]
            ],
        },
        "config": config,
        "tables": list(TABLES[:-1]),
        "definitions": definitions,
        "splits": splits,
        "scans": [scans[s] for s in sorted(scans)],
        "radius": None if setting == "none" else summary(radii),
        "notes": notes,
    }


def r2r_stats(
    connectivity: str | os.PathLike,
    annotations: Sequence,
    *,
    radius: str | float = "mean",
    deletions: int = 1,
    consecutive: bool = False,
    gt_policy: str = "rejoin",
    progress: Callable[[Iterable[T], str], Iterable[T]] = _identity,
) -> dict:
    """The statistics of the PP-R2R that R2R-format ``annotations`` give.

    Builds the dataset with :func:`pp_r2r.build.build_dataset` into a temporary folder (removed
    afterwards) and returns :func:`dataset_stats` of it, measured with ``connectivity``;
    ``source.kind`` is then ``"r2r"``. ``radius``, ``deletions``, ``consecutive`` and
    ``gt_policy`` are the build's (default ``mean``, the paper's one deletion, ``rejoin``).
    """
    from pp_r2r.build import build_dataset

    with tempfile.TemporaryDirectory(prefix="pp-r2r-stats-") as tmp:
        result = build_dataset(connectivity, annotations, tmp, radius=radius,
                               deletions=deletions, consecutive=consecutive,
                               gt_policy=gt_policy, progress=progress)
        stats = dataset_stats(result.directory, connectivity=connectivity)
    stats["source"] = {"kind": "r2r", "annotations": stats["source"]["annotations"]}
    return stats


_BUILD_OPTIONS = ("--radius", "--deletions", "--consecutive", "--gt-policy")


def input_kind(
    inputs: Sequence[str],
    connectivity=None,
    radius=None,
    *,
    deletions: int | None = None,
    consecutive: bool | None = None,
    gt_policy: str | None = None,
) -> str:
    """``"dataset"`` or ``"r2r"``: what ``pp-r2r stats`` was given.

    One input and no ``connectivity`` is a dataset directory; with ``connectivity``, one input
    that is a directory is a dataset directory (the graphs then give the lengths of paths that
    were not perturbed), anything else R2R-format files. ``ValueError`` for a combination that
    makes no sense (a usage error): the build options ``radius``, ``deletions``,
    ``consecutive`` and ``gt_policy`` (``None``: not given) apply to R2R input only.
    """
    if not inputs:
        raise ValueError("give a dataset directory, or --connectivity DIR and R2R files")
    if connectivity is None:
        if len(inputs) > 1:
            raise ValueError(
                "several inputs are R2R files, which need --connectivity DIR "
                "(a dataset directory is given alone)"
            )
        kind = "dataset"
    else:
        kind = "dataset" if len(inputs) == 1 and Path(inputs[0]).is_dir() else "r2r"
    if kind == "dataset" and radius is not None:
        raise ValueError(
            "--radius applies to R2R input only; a dataset directory keeps the radius it was "
            "built with"
        )
    given = [o for o, v in zip(_BUILD_OPTIONS[1:], (deletions, consecutive, gt_policy))
             if v is not None]
    if kind == "dataset" and given:
        raise ValueError(
            f"{', '.join(given)} {'applies' if len(given) == 1 else 'apply'} to R2R input "
            "only; a dataset directory keeps the setting it was built with (manifest config)"
        )
    return kind


def collect_stats(
    inputs: Sequence[str],
    *,
    connectivity=None,
    radius: str | float | None = None,
    deletions: int | None = None,
    consecutive: bool | None = None,
    gt_policy: str | None = None,
    progress: Callable[[Iterable[T], str], Iterable[T]] = _identity,
) -> dict:
    """:func:`dataset_stats` or :func:`r2r_stats`, as :func:`input_kind` decides.

    The build options (``None``: not given, the build's default) are for R2R input only.
    """
    from pp_r2r.io.annotations import parse_annotation_arg

    kind = input_kind(inputs, connectivity, radius, deletions=deletions,
                      consecutive=consecutive, gt_policy=gt_policy)
    if kind == "dataset":
        return dataset_stats(inputs[0], connectivity=connectivity)
    sources = [parse_annotation_arg(a) for a in inputs]
    return r2r_stats(connectivity, sources, radius=radius or "mean",
                     deletions=deletions or 1, consecutive=bool(consecutive),
                     gt_policy=gt_policy or "rejoin", progress=progress)


# --- selection and comparison ---------------------------------------------------------------


def _tables(table: str) -> list[str]:
    if table not in TABLES:
        raise ValueError(f"unknown table {table!r}: expected one of {', '.join(TABLES)}")
    return list(TABLES[:-1]) if table == "all" else [table]


def select(stats: dict, table: str = "all") -> dict:
    """A copy of ``stats`` with only the sections of ``table`` (``"1"`` ... ``"all"``)."""
    chosen = _tables(table)
    drop = {s for t, s in _SECTIONS.items() if t not in chosen}
    out = {k: v for k, v in stats.items() if k not in ("splits", "scans", "radius", "tables")}
    out["tables"] = chosen
    out["splits"] = [{k: v for k, v in s.items() if k not in drop} for s in stats["splits"]]
    if "scans" in chosen:
        out["scans"], out["radius"] = stats["scans"], stats["radius"]
    out["notes"] = [n for n in stats["notes"] if n["table"] in chosen]
    if "comparison" in stats:
        out["comparison"] = [c for c in stats["comparison"] if c["table"] in chosen]
    return out


def _lookup(section: dict, metric: str):
    value = section
    for key in metric.split("."):
        if value is None:
            return None
        value = value[key]
    return value


def _fixed(x: float, d: int) -> str:
    """``x`` to ``d`` decimals, without the sign of a negative zero.

    >>> _fixed(-0.004, 2), _fixed(2.345, 1)
    ('0.00', '2.3')
    """
    text = f"{x:.{d}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def compare_with_paper(stats: dict) -> list[dict]:
    """Each published cell of Tables 1-3 (:data:`pp_r2r.core.paper.PUBLISHED`) beside the computed one.

    One row per published cell whose split (by name) and table are in ``stats``:
    ``table``, ``split``, ``metric``, ``computed`` (full precision, ``None`` if unknown),
    ``published``, ``decimals`` (of the published value), ``difference`` (``computed -
    published``) and ``match`` (whether the computed value, rounded as the paper rounds, is
    the published one).

    The paper's figures are for one deleted edge per episode. For a ``--deletions K >= 2``
    dataset each row also has ``comparable``: true only for Table 1's R2R cells (the input
    paths, the same whatever ``K``); the other rows keep ``computed`` and ``published`` but
    have no ``difference`` and no ``match`` (``None``).
    """
    k, _, policy = deletion_setting(stats["config"])
    multi = k > 1
    by_name = {s["name"]: s for s in stats["splits"]}
    rows = []
    for p in PUBLISHED:
        split = by_name.get(p.split)
        section = split.get(_SECTIONS[p.table]) if split else None
        if section is None:
            continue
        computed = _lookup(section, p.metric)
        if multi:
            comparable = p.table == "1" and p.metric.startswith("r2r.")
        else:  # another ground truth changes the new paths, not which steps are deletable
            comparable = policy == "rejoin" or p.metric not in _PATH_METRICS
        known = computed is not None and comparable
        row = {
            "table": p.table,
            "split": p.split,
            "metric": p.metric,
            "computed": computed,
            "published": p.value,
            "decimals": p.decimals,
            "difference": computed - p.value if known else None,
            "match": _fixed(computed, p.decimals) == p.text if known else None,
        }
        if multi or policy != "rejoin":
            row["comparable"] = comparable
        rows.append(row)
    return rows


# --- display tables (shared by Markdown and LaTeX) ------------------------------------------


@dataclass(frozen=True)
class DisplayTable:
    """A table of display strings: what Markdown and LaTeX render."""

    key: str
    title: str
    header: tuple[str, ...]
    align: str
    """One ``l`` or ``r`` per column."""
    rows: tuple[tuple[str, ...], ...]
    notes: tuple[str, ...] = ()


NA = "n/a"

_LABELS = {
    "r2r.trajectories": "R2R paths",
    "r2r.steps.mean": "R2R steps",
    "r2r.distance.mean": "R2R distance (m)",
    "pp_r2r.trajectories": "PP-R2R paths",
    "pp_r2r.steps.mean": "PP-R2R steps",
    "pp_r2r.distance.mean": "PP-R2R distance (m)",
    "deletable_steps.min": "deletable steps, min",
    "deletable_steps.max": "deletable steps, max",
    "deletable_steps.mean": "deletable steps, mean",
    "bins.1-2.pct": "1-2 deletable (%)",
    "bins.3-4.pct": "3-4 deletable (%)",
    "bins.5+.pct": "5+ deletable (%)",
    "beginning.pct": "beginning (%)",
    "middle.pct": "middle (%)",
    "end.pct": "end (%)",
}

_SUMMARY_NOTE = "Each mean is shown as mean (min / median / max)."


def _count(n: int | None) -> str:
    return NA if n is None else f"{n:,}"


def _num(x, d: int) -> str:
    if x is None:
        return NA
    return str(x) if isinstance(x, int) else _fixed(x, d)


def _stat(s: dict | None, d: int) -> str:
    if s is None or not s["count"]:
        return NA
    spread = " / ".join(_num(s[k], d) for k in ("min", "median", "max"))
    return f"{_fixed(s['mean'], d)} ({spread})"


def _pct(s: dict) -> str:
    return NA if s["pct"] is None else _fixed(s["pct"], 2)


def _signed(x: float, d: int) -> str:
    """``x`` to ``d`` decimals with its sign, zero without one.

    >>> _signed(-0.9999999999999982, 1), _signed(4.31, 2), _signed(-1e-15, 1)
    ('-1.0', '+4.31', '0.0')
    """
    text = f"{x:+.{d}f}"
    return _fixed(0, d) if float(text) == 0 else text


def _setting(stats: dict) -> str:
    """What a title adds for a ``--deletions K >= 2`` dataset, or for another ground truth than
    the paper's (nothing for the paper's setting, ``K = 1`` and ``rejoin``).

    >>> _setting({"config": {"radius": "none"}})
    ''
    >>> _setting({"config": {"deletions": 2, "consecutive": True, "gt_policy": "replan"}})
    ' (K = 2 consecutive deletions per episode, ground truth replan)'
    >>> _setting({"config": {"radius": "none", "gt_policy": "local-detour"}})
    ' (ground truth local-detour)'
    """
    k, consecutive, policy = deletion_setting(stats["config"])
    if k == 1:
        return "" if policy == "rejoin" else f" (ground truth {policy})"
    kind = " consecutive" if consecutive else ""
    return f" (K = {k}{kind} deletions per episode, ground truth {policy})"


_PATH_METRICS = ("pp_r2r.steps.mean", "pp_r2r.distance.mean")
"""Published cells that measure the new paths (and so depend on the ground-truth policy)."""


def _multi(stats: dict) -> bool:
    return deletion_setting(stats["config"])[0] > 1


def _table1(stats: dict) -> list[DisplayTable]:
    rows = []
    for s in stats["splits"]:
        r, p = s["table1"]["r2r"], s["table1"]["pp_r2r"]
        rows.append((s["name"], _count(r["trajectories"]), _stat(r["steps"], 1),
                     _stat(r["distance"], 1), _count(p["trajectories"]), _count(p["episodes"]),
                     _stat(p["steps"], 1), _stat(p["distance"], 1)))
    note = (_SUMMARY_NOTE + " Steps count viewpoints. R2R: every input path; PP-R2R paths: those "
            "with a deletable step; PP-R2R steps and distance: over every perturbed episode.")
    if _multi(stats):
        k = deletion_setting(stats["config"])[0]
        note = (_SUMMARY_NOTE + " Steps count viewpoints. R2R: every input path; PP-R2R "
                f"paths: those with a qualifying set of K = {k} deletable steps; PP-R2R steps "
                f"and distance: over every perturbed episode, each with its {k} deleted edges "
                "(the paper's PP-R2R deletes one).")
    return [DisplayTable(
        "1", "Table 1. R2R and PP-R2R: trajectories, steps and distance" + _setting(stats),
        ("split", "R2R paths", "R2R steps", "R2R distance (m)", "PP-R2R paths",
         "PP-R2R episodes", "PP-R2R steps", "PP-R2R distance (m)"),
        "lrrrrrrr", tuple(rows), (note,),
    )]


def _table2(stats: dict) -> list[DisplayTable]:
    rows = []
    for s in stats["splits"]:
        t = s["table2"]
        rows.append((s["name"], _count(t["paths"]), _stat(t["deletable_steps"], 2),
                     *(_pct(t["bins"][b]) for b in BINS)))
    note = (_SUMMARY_NOTE + " Shares of perturbable paths with 1-2, 3-4 and 5 or more deletable "
            "steps (the paper's 1-2 / 2-4 / 4-6).")
    if not _multi(stats):
        return [DisplayTable(
            "2", "Table 2. Deletable steps per perturbable path",
            ("split", "perturbable paths", "deletable steps", "1-2 (%)", "3-4 (%)", "5+ (%)"),
            "lrrrrr", tuple(rows), (note,),
        )]
    k = deletion_setting(stats["config"])[0]
    setting = _setting(stats)
    note += (f" Deletable steps are Algorithm 1's, each on its own; a perturbable path has a "
             f"qualifying set of K = {k} of them, so at least {k}.")
    sets = []
    for s in stats["splits"]:
        t = s["table2"]["sets"]
        sets.append((s["name"], _count(s["table2"]["paths"]), _stat(t["per_path"], 2),
                     *(_pct(t["bins"][b]) for b in SET_BINS), _count(t["candidates"]),
                     _pct(t["rejected"]), _count(t["paths_without_set"])))
    return [
        DisplayTable(
            "2", "Table 2. Deletable steps per perturbable path" + setting,
            ("split", "perturbable paths", "deletable steps", "1-2 (%)", "3-4 (%)", "5+ (%)"),
            "lrrrrr", tuple(rows), (note,),
        ),
        DisplayTable(
            "2-sets", "Table 2b. Qualifying deletion sets per perturbable path" + setting,
            ("split", "perturbable paths", "qualifying sets",
             *(f"{b} (%)" for b in SET_BINS), "candidate sets", "rejected (%)",
             "paths without a set"),
            "lrrrrrrrrrr", tuple(sets),
            (_SUMMARY_NOTE + " " + SETS_DEFINITION + " Shares of perturbable paths by their "
             "number of qualifying sets; rejected: candidate sets the joint rule rejected; "
             "paths without a set: paths with deletable steps but no qualifying set.",),
        ),
    ]


def _table3(stats: dict) -> list[DisplayTable]:
    rows = []
    multi = _multi(stats)
    for s in stats["splits"]:
        t = s["table3"]
        row = (s["name"], _count(t["paths"]), *(_pct(t[p]) for p in PARTS))
        if multi:
            d = t["deleted_steps"]
            row += (_count(d["count"]), *(_pct(d[p]) for p in PARTS))
        rows.append(row)
    if not multi:
        return [DisplayTable(
            "3", "Table 3. Perturbable paths with a deletable step in each third",
            ("split", "perturbable paths", "beginning (%)", "middle (%)", "end (%)"),
            "lrrrr", tuple(rows), (TABLE3_DEFINITION,),
        )]
    return [DisplayTable(
        "3", "Table 3. Perturbable paths with a deleted step in each third" + _setting(stats),
        ("split", "perturbable paths", "beginning (%)", "middle (%)", "end (%)",
         "deleted steps", "beginning (% of steps)", "middle (% of steps)", "end (% of steps)"),
        "lrrrrrrrr", tuple(rows), (TABLE3_DEFINITION_MULTI,),
    )]


def _detours(stats: dict) -> list[DisplayTable]:
    multi = _multi(stats)
    rows = []
    for s in stats["splits"]:
        t = s["detours"]
        extra = ((_count(t["detours"]), _stat(t["detours_per_episode"], 2),
                  _stat(t["detour_length"], 1)) if multi else ())
        rows.append((s["name"], _count(t["episodes"]), *extra, _stat(t["extra_steps"], 1),
                     _stat(t["extra_metres"], 1), _stat(t["rejoin_offset"], 1),
                     _pct(t["rejoin_at_next"]), _pct(t["rejoin_at_goal"]),
                     _pct(t["backtracking"])))
    notes = (_SUMMARY_NOTE + " Extra steps and metres: the perturbation-aware path over the "
             "original. Rejoin offset: rejoin index minus the deleted step (1: the detour rejoins "
             "at the far end of the deleted edge); rejoin next and goal: shares of "
             f"{'detours' if multi else 'episodes'} rejoining there. Backtracking: the detour "
             "passes through a viewpoint the path had already left.",)
    header: tuple[str, ...] = ("split", "episodes")
    if multi:
        notes += (DETOURS_DEFINITION_MULTI,)
        header += ("detours", "detours per episode", "detour length (m)")
    header += ("extra steps", "extra metres", "rejoin offset", "rejoin next (%)",
               "rejoin goal (%)", "backtracking (%)")
    return [DisplayTable(
        "detours", "Detours of the perturbed episodes" + _setting(stats), header,
        "l" + "r" * (len(header) - 1), tuple(rows), notes,
    )]


def _scans(stats: dict) -> list[DisplayTable]:
    rows = tuple(
        (r["scan"], " ".join(r["splits"]), _count(r["num_input_paths"]),
         _count(r["num_perturbable_paths"]), _count(r["num_episodes"]),
         "none" if r["radius"] is None else _fixed(r["radius"], 3))
        for r in stats["scans"]
    )
    setting = stats["config"]["radius"]
    note = f"Radius setting: {setting}."
    if stats["radius"] is not None:
        note += f" r over the scans (m): {_stat(stats['radius'], 3)}."
    return [DisplayTable(
        "scans", "Scans" + _setting(stats),
        ("scan", "splits", "input paths", "perturbable paths", "episodes", "r (m)"),
        "llrrrr", rows, (note,),
    )]


def _comparison(stats: dict, rows: list[dict], table: str) -> DisplayTable:
    out = []
    for c in rows:
        if c["table"] != table:
            continue
        d = c["decimals"]
        computed = c["computed"]
        if computed is None:
            shown = diff = equal = NA
        elif not c.get("comparable", True):
            shown = f"{computed:,}" if isinstance(computed, int) else _fixed(computed, d)
            diff, equal = NA, "not comparable"
        else:
            shown = f"{computed:,}" if isinstance(computed, int) else _fixed(computed, d)
            diff = _signed(float(_fixed(computed, d)) - c["published"], d)
            equal = "yes" if c["match"] else "no"
        published = f"{c['published']:,}" if d == 0 else _fixed(c["published"], d)
        out.append((c["split"], _LABELS[c["metric"]], shown, published, diff, equal))
    notes = ("Computed values rounded as the paper rounds; difference = computed - paper.",)
    if table == "2":
        notes += ("The paper gives min / max / mean deletable steps (1 / 6 / 4) once for all "
                  "of PP-R2R; they are compared with each split.",)
    k, _, policy = deletion_setting(stats["config"])
    if k > 1:
        which = ("only its R2R cells (the input paths) are compared" if table == "1"
                 else "none of its cells is comparable")
        notes += (f"The paper's figures are for one deleted edge per episode (K = 1); this "
                  f"dataset deletes K = {k}, so {which}.",)
    elif policy != "rejoin" and table == "1":
        notes += (f"The paper's ground truth is rejoin (Eq. 2-3); this dataset's is {policy}, "
                  "so its PP-R2R steps and distance are not compared.",)
    return DisplayTable(
        f"{table}-paper", f"Table {table} beside the paper" + _setting(stats),
        ("split", "quantity", "computed", "paper", "difference", "equal"),
        "llrrrl", tuple(out), notes,
    )


_BUILDERS = {"1": _table1, "2": _table2, "3": _table3, "detours": _detours, "scans": _scans}


def display_tables(
    stats: dict, table: str = "all", compare: str | None = None
) -> list[DisplayTable]:
    """The tables :func:`render_markdown` and :func:`render_latex` draw, in order.

    With ``compare="paper"``, each of Tables 1-3 is followed by the published values beside the
    computed ones (:func:`compare_with_paper`). A ``--deletions K >= 2`` dataset's Table 2 is
    followed by Table 2b, its qualifying deletion sets (``key`` ``2-sets``).
    """
    rows = _comparison_rows(stats, compare)
    out = []
    for t in _tables(table):
        out += _BUILDERS[t](stats)
        if rows is not None and t in ("1", "2", "3"):
            out.append(_comparison(stats, rows, t))
    return out


def _comparison_rows(stats: dict, compare: str | None) -> list[dict] | None:
    if compare is None:
        return None
    if compare != "paper":
        raise ValueError(f"unknown comparison {compare!r}: expected 'paper'")
    return stats.get("comparison") or compare_with_paper(stats)


# --- formatters -------------------------------------------------------------------------------


def _md_row(cells: Iterable[str]) -> str:
    return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"


def render_markdown(tables: Sequence[DisplayTable]) -> str:
    """GitHub-flavoured Markdown: a heading, a pipe table and its notes per table."""
    out = []
    for t in tables:
        out += [f"### {t.title}", "", _md_row(t.header),
                _md_row("---" if a == "l" else "---:" for a in t.align)]
        out += [_md_row(row) for row in t.rows]
        for note in t.notes:
            out += ["", note]
        out.append("")
    return "\n".join(out)


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
        "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def _tex(text: str) -> str:
    r"""Escape LaTeX's special characters.

    >>> print(_tex("val_seen 5% & more"))
    val\_seen 5\% \& more
    """
    return "".join(_TEX.get(ch, ch) for ch in text)


def render_latex(tables: Sequence[DisplayTable]) -> str:
    r"""One booktabs ``tabular`` per table, titles and notes as comments.

    The text is a table body: put it inside a ``table`` environment (or ``\input`` it there) of
    a document that loads ``booktabs``.
    """
    blocks = ["% pp-r2r stats: booktabs tabulars (\\usepackage{booktabs})"]
    for t in tables:
        lines = [f"% {t.title}", *(f"% {n}" for n in t.notes)]
        lines += [r"\begin{tabular}{" + t.align + "}", r"\toprule",
                  " & ".join(_tex(h) for h in t.header) + r" \\", r"\midrule"]
        lines += [" & ".join(_tex(c) for c in row) + r" \\" for row in t.rows]
        lines += [r"\bottomrule", r"\end{tabular}"]
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


CSV_COLUMNS = ("table", "group", "metric", "value", "published", "difference", "match")


def _flatten(value, prefix: str) -> Iterable[tuple[str, object]]:
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _flatten(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(value, list) and all(isinstance(x, dict) and "value" in x for x in value):
        for x in value:
            yield f"{prefix}.{x['value']}", x["count"]
    elif isinstance(value, list):
        yield prefix, " ".join(map(str, value))
    else:
        yield prefix, value


def _csv_value(x) -> str:
    if x is None:
        return ""
    if isinstance(x, bool):
        return "true" if x else "false"
    return repr(x) if isinstance(x, float) else str(x)


def render_csv(stats: dict, table: str = "all", compare: str | None = None) -> str:
    """Tidy CSV, one row per number: ``table, group, metric, value, published, difference, match``.

    ``group`` is the split (Tables 1-3, detours) or the scan (``scans``; ``all`` for the radius
    over scans); ``metric`` the dotted key of the JSON output (histograms as
    ``histogram.VALUE``); values at full precision. ``published``, ``difference`` and ``match``
    are filled for the paper's cells with ``compare="paper"`` (for a ``--deletions K >= 2``
    dataset, ``difference`` and ``match`` stay empty where the cell is not comparable, see
    :func:`compare_with_paper`).
    """
    chosen = _tables(table)
    rows = _comparison_rows(stats, compare) or []
    paper = {(c["table"], c["split"], c["metric"]): c for c in rows}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for t in chosen:
        if t == "scans":
            for r in stats["scans"]:
                for metric, value in _flatten({k: v for k, v in r.items() if k != "scan"}, ""):
                    w.writerow(("scans", r["scan"], metric, _csv_value(value), "", "", ""))
            for metric, value in _flatten({"radius": stats["radius"]}, ""):
                w.writerow(("scans", "all", metric, _csv_value(value), "", "", ""))
            continue
        for s in stats["splits"]:
            for metric, value in _flatten(s[_SECTIONS[t]], ""):
                c = paper.get((t, s["name"], metric))
                extra = ("", "", "") if c is None else (
                    _csv_value(c["published"]), _csv_value(c["difference"]),
                    _csv_value(c["match"]))
                w.writerow((t, s["name"], metric, _csv_value(value), *extra))
    return buf.getvalue()


def render_json(stats: dict, table: str = "all", compare: str | None = None) -> str:
    """The statistics as indented JSON with sorted keys (``schemas/stats.schema.json``)."""
    rows = _comparison_rows(stats, compare)
    out = dict(stats)
    if rows is not None:
        out["comparison"] = rows
    return dumps_meta(select(out, table)).decode()


def render(
    stats: dict, fmt: str = "markdown", table: str = "all", compare: str | None = None
) -> str:
    """``stats`` as ``markdown``, ``csv``, ``latex`` or ``json`` text (ends with a newline)."""
    if fmt == "markdown":
        return render_markdown(display_tables(stats, table, compare))
    if fmt == "latex":
        return render_latex(display_tables(stats, table, compare))
    if fmt == "csv":
        return render_csv(stats, table, compare)
    if fmt == "json":
        return render_json(stats, table, compare)
    raise ValueError(f"unknown format {fmt!r}: expected one of {', '.join(FORMATS)}")


@dataclass(frozen=True)
class StatsReport:
    """What ``pp-r2r stats`` shows: the rendered text, the data, and notes for stderr.

    ``notes`` are those of the tables shown (each note belongs to one table).
    """

    text: str
    stats: dict
    notes: tuple[str, ...]


def stats_report(
    inputs: Sequence[str],
    *,
    connectivity=None,
    radius: str | float | None = None,
    fmt: str = "markdown",
    table: str = "all",
    compare: str | None = None,
    out: str | os.PathLike | None = None,
    deletions: int | None = None,
    consecutive: bool | None = None,
    gt_policy: str | None = None,
    progress: Callable[[Iterable[T], str], Iterable[T]] = _identity,
) -> StatsReport:
    """Collect (:func:`collect_stats`), render (:func:`render`) and, with ``out``, write.

    Nothing is written unless everything before succeeded.
    """
    stats = collect_stats(inputs, connectivity=connectivity, radius=radius,
                          deletions=deletions, consecutive=consecutive, gt_policy=gt_policy,
                          progress=progress)
    text = render(stats, fmt, table, compare)
    if out is not None:
        write_atomic(out, text.encode())
    return StatsReport(text, stats, tuple(n["text"] for n in select(stats, table)["notes"]))
