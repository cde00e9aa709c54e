"""The checks of a split file (scope ``split``) and of each entry on its own (scope ``entry``).

Every entry is read through one view of its cuts, :func:`pp_r2r.core.entry.cuts_of`, so that
one deletion per episode is the case ``K = 1`` of the general checks: the deleted steps, their
edges, and the detours in the order the walk along the original path meets them. Only the
names of the fields differ between the singular and the plural form (:class:`Form`).
"""

from __future__ import annotations

from pp_r2r.core.ndh import as_r2r, is_ndh
from pp_r2r.core.entry import cuts_of, deleted_steps, splice
from pp_r2r.core.records import EntryPerturbation
from pp_r2r.io.schemas import is_valid
from pp_r2r.validate.files import check_file
from pp_r2r.validate.registry import Subject, check
from pp_r2r.validate.schema import schema_check
from pp_r2r.io.names import is_id
from pp_r2r.validate.state import Run, SplitState
from pp_r2r.validate.tables import set_lookup

__all__ = ["Form", "SplitSubject", "EntrySubject"]

_S = ("schema",)


class Form:
    """The names of an entry's fields in its form: singular (``K = 1``) or plural.

    >>> Form(False).detour_path(0), Form(True).detour_path(1)
    ('detour', 'detours[1].path')
    """

    def __init__(self, plural: bool):
        self.plural = plural

    def edge(self, q: int) -> str:
        return f"deleted_edges[{q}]" if self.plural else "deleted_edge"

    def detour(self, j: int) -> str:
        return f"detours[{j}]" if self.plural else "detour"

    def detour_path(self, j: int) -> str:
        return f"detours[{j}].path" if self.plural else "detour"

    def detour_length(self, j: int) -> str:
        return f"detours[{j}].length" if self.plural else "detour_length"

    def rejoin_index(self, j: int) -> str:
        return f"detours[{j}].rejoin_index" if self.plural else "rejoin_index"

    def rejoin_node(self, j: int) -> str:
        return f"detours[{j}].rejoin_node" if self.plural else "rejoin_node"

    def alternative(self, q: int) -> str:
        return f"nearest_alternatives[{q}]" if self.plural else "nearest_alternative"

    @property
    def steps(self) -> str:
        return "steps" if self.plural else "step"

    @property
    def without(self) -> str:
        """The graph a detour is shortest in, for a person."""
        return "without the deleted edges" if self.plural else "without the edge"

    def edge_of(self, step: int) -> str:
        """The deleted edge of ``step``, for a person."""
        return f"the edge of step {step}" if self.plural else "the deleted edge"


_SINGULAR, _PLURAL = Form(False), Form(True)


class SplitSubject(Subject):
    """A split file (scopes ``split`` and, after its entries, ``counts``)."""

    def __init__(self, run: Run, sp: SplitState):
        super().__init__(run)
        self.sp, self.file, self.id_field = sp, sp.file, run.id_field
        self.entries: list | None = None
        self.seen: dict = {}
        """New id -> index of the first entry with it."""


@check("split", ("missing_file", "size", "checksum"))
def split_file(s: SplitSubject) -> None:
    """The split file is there, with the manifest's num_bytes and sha256."""
    where = f"splits[{s.sp.position}]" if s.sp.position is not None else None
    check_file(s, s.sp.file, s.sp.record, where)


@check("split", "unreadable", requires=("missing_file",))
def split_read(s: SplitSubject) -> None:
    """The split file is a JSON array (or JSON Lines, maybe gzipped)."""
    s.entries = s.run.read_array(s.sp.file, s)
    if s.entries is not None:
        s.run.report.entries_checked += len(s.entries)


class EntrySubject(Subject):
    """One entry of a split file; after its schema check, its cuts and the names of its form."""

    cuts: EntryPerturbation
    form: Form

    def __init__(self, split: SplitSubject, index: int, e):
        run = split.run
        super().__init__(run)
        self.split, self.sp, self.file, self.index, self.e = split, split.sp, split.file, index, e
        self.id_field = run.id_field
        nid = e.get(run.id_field) if isinstance(e, dict) else None
        self.nid, self.id = nid, nid if is_id(nid) else None

    def prepare(self) -> None:
        """Read the (schema-valid) entry's cuts; the edges cut, in both directions."""
        e = as_r2r(self.e) if is_ndh(self.e) else self.e  # PP-NDH: the cut field's paths
        self.path, self.orig, self.pert = e["path"], e["original_path"], e["perturbation"]
        self.cuts = cuts = cuts_of(self.pert)
        self.form = _PLURAL if "steps" in self.pert else _SINGULAR
        self.steps, self.n = cuts.steps, len(self.orig)
        self.key = tuple(cuts.steps)
        orig = self.orig
        edges = ([(orig[t], orig[t + 1]) for t in cuts.steps] if max(cuts.steps) < self.n - 1
                 else cuts.deleted_edges)  # the recorded ones where a step is none
        self.cut = {(a, b) for a, b in edges} | {(b, a) for a, b in edges}
        self.cut_edges = frozenset((a, b) if a <= b else (b, a) for a, b in edges)
        """The same edges as sorted pairs (one each)."""
        self.graph = self.run.graph(e["scan"])

    def prepare_key(self) -> None:
        """What the ``in_order`` checks read of a (schema-valid) entry, its deleted steps, and its
        graph's first use: :meth:`prepare` for the main process of several
        (:mod:`pp_r2r.validate.parallel`), which runs no other check."""
        self.key = deleted_steps(self.e["perturbation"])
        self.graph = self.run.graph(self.e["scan"])

    @property
    def named(self) -> str:
        """``step 3`` or ``steps [0, 2]``, for a person."""
        return f"step {self.key[0]}" if len(self.key) == 1 else f"steps {list(self.key)}"

    def field(self, name: str) -> str:
        return f"perturbation.{name}"


@check("entry", "schema")
def entry_schema(s: EntrySubject) -> None:
    """The entry satisfies schemas/entry.schema.json."""
    if is_valid("entry", s.e):
        s.prepare()
    else:
        schema_check(s, "entry", s.e)


def _count_invalid(s: EntrySubject) -> None:
    """Count the episode of an entry the schema refuses, where its original id and steps can be
    read, so that its step is not also reported missing from the split."""
    e = s.e
    pert = e.get("perturbation") if isinstance(e, dict) else None
    key = pert.get("step") if isinstance(pert, dict) else None
    key = (key,) if isinstance(key, int) and not isinstance(key, bool) else None
    if isinstance(pert, dict) and isinstance(pert.get("steps"), list) and all(
        isinstance(t, int) for t in pert["steps"]
    ):
        key = tuple(pert["steps"])
    oid = e.get(s.run.original_key) if isinstance(e, dict) else None
    if key is not None and is_id(oid):
        s.sp.episodes[(oid, key)] += 1


@check("entry", "deletions", requires=_S)
def deletions(s: EntrySubject) -> None:
    """The perturbation has the form config.deletions K asks for: singular for K = 1, plural
    with K sorted, distinct steps (a run with config.consecutive) for K >= 2."""
    K, steps, form = s.run.deletions, list(s.steps), []
    if K is not None and K != 1 and not s.form.plural:
        s.add("deletions", f"perturbation has the singular form (one deleted edge), but "
              f"config.deletions is {K}: the plural form (steps, deleted_edges, detours, ...) "
              f"with {K} steps", "perturbation")
        return
    if K == 1 and s.form.plural:
        form.append(f"perturbation has the plural form ({len(steps)} steps), but "
                    "config.deletions is 1: the singular form (step, deleted_edge, ...)")
    elif K is not None and len(steps) != K:
        form.append(f"perturbation has {len(steps)} steps, but config.deletions is {K}")
    if steps != sorted(set(steps)):
        form.append(f"steps {steps} are not sorted and distinct")
    elif s.run.consecutive and K != 1 and steps != list(range(steps[0], steps[0] + len(steps))):
        form.append(f"steps {steps} are not a run of consecutive steps, but "
                    "config.consecutive is true")
    if form:
        s.add("deletions", "; ".join(form), s.field(s.form.steps))


@check("entry", ("id_scheme", "duplicate_id", "id_clash"), in_order=True)
def entry_ids(s: EntrySubject) -> None:
    """The ids: present, unique in the split, no input id, the id scheme's for the original
    id and the deleted steps (of an entry the schema refuses, its episode is only counted)."""
    if "schema" in s.failed:
        _count_invalid(s)
        return
    run, e = s.run, s.e
    idf, okey = run.id_field, run.original_key
    nid, oid = e.get(idf), e.get(okey)
    if not (is_id(nid) and is_id(oid)):
        bad = idf if not is_id(nid) else okey
        s.add("id_scheme", f"field '{bad}' is missing or not an integer or string id "
              f"(config.id_field is {idf})", bad)
        return
    if nid in s.split.seen and s.sp.table_count[oid] < 2:
        s.add("duplicate_id", f"{idf} {nid} is also that of entry {s.split.seen[nid]}", idf)
    s.split.seen.setdefault(nid, s.index)
    if nid in run.input_ids:
        s.add("id_clash", f"{idf} {nid!r} is also the id of an input path", idf)
    want = run.new_id(oid, s.key)
    if nid != want:
        s.add("id_scheme", f"{idf} {nid!r} is not the id scheme's {want!r} for {okey} {oid!r} "
              f"and {s.named}", idf)
    if idf != "path_id" and is_id(e.get("original_path_id")):
        want = run.new_id(e["original_path_id"], s.key)
        if e.get("path_id") != want:
            s.add("id_scheme", f"path_id {e.get('path_id')!r} is not the id scheme's {want!r} "
                  f"for original_path_id {e['original_path_id']!r} and {s.named}", "path_id")
    s.sp.episodes[(oid, s.key)] += 1


@check("entry", ("unknown_original", "opa_mismatch"), requires=_S)
def table_link(s: EntrySubject) -> None:
    """The original id is an input path of the split's table, with the episode's scan and
    original path, and the table's step (or set) of the episode qualifies, with its id."""
    sp, okey = s.sp, s.run.original_key
    oid = s.e.get(okey)
    if sp.table_index is None or not is_id(oid):
        return
    k = sp.table_index.get(oid)
    if k is None:
        s.add("unknown_original", f"{okey} {oid!r} is not an input path of split {sp.name} "
              f"({sp.table_file} does not list it)", okey)
        return
    if not sp.table_valid[k]:
        return
    rec, issues = sp.table[k], []
    if rec["scan"] != s.e["scan"]:
        issues.append(f"scan is {s.e['scan']}, the table's entry {k} has {rec['scan']}")
    if rec["path"] != s.orig:
        issues.append(f"original_path is not the path of the table's entry {k}")
    issues += _set_issues(s, k, oid)
    if issues:
        s.add("opa_mismatch", "; ".join(issues))


def _set_issues(s: EntrySubject, k: int, oid) -> list[str]:
    views = set_lookup(s.run, s.sp, k)
    if views is None:
        return [f"the table's entry {k} lists no sets"]
    x = views.get(s.key)
    name = f"step {s.key[0]}" if len(s.key) == 1 else f"set {list(s.key)}"
    if x is None:
        return [f"the table's entry {k} has no {name}"]
    if x.reason is not None:
        return [f"the table marks {x.name} of path {oid!r} not deletable ({x.reason})"]
    if x.new_path_id != s.nid:
        return [f"the table gives {x.name} of path {oid!r} the id {x.new_path_id!r}"]
    return []


@check("entry", "deleted_edge_not_on_path", requires=_S)
def on_path(s: EntrySubject) -> None:
    """Each deleted edge is its step of the original path."""
    orig, n, edges = s.orig, s.n, s.cuts.deleted_edges
    if len(edges) != len(s.steps):
        s.add("deleted_edge_not_on_path", f"{len(edges)} deleted_edges for {len(s.steps)} steps",
              s.field("deleted_edges"))
    for q, (t, edge) in enumerate(zip(s.steps, edges)):
        if not (t < n - 1 and (orig[t], orig[t + 1]) == edge):
            step = (f"step {t} of the original path is {[orig[t], orig[t + 1]]}" if t < n - 1
                    else f"the original path of {n} viewpoints has no step {t}")
            s.add("deleted_edge_not_on_path", f"{s.form.edge(q)} is {list(edge)}, but {step}",
                  s.field(s.form.edge(q)))


@check("entry", "endpoints", requires=_S)
def endpoints(s: EntrySubject) -> None:
    """The new path starts and ends where the original path does."""
    path, orig = s.path, s.orig
    if path[0] != orig[0] or path[-1] != orig[-1]:
        s.add("endpoints", f"path runs {path[0]} -> {path[-1]}, the original path {orig[0]} -> "
              f"{orig[-1]}", "path")


@check("entry", "uses_deleted_edge", requires=_S)
def uses_deleted_edge(s: EntrySubject) -> None:
    """The new path walks along no deleted edge."""
    path, cut = s.path, s.cut
    k = next((k for k in range(len(path) - 1) if (path[k], path[k + 1]) in cut), None)
    if k is not None:
        which = "a deleted edge" if s.form.plural else "the deleted edge"
        s.add("uses_deleted_edge", f"path[{k}] -> path[{k + 1}] ({path[k]} -> {path[k + 1]}) "
              f"walks along {which}", f"path[{k}]")


@check("entry", "composition", requires=_S)
def composition(s: EntrySubject) -> None:
    """The path is the original path with the detours spliced in, each detour running from a
    deleted step's near end to its rejoin node, the first at the first deleted step, each next
    one at the first deleted edge the original path meets from the last rejoin index on."""
    issues, pos, lost = [], 0, False
    for j, d in enumerate(s.cuts.detours):
        if not lost:
            issues += _leaves_where(s, j, d.step, pos)
        mine, lost = _detour_issues(s, j, d), lost or not d.step < d.rejoin_index < s.n
        issues += mine
        pos = max(pos, d.rejoin_index)
    if not lost:
        left = _next_cut(s, pos)
        if left is not None:
            issues.append(f"after the last detour (rejoin index {pos}) the original path walks "
                          f"along the deleted edge of step {left}, but no detour leaves it there")
    try:
        spliced = splice(s.orig, s.cuts.detours)
    except ValueError as err:
        issues.append(f"the detours overlap: {err}")
    else:
        if s.path != spliced:
            which = "detours" if s.form.plural else "detour"
            issues.append(f"path is not the original path with the {which} spliced in "
                          f"({_formula(s)})")
    if issues:
        s.add("composition", "; ".join(issues),
              s.field("detours") if s.form.plural else "perturbation")


def _next_cut(s: EntrySubject, pos: int) -> int | None:
    """The first step from ``pos`` on where the original path walks along a deleted edge."""
    orig = s.orig
    return next((q for q in range(pos, s.n - 1) if (orig[q], orig[q + 1]) in s.cut), None)


def _leaves_where(s: EntrySubject, j: int, step: int, pos: int) -> list[str]:
    where = s.form.detour(j)
    if j == 0:
        first = min(s.steps)
        return [] if step == first else [
            f"{where} leaves at step {step}, but the first deleted step is {first}"]
    want = _next_cut(s, pos)
    if want is None:
        return [f"{where} leaves at step {step}, but from original_path[{pos}] on the original "
                "path walks along no deleted edge"]
    return [] if step == want else [
        f"{where} leaves at step {step}, but from original_path[{pos}] on the original path "
        f"meets a deleted edge first at step {want}"]


def _detour_issues(s: EntrySubject, j: int, d) -> list[str]:
    orig, n, form, out = s.orig, s.n, s.form, []
    st, m = d.step, d.rejoin_index
    if not st < m < n:
        out.append(f"{form.rejoin_index(j)} {m} is not an index of the original path after step "
                   f"{st}")
    elif d.rejoin_node != orig[m]:
        out.append(f"{form.rejoin_node(j)} {d.rejoin_node} is not original_path[{m}] {orig[m]}")
    if st < n and d.path[0] != orig[st]:
        out.append(f"{form.detour(j)} starts at {d.path[0]}, not at original_path[{st}] "
                   f"{orig[st]}")
    if d.path[-1] != d.rejoin_node:
        out.append(f"{form.detour(j)} ends at {d.path[-1]}, not at its rejoin_node "
                   f"{d.rejoin_node}")
    return out


def _formula(s: EntrySubject) -> str:
    """``original_path[:1] + detour[:-1] + original_path[2:]``: what the path should be."""
    parts, pos = [], None
    for j, d in enumerate(s.cuts.detours):
        parts.append(f"original_path[{'' if pos is None else pos}:{d.step}]")
        parts.append(f"{s.form.detour_path(j)}[:-1]")
        pos = d.rejoin_index
    parts.append(f"original_path[{pos or 0}:]")
    return " + ".join(parts)


@check("entry", "policy", requires=_S)
def policy(s: EntrySubject) -> None:
    """perturbation.policy, where recorded, is the manifest's config.gt_policy."""
    want = s.run.gt_policy
    if "policy" in s.pert and want is not None and s.pert["policy"] != want:
        s.add("policy", f"perturbation.policy is {s.pert['policy']}, but the manifest's "
              f"config.gt_policy is {want}", "perturbation.policy")
