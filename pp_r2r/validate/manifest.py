"""The checks of ``manifest.json`` (scope ``manifest``) and of the dataset as a whole at the end
(scope ``dataset``: r per scan recomputed from the graphs, ``stats.json``)."""

from __future__ import annotations

import hashlib
import math
import statistics

import orjson

from pp_r2r.core.ndh import PATH_FIELDS
from pp_r2r.core.ids import id_scheme
from pp_r2r.core.perturb import POLICIES
from pp_r2r.errors import InputError
from pp_r2r.io.dataset import table_file
from pp_r2r.io.manifest import MANIFEST, ManifestNotFound, manifest_bytes, parse_manifest
from pp_r2r.io.names import UnsafeName, printable
from pp_r2r.io.jsonio import dumps_meta, is_gzip, is_jsonl
from pp_r2r.io.schemas import load_schema, schema_names
from pp_r2r.validate.registry import check
from pp_r2r.validate.schema import schema_check
from pp_r2r.validate.state import (
    UNKNOWN,
    Run,
    SplitState,
    fmt,
    is_number,
    leads_out,
    safe_relative,
)

__all__ = ["discover_splits"]

_READ = ("missing_file", "unreadable")


@check("manifest", _READ)
def manifest_file(run: Run) -> None:
    """manifest.json is there and holds a JSON object."""
    missing = ("manifest.json is not there - is this a dataset directory OUT/NAME/VERSION, "
               "and did its build finish?")
    try:  # located and read as every command reads it; what it holds is checked here
        path, raw = manifest_bytes(run.dir)
    except ManifestNotFound:
        run.add("missing_file", missing)
        return
    except UnsafeName:
        run.add("unreadable", f"a symbolic link out of the dataset directory, to "
                f"{leads_out(run.dir, MANIFEST)} - it is not read")
        return
    except InputError as err:  # not a regular file (a folder, a named pipe), or a read error
        if not (run.dir / MANIFEST).is_file():
            run.add("missing_file", missing)
        else:
            run.add("unreadable", str(err).removeprefix(f"{run.dir / MANIFEST}: "))
        return
    run.report.files_checked += 1
    run.manifest_sha256 = hashlib.sha256(raw).hexdigest()
    try:
        m = parse_manifest(raw, path)
    except InputError as err:
        run.add("unreadable", f"not valid JSON ({err.__cause__})")
        return
    if not isinstance(m, dict):
        run.add("unreadable", f"top level is a {type(m).__name__}, expected an object")
        return
    run.manifest = m


@check("manifest", "schema", requires=_READ)
def manifest_schema(run: Run) -> None:
    """The manifest satisfies schemas/manifest.schema.json."""
    schema_check(run, "manifest", run.manifest)


@check("manifest", "schema_version", requires=_READ)
def schema_version(run: Run) -> None:
    """The manifest names the installed schemas (schema, entry_schema, schema_version)."""
    m = run.manifest
    for key, name in (("schema", "manifest"), ("entry_schema", "entry")):
        want = load_schema(name).get("$id")
        if key in m and m[key] != want:
            run.add("schema_version", f"names {name} schema {m[key]!r}, this pp_r2r has "
                    f"{want!r}", key)
    want = load_schema("manifest").get("schema_version")
    if "schema_version" in m and m["schema_version"] != want:
        run.add("schema_version", f"schema_version is {m['schema_version']!r}, this pp_r2r's "
                f"schemas are {want!r} - validate with a pp_r2r of that schema version",
                "schema_version")


@check("manifest", ("checksum", "id_scheme"), requires=_READ)
def config(run: Run) -> None:
    """config_sha256 is the hash of config; config.id_scheme is this pp_r2r's for K; reads
    the id field, K, consecutive, the policy and the radius setting for the other checks."""
    config = run.manifest.get("config")
    if isinstance(config, dict):
        got = hashlib.sha256(dumps_meta(config)).hexdigest()
        if isinstance(run.manifest.get("config_sha256"), str) and got != (
            run.manifest["config_sha256"]
        ):
            run.add("checksum", f"config_sha256 is {run.manifest['config_sha256']}, but config "
                    f"hashes to {got}", "config_sha256")
        _read_config(run, config)
        _check_id_scheme(run, config.get("id_scheme"))
    run.radius_per_scan = run.manifest.get("radius_per_scan")
    inputs = run.manifest.get("inputs")
    conn = inputs.get("connectivity") if isinstance(inputs, dict) else None
    if isinstance(conn, list):
        run.manifest_scans = {
            c["scan"]: c for c in conn if isinstance(c, dict) and isinstance(c.get("scan"), str)
        }


def _read_config(run: Run, config: dict) -> None:
    if isinstance(config.get("id_field"), str) and config["id_field"]:
        run.id_field = config["id_field"]
    if config.get("path_field") in PATH_FIELDS:
        run.path_field = config["path_field"]
    policy = config.get("gt_policy", "rejoin")
    run.gt_policy = policy if policy in POLICIES else None
    k = config.get("deletions", 1)
    if isinstance(k, int) and not isinstance(k, bool) and k >= 1:
        run.deletions = k
    run.consecutive = config.get("consecutive", False) is True
    radius = config.get("radius")
    if radius in ("none", "mean", "median") or (is_number(radius) and radius > 0):
        run.radius_mode = radius


def _check_id_scheme(run: Run, scheme) -> None:
    if run.deletions is None or not isinstance(scheme, dict):
        return  # the schema says what is wrong
    want = id_scheme(run.deletions)
    got = {k: scheme.get(k) for k in ("offset", "stride")}
    if got != {k: want[k] for k in got}:
        run.add("id_scheme", f"config.id_scheme has offset {got['offset']!r} and stride "
                f"{got['stride']!r}, but this pp_r2r numbers the episodes of --deletions "
                f"{run.deletions} with offset {want['offset']} and stride {want['stride']} "
                "- validate with the pp_r2r that built the dataset", "config.id_scheme")


@check("manifest", ("manifest", "radius"), requires=_READ)
def radius_config(run: Run) -> None:
    """radius_per_scan agrees with config.radius and names the scans of inputs.connectivity."""
    mode, per_scan = run.radius_mode, run.radius_per_scan
    if mode is UNKNOWN:
        return
    if mode == "none":
        if per_scan is not None:
            run.add("manifest", "config.radius is none, but radius_per_scan is not null",
                    "radius_per_scan")
        return
    if not isinstance(per_scan, dict):
        run.add("manifest", f"config.radius is {mode}, but radius_per_scan gives no r per scan",
                "radius_per_scan")
        run.radius_per_scan = None
        return
    if run.manifest_scans is not None and set(per_scan) != set(run.manifest_scans):
        missing = sorted(set(run.manifest_scans) - set(per_scan))
        extra = sorted(set(per_scan) - set(run.manifest_scans))
        run.add("manifest", "radius_per_scan and inputs.connectivity name different scans"
                + (f"; no r for {', '.join(missing)}" if missing else "")
                + (f"; r for unread {', '.join(extra)}" if extra else ""), "radius_per_scan")
    if is_number(mode):
        for scan, r in per_scan.items():
            if r != mode:
                run.add("radius", f"radius_per_scan gives r = {fmt(r)} m for scan {scan}, but "
                        f"config.radius is {fmt(mode)} m", f"radius_per_scan.{scan}")


@check("manifest", "manifest", requires=_READ)
def split_records(run: Run) -> None:
    """Each of splits[] names a file in the directory (and a table), once, with the format and
    compression its file name gives."""
    seen: dict[str, dict] = {"name": {}, "file": {}}
    raw = run.manifest.get("splits")
    for k, s in enumerate(raw if isinstance(raw, list) else []):
        if isinstance(s, dict):
            sp = _split_record(run, k, s, seen)
            if sp is not None:
                run.splits.append(sp)


def _split_record(run: Run, k: int, s: dict, seen: dict) -> SplitState | None:
    where, file = f"splits[{k}]", s.get("file")
    if not safe_relative(file) or file == MANIFEST or "/" in file:
        run.add("manifest", f"{where}.file {_shown(file)} is not a file name in the dataset "
                "directory", f"{where}.file")
        return None
    if leads_out(run.dir, file):
        run.add("manifest", f"{where}.file {file!r} is a symbolic link out of the dataset "
                f"directory, to {leads_out(run.dir, file)} - it is not read", f"{where}.file")
        return None
    for what in ("name", "file"):
        value = s.get(what)
        if isinstance(value, str) and value in seen[what]:
            run.add("manifest", f"{where}.{what} {value!r} is also that of "
                    f"splits[{seen[what][value]}]", f"{where}.{what}")
        elif isinstance(value, str):
            seen[what][value] = k
    form = "jsonl" if is_jsonl(file) else "json"
    if "format" in s and s["format"] != form:
        run.add("manifest", f"{where}.format is {s['format']!r}, but {file} is read as {form}",
                f"{where}.format")
    comp = "gzip" if is_gzip(file) else None
    if "compression" in s and s["compression"] != comp:
        run.add("manifest", f"{where}.compression is {s['compression']!r}, but {file} is read "
                f"as {comp!r}", f"{where}.compression")
    table = s.get("deletable_edges")
    table_name = table.get("file") if isinstance(table, dict) else None
    if table_name is not None and (not safe_relative(table_name)
                                   or table_name in (MANIFEST, file)):
        run.add("manifest", f"{where}.deletable_edges.file {_shown(table_name)} is not a file in "
                "the dataset directory", f"{where}.deletable_edges.file")
        table_name = None
    elif table_name is not None and leads_out(run.dir, table_name):
        run.add("manifest", f"{where}.deletable_edges.file {table_name!r} is a symbolic link out "
                f"of the dataset directory, to {leads_out(run.dir, table_name)} - it is not read",
                f"{where}.deletable_edges.file")
        table_name = None
    name = s["name"] if isinstance(s.get("name"), str) else file
    return SplitState(name, file, table_name, s, k)


def _shown(name) -> str:
    return printable(repr(name))


def discover_splits(run: Run) -> list[SplitState]:
    """Without a usable manifest: the split files and tables that are on disk."""
    return [SplitState(p.name, p.name, table_file(p.name), None, None)
            for p in sorted(run.dir.iterdir())
            if p.is_file() and p.name not in (MANIFEST, "stats.json")
            and p.name.removesuffix(".gz").endswith((".json", ".jsonl"))
            and not leads_out(run.dir, p.name)]


# --- the dataset as a whole ------------------------------------------------------------------


@check("dataset", "radius")
def radius_per_scan(run: Run) -> None:
    """With the graphs: r per scan of a mean or median radius is that of the scan's edges."""
    if run.store is None or run.radius_mode not in ("mean", "median"):
        return
    for scan, r in sorted((run.radius_per_scan or {}).items()):
        g = run.graph(scan)
        if g is None or not is_number(r):
            continue
        lengths = [w for _, _, w in g.G.edges(data="weight", default=1)]
        if not lengths:
            want = 0.0
        elif run.radius_mode == "mean":
            want = math.fsum(lengths) / len(lengths)
        else:
            want = float(statistics.median(lengths))
        if not math.isclose(r, want, rel_tol=1e-9, abs_tol=1e-12):
            run.add("radius", f"radius_per_scan gives r = {fmt(r)} m for scan {scan}, but the "
                    f"{run.radius_mode} edge length of its graph is {fmt(want)} m",
                    f"radius_per_scan.{scan}")


@check("dataset", ("unreadable", "schema", "checksum"))
def stats_file(run: Run) -> None:
    """stats.json, where there is one, satisfies its schema and comes from this manifest."""
    path = run.dir / "stats.json"
    if not path.is_file():
        return
    if "stats" not in schema_names():
        run.report.notes.append("stats.json not checked: this pp_r2r has no stats schema")
        return
    run.report.files_checked += 1
    try:
        stats = orjson.loads(path.read_bytes())
    except orjson.JSONDecodeError as err:
        run.add("unreadable", f"not valid JSON ({err})", file="stats.json")
        return
    schema_check(run, "stats", stats, file="stats.json")
    source = stats.get("source") if isinstance(stats, dict) else None
    made_from = source.get("manifest_sha256") if isinstance(source, dict) else None
    if isinstance(made_from, str) and run.manifest_sha256 and made_from != run.manifest_sha256:
        run.add("checksum", f"source.manifest_sha256 is {made_from}, but manifest.json is "
                f"{run.manifest_sha256}: stats.json is from another build - rerun pp-r2r stats",
                "source.manifest_sha256", file="stats.json")
