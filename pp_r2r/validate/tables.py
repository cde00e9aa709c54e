"""The checks of the deletable-edge tables: the table as a file (scope ``table``) and each record
of it (scope ``record``), and :class:`SetView`, one view of a record's deletion sets for every K.

A record of a ``--deletions 1`` build lists each step with its verdict and, when deletable, its
episode's id; one of a ``--deletions K >= 2`` build lists the candidate sets of K steps in
``sets``, each with its verdict and id. :func:`sets_of` reads either as the same
:class:`SetView` list (a step is the set of one step), so that the episodes are linked to
their record, and the table's coverage counted, by one code path.
"""

from __future__ import annotations

from typing import NamedTuple

from pp_r2r.core.sets import deletion_sets
from pp_r2r.io.schemas import is_valid, schema_problems
from pp_r2r.validate.registry import Subject, check
from pp_r2r.validate.schema import describe
from pp_r2r.io.names import is_id
from pp_r2r.validate.state import UNKNOWN, Run, SplitState, fmt
from pp_r2r.validate.files import check_file
from pp_r2r.validate.graphs import undirected

__all__ = ["SetView", "sets_of", "set_lookup", "TableSubject", "RecordSubject"]


class SetView(NamedTuple):
    """One deletion set of a table record: a step of a ``K = 1`` record, a set of ``K >= 2``."""

    steps: tuple[int, ...]
    reason: str | None
    """``None`` when the set qualifies (its episode is in the split file)."""
    new_path_id: int | str | None
    field: str
    """Where it is in the record: ``steps[2]`` or ``sets[4]``."""

    @property
    def name(self) -> str:
        """``step 2`` or ``set [0, 2]``."""
        return f"step {self.steps[0]}" if self.field.startswith("steps") else (
            f"set {list(self.steps)}")

    @property
    def qualifies(self) -> str:
        """``step 2 is deletable`` or ``set [0, 2] qualifies``."""
        return f"{self.name} {'is deletable' if self.field.startswith('steps') else 'qualifies'}"


def sets_of(run: Run, sp: SplitState, k: int) -> list[SetView] | None:
    """The deletion sets of (valid) record ``k``; ``None`` for a ``K >= 2`` record without
    ``sets``."""
    if k not in sp.views:
        rec = sp.table[k]
        if not run.is_multi(rec):
            views = [SetView((s["step"],), None if s["deletable"] else s["reason"] or "no reason",
                             s["new_path_id"], f"steps[{j}]") for j, s in enumerate(rec["steps"])]
        elif isinstance(rec.get("sets"), list):
            views = [SetView(tuple(x["steps"]), x["reason"], x["new_path_id"], f"sets[{q}]")
                     for q, x in enumerate(rec["sets"])]
        else:
            views = None
        by: dict | None = None if views is None else {}
        for v in views or ():
            by.setdefault(v.steps, v)
        sp.views[k] = views, by
    return sp.views[k][0]


def set_lookup(run: Run, sp: SplitState, k: int) -> dict[tuple[int, ...], SetView] | None:
    """:func:`sets_of` by their steps (the first of a set listed twice)."""
    sets_of(run, sp, k)
    return sp.views[k][1]


# --- the table as a file ---------------------------------------------------------------------


class TableSubject(Subject):
    """A split's deletable-edge table."""

    id_field = "path_id"

    def __init__(self, run: Run, sp: SplitState):
        super().__init__(run)
        self.sp, self.file = sp, sp.table_file


@check("table", ("missing_file", "size", "checksum"))
def table_file(t: TableSubject) -> None:
    """The table is there, with the manifest's num_bytes and sha256."""
    sp = t.sp
    where = f"splits[{sp.position}].deletable_edges" if sp.position is not None else None
    check_file(t, sp.table_file, sp.record.get("deletable_edges") if sp.record else None, where)


@check("table", "unreadable", requires=("missing_file",))
def table_read(t: TableSubject) -> None:
    """The table is a JSON array."""
    t.sp.table = t.run.read_array(t.sp.table_file, t)
    if t.sp.table is not None:
        t.run.report.input_paths_checked += len(t.sp.table)


@check("table", "schema", requires=("missing_file", "unreadable"))
def table_schema(t: TableSubject) -> None:
    """The table satisfies schemas/deletable_edges.schema.json (each error on its record)."""
    sp, table = t.sp, t.sp.table
    sp.table_valid, sp.table_index = [True] * len(table), {}
    if not is_valid("deletable_edges", table):
        for p in schema_problems("deletable_edges", table):
            k = p.parts[0] if p.parts and isinstance(p.parts[0], int) else None
            rest = p.path if k is None else p.path.removeprefix(f"[{k}]").lstrip(".")
            if k is not None:
                sp.table_valid[k] = False
            rid = table[k].get("path_id") if k is not None and isinstance(table[k], dict) else None
            t.add("schema", describe(p, rest), rest or None, index=k, id=rid)
    for k, rec in enumerate(table):
        if isinstance(rec, dict) and is_id(rec.get("path_id")):
            sp.table_count[rec["path_id"]] += 1
            sp.table_index.setdefault(rec["path_id"], k)
    t.run.input_ids.update(sp.table_index)


# --- each record -----------------------------------------------------------------------------


class RecordSubject(Subject):
    """One (schema-valid) record of a table: an input path and the verdict on its steps."""

    id_field = "path_id"

    def __init__(self, run: Run, sp: SplitState, k: int, rec: dict):
        super().__init__(run)
        self.sp, self.file, self.index, self.rec = sp, sp.table_file, k, rec
        self.id, self.path, self.steps = rec["path_id"], rec["path"], rec["steps"]
        self.multi = run.is_multi(rec)
        self.graph = run.graph(rec["scan"])


@check("record", ("duplicate_id", "unknown_scan"))
def record_id(r: RecordSubject) -> None:
    """A path_id listed twice is the same path (an input that repeats an id); the scan is
    one the build read."""
    sp, rec = r.sp, r.rec
    first = sp.table_index[r.id]
    if first != r.index and (sp.table[first].get("scan"), sp.table[first].get("path")) != (
        rec["scan"], rec["path"]
    ):
        r.add("duplicate_id", f"path_id {r.id} is also that of entry {first}, with another "
              "path", "path_id")
    if r.run.manifest_scans is not None and rec["scan"] not in r.run.manifest_scans:
        r.add("unknown_scan", f"scan {rec['scan']} is not among the manifest's "
              "inputs.connectivity", "scan")


@check("record", ("table", "id_scheme"))
def record_steps(r: RecordSubject) -> None:
    """Steps 0..N-1, each along its edge of the path, deletable exactly when it has no reason;
    a K = 1 step's new_path_id is there exactly when deletable, and the id scheme's; a
    K >= 2 step's is null."""
    path, issues = r.path, []
    numbers = [s["step"] for s in r.steps]
    if numbers != list(range(len(path) - 1)):
        issues.append(f"steps are numbered {numbers}, expected 0..{len(path) - 2} for a path of "
                      f"{len(path)} viewpoints")
    for j, s in enumerate(r.steps):
        t = s["step"]
        if t < len(path) - 1 and s["edge"] != [path[t], path[t + 1]]:
            issues.append(f"steps[{j}].edge {s['edge']} is not step {t} "
                          f"{[path[t], path[t + 1]]} of the path")
        if s["deletable"] != (s["reason"] is None):
            issues.append(f"steps[{j}] has deletable {s['deletable']} and reason {s['reason']!r}")
        issues += _step_id_issues(r, j, s)
    if issues:
        r.add("table", "; ".join(issues), "steps")


def _step_id_issues(r: RecordSubject, j: int, s: dict) -> list[str]:
    new = s["new_path_id"]
    if r.multi:
        return [] if new is None else [
            f"steps[{j}].new_path_id is {new!r}, but with several deletions per episode every "
            "step's new_path_id is null (the episodes are per set)"]
    if s["deletable"] != (new is not None):
        return [f"steps[{j}] has deletable {s['deletable']} and new_path_id {new!r}"]
    want = r.run.new_id(r.id, (s["step"],))
    if new is not None and new != want:
        r.add("id_scheme", f"steps[{j}].new_path_id is {new!r}, the id scheme gives {want!r}",
              f"steps[{j}].new_path_id")
    return []


@check("record", ("table", "id_scheme"))
def record_sets(r: RecordSubject) -> None:
    """A K >= 2 record lists in sets exactly deletion_sets of its deletable steps, each with a
    new_path_id exactly when it qualifies, the id scheme's; a K = 1 record lists none."""
    run, rec, K = r.run, r.rec, r.run.deletions
    if not r.multi:
        if "sets" in rec:
            r.add("table", f"has sets, but config.deletions is {K}: a build with one deletion "
                  "per episode lists none", "sets")
        return
    sets = rec.get("sets")
    if sets is None:
        r.add("table", f"no sets, but config.deletions is {K}: the record lists every "
              f"candidate set of {K} deletable steps with its verdict", "sets")
        return
    got = [tuple(x["steps"]) for x in sets]
    issues = [] if K is None else _candidate_issues(run, rec, got)
    for q, x in enumerate(sets):
        new = x["new_path_id"]
        if (x["reason"] is None) != (new is not None):
            issues.append(f"sets[{q}] has reason {x['reason']!r} and new_path_id {new!r}")
        want = run.new_id(r.id, got[q])
        if new is not None and new != want:
            r.add("id_scheme", f"sets[{q}].new_path_id is {new!r}, the id scheme gives "
                  f"{want!r}", f"sets[{q}].new_path_id")
    if issues:
        r.add("table", "; ".join(issues), "sets")


def _candidate_issues(run: Run, rec: dict, got: list[tuple]) -> list[str]:
    K = run.deletions
    deletable = [s["step"] for s in rec["steps"] if s["deletable"]]
    want = deletion_sets(deletable, K, run.consecutive)
    if got == want:
        return []
    have, wanted = set(got), set(want)
    parts = [f"{name} " + ", ".join(str(list(x)) for x in group)
             for name, group in (("missing", [x for x in want if x not in have]),
                                 ("not candidates", [x for x in got if x not in wanted]))
             if group]
    if not parts:
        parts = ["a set is listed twice" if len(have) < len(got) else "not in lexicographic order"]
    what = (f"runs of {K} consecutive deletable steps" if run.consecutive
            else f"sets of {K} of the deletable steps")
    return [f"sets are not the {what} {deletable} in lexicographic order: " + "; ".join(parts)]


@check("record", "walk", graph=True)
def record_walk(r: RecordSubject) -> None:
    """The input path is a walk on the scan's graph."""
    g = r.graph
    bad = g.walk_problem(r.path)
    if bad is not None:
        r.add("walk", f"path[{bad[0]}]: {bad[1]}", f"path[{bad[0]}]")


@check("record", ("table", "reachability", "radius"), requires=("walk",), graph=True)
def step_verdicts(r: RecordSubject) -> None:
    """Each step's verdict is Algorithm 1's: edge_walked_before exactly for an edge walked
    before; else goal_unreachable exactly when the edge cuts the goal off (networkx); else
    outside_radius only with a radius rule that no other neighbour meets."""
    path, goal = r.path, r.path[-1]
    first: dict = {}  # each edge of the walk (a sorted pair) -> the first step along it
    for k in range(len(path) - 2, -1, -1):
        first[undirected(path[k], path[k + 1])] = k
    for j, s in enumerate(r.steps):
        t = s["step"]
        if t >= len(path) - 1:
            continue
        u, v = path[t], path[t + 1]
        reason, fld = s["reason"], f"steps[{j}]"
        walked = first[undirected(u, v)] < t
        if walked != (reason == "edge_walked_before"):
            r.add("table", f"step {t} ({u}, {v}) is marked {reason or 'deletable'}, but the walk "
                  f"goes along that edge {'before' if walked else 'first at'} step {t} (a later "
                  "step along an edge already walked is edge_walked_before)", fld)
        if walked:
            continue
        ok = r.graph.cut_off(path, (t,)) is None
        if s["deletable"] and not ok:
            r.add("reachability", f"step {t} ({u}, {v}) is marked deletable, but without that "
                  f"edge the goal {goal} cannot be reached from {u}", fld)
        elif reason == "goal_unreachable" and ok:
            r.add("reachability", f"step {t} ({u}, {v}) is marked goal_unreachable, but the goal "
                  f"{goal} stays reachable from {u} without the edge", fld)
        elif reason == "outside_radius":
            _outside_radius(r, t, u, v, ok, fld)


def _outside_radius(r: RecordSubject, t: int, u, v, ok: bool, fld: str) -> None:
    radius = r.run.expected_radius(r.rec["scan"])
    if not ok:
        r.add("reachability", f"step {t} ({u}, {v}) is marked outside_radius, but the goal is "
              "unreachable without the edge (reachability is tested first: goal_unreachable)",
              fld)
    elif radius is None:
        r.add("radius", f"step {t} is marked outside_radius, but the dataset has no radius rule "
              "(config.radius none)", fld)
    elif radius is not UNKNOWN:
        alt = r.graph.alternative(u, v)
        if alt is not None and alt < radius:
            r.add("radius", f"step {t} ({u}, {v}) is marked outside_radius, but another "
                  f"neighbour of {u} lies {fmt(alt)} m from {v}, within r = {fmt(radius)} m", fld)


@check("record", "reachability", requires=("walk",), graph=True)
def set_verdicts(r: RecordSubject) -> None:
    """A K >= 2 set qualifies exactly when, without its K edges, the goal stays reachable from
    every cut point (networkx)."""
    path, goal = r.path, r.path[-1]
    for q, x in enumerate((r.rec.get("sets") or ()) if r.multi else ()):
        ts = tuple(x["steps"])
        if not ts or max(ts) >= len(path) - 1:
            continue  # no set of this path's steps (the table issue says so)
        bad = r.graph.cut_off(path, ts)
        if x["reason"] is None and bad is not None:
            r.add("reachability", f"set {list(ts)} qualifies (reason null), but without its "
                  f"{len(ts)} edges the goal {goal} cannot be reached from {path[bad]}, the cut "
                  f"point of step {bad}", f"sets[{q}]")
        elif x["reason"] is not None and bad is None:
            r.add("reachability", f"set {list(ts)} is marked {x['reason']}, but without its "
                  f"{len(ts)} edges the goal {goal} stays reachable from every cut point",
                  f"sets[{q}]")
