"""The checks of a split after its entries (scope ``counts``): every qualifying step or set of
the table has its episode, the manifest's counts are those of the files, and, with the input
annotation files, the dataset is made of them."""

from __future__ import annotations

from collections import Counter

from pp_r2r.core.entry import ADDED_FIELDS, instruction_count
from pp_r2r.core.ndh import cut_field, is_ndh, resolve_field
from pp_r2r.errors import InputError
from pp_r2r.io.jsonio import file_sha256, read_entries
from pp_r2r.io.manifest import split_counts
from pp_r2r.io.names import is_id, name_problem, printable
from pp_r2r.validate.entries import SplitSubject
from pp_r2r.validate.registry import check
from pp_r2r.validate.state import Run, SplitState
from pp_r2r.validate.tables import sets_of

__all__: list[str] = []

_READ = ("missing_file", "unreadable")


@check("counts", "opa_mismatch", requires=_READ)
def table_covered(s: SplitSubject) -> None:
    """Every qualifying step (or set) of the table has its episode in the split file."""
    sp, run = s.sp, s.run
    if sp.table is None:
        return
    left = Counter(sp.episodes)
    for k, rec in enumerate(sp.table):
        if not sp.table_valid[k]:
            continue
        for x in sets_of(run, sp, k) or ():
            key = (rec["path_id"], x.steps)
            if x.reason is not None:
                continue
            if left[key] > 0:
                left[key] -= 1
            else:
                s.add("opa_mismatch", f"{x.qualifies} (episode {x.new_path_id!r}), but {sp.file} "
                      f"has no episode for it", x.field, file=sp.table_file, index=k,
                      id=rec["path_id"], id_field="path_id")


@check("counts", "count", requires=_READ)
def counts(s: SplitSubject) -> None:
    """num_examples, num_instructions, num_input_paths, num_perturbable_paths, paths_skipped,
    steps_rejected (and sets_rejected for K >= 2) are those of the files."""
    sp, run, entries = s.sp, s.run, s.entries
    if sp.record is None:
        return
    where = f"splits[{sp.position}]"

    def compare(key, got, what):
        want = sp.record.get(key)
        if want is not None and want != got:
            s.add("count", f"{where}.{key} is {want}, but {what} {got}", f"{where}.{key}",
                  file="manifest.json")

    compare("num_examples", len(entries), f"{sp.file} has")
    compare("num_instructions", sum(instruction_count(e) for e in entries
                                    if isinstance(e, dict)), f"{sp.file} holds")
    if sp.table is None:
        return
    compare("num_input_paths", len(sp.table), f"{sp.table_file} lists")
    if not all(sp.table_valid):
        return
    for key, got in _table_counts(run, sp).items():
        compare(key, got, f"{sp.table_file} {'has' if key.startswith('num') else 'gives'}")
    if run.deletions is not None and run.deletions >= 2 and "sets_rejected" not in sp.record:
        got = _table_counts(run, sp)["sets_rejected"]
        s.add("count", f"{where}.sets_rejected is missing, but config.deletions is "
              f"{run.deletions} and {sp.table_file} gives {got}", f"{where}.sets_rejected",
              file="manifest.json")


def _table_counts(run: Run, sp: SplitState) -> dict:
    """The counts of the manifest's split record that the table gives."""
    candidates = [[(x.steps, x.reason) for x in sets_of(run, sp, k) or ()]
                  for k in range(len(sp.table))]
    return split_counts(sp.table, candidates, run.is_multi)


@check("counts", ("input_checksum", "unreadable", "input_mismatch", "unknown_original"),
       requires=_READ)
def inputs(s: SplitSubject) -> None:
    """With --annotations: the split's input file is the one the build read, the table lists
    exactly its paths, and each episode keeps every field of its input entry."""
    run, sp = s.run, s.sp
    if run.annotations is None or run.manifest is None:
        return
    given = run.manifest.get("inputs")
    listed = given.get("annotations") if isinstance(given, dict) else None
    source = next((a for a in listed or () if isinstance(a, dict) and a.get("split") == sp.name),
                  None)
    if source is None:
        run.report.notes.append(f"split {sp.name}: the manifest names no input file, so it was "
                                "not checked against one")
        return
    why = name_problem(source.get("file"))
    if why is not None:
        run.report.notes.append(f"split {sp.name}: the manifest's input file name "
                                f"{printable(repr(source.get('file')))} {why}, so it was not "
                                f"looked for in {run.annotations}")
        return
    path = run.annotations / source["file"]
    if not path.is_file():
        run.report.notes.append(f"split {sp.name}: {source['file']} is not in "
                                f"{run.annotations}, so it was not checked against its input")
        return
    run.report.files_checked += 1
    size, sha = file_sha256(path)
    if (size, sha) != (source.get("num_bytes"), source.get("sha256")):
        s.add("input_checksum", f"{size} bytes, SHA-256 {sha}, but the build read "
              f"{source.get('num_bytes')} bytes, SHA-256 {source.get('sha256')}", file=str(path))
    try:
        original = read_entries(path)
    except InputError as err:
        s.add("unreadable", str(err), file=str(path))
        return
    by_id: dict = {}
    for x in original:
        if isinstance(x, dict) and is_id(x.get(run.id_field)):
            by_id.setdefault(x[run.id_field], []).append(x)
    if sp.table is not None:
        _table_against_input(s, original, by_id, source["file"])
    _entries_against_input(s, by_id, source["file"])


def _table_against_input(s: SplitSubject, original: list, by_id: dict, name: str) -> None:
    sp, idf = s.sp, s.run.id_field
    have = Counter(r.get("path_id") for r in sp.table if isinstance(r, dict))
    want = Counter(x.get(idf) for x in original if isinstance(x, dict))
    if have != want:
        s.add("input_mismatch", f"lists {sum(have.values())} paths, "
              f"{sum((have - want).values())} of them not in {name}, which has "
              f"{sum(want.values())} ({sum((want - have).values())} not listed)",
              file=sp.table_file)
    for k, r in enumerate(sp.table):
        if sp.table_valid[k] and r["path_id"] in by_id and not any(
            (r["path"], r["scan"]) == (_input_path(x, s.run.path_field), x.get("scan"))
            for x in by_id[r["path_id"]]
        ):
            s.add("input_mismatch", f"path or scan is not that of the input entry in {name}",
                  file=sp.table_file, index=k, id=r["path_id"], id_field="path_id")


def _entries_against_input(s: SplitSubject, by_id: dict, name: str) -> None:
    run, sp = s.run, s.sp
    idf, okey = run.id_field, run.original_key
    replaced = {idf: okey, "path": "original_path", "distance": "original_distance"}
    if idf != "path_id":
        replaced["path_id"] = "original_path_id"
    new_fields = set(ADDED_FIELDS) | {okey, "path", "distance", "path_id"}
    for i, e in enumerate(s.entries):
        if not isinstance(e, dict) or not is_id(e.get(okey)):
            continue
        nid = e.get(idf) if is_id(e.get(idf)) else None
        candidates = by_id.get(e[okey])
        if candidates is None:
            if sp.table_index is None or e[okey] in sp.table_index:
                s.add("unknown_original", f"{okey} {e[okey]!r} is not an {idf} of {name}",
                      okey, index=i, id=nid)
            continue  # else reported with the table
        best, cut = None, cut_field(e) if "path" not in e else None
        # PP-NDH: the cut field is the one replaced
        fields = (replaced, new_fields) if cut is None else _ndh_fields(replaced, new_fields, cut)
        for x in candidates:
            issues = _field_issues(e, x, *fields)
            if not issues:
                break
            best = best or issues
        else:
            s.add("input_mismatch", "; ".join(best), index=i, id=nid)


def _input_path(x: dict, path_field: str):
    """The path an input entry's table record holds: ``path``, or an NDH entry's chosen one."""
    if "path" in x or not is_ndh(x):
        return x.get("path")
    try:
        return x[resolve_field(x, path_field)]
    except (KeyError, IndexError, TypeError):
        return None


def _ndh_fields(replaced: dict, new_fields: set, cut: str) -> tuple[dict, set]:
    """``replaced`` and ``new_fields`` for a PP-NDH episode cut on field ``cut``."""
    replaced = {k: v for k, v in replaced.items() if k not in ("path", "path_id")}
    replaced[cut] = f"original_{cut}"
    return replaced, (new_fields - {"path", "path_id"}) | {cut, f"original_{cut}"}


def _field_issues(e: dict, x: dict, replaced: dict, new_fields: set) -> list[str]:
    issues = []
    for key, value in x.items():
        if key in replaced:
            if e.get(replaced[key]) != value:
                issues.append(f"{replaced[key]} is not the input's {key}")
        elif key not in e:
            issues.append(f"field '{key}' of the input entry is missing")
        elif e[key] != value:
            issues.append(f"field '{key}' is not the input entry's")
    return issues + [f"field '{key}' is not in the input entry"
                     for key in sorted(set(e) - set(x) - new_fields)]
