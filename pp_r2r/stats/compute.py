"""The numbers: each split's Tables 1-3 and detours, the per-scan counts, and the statistics of a
dataset directory as one JSON-ready dict (:func:`dataset_stats`).

One code path for every ``K``: a path's episodes are its qualifying deletion sets, one per
deletable step when ``K = 1`` (:class:`~pp_r2r.stats.read.InputPath`), and every episode's
perturbation is read as :class:`~pp_r2r.core.records.EntryPerturbation`. A ``K = 1``
dataset's output leaves out the fields that only ``K >= 2`` shows (:data:`MULTI_ONLY`).
"""

from __future__ import annotations

import os
from collections import Counter
from typing import Callable

from pp_r2r._version import __version__
from pp_r2r.io.jsonio import file_sha256
from pp_r2r.stats.definitions import (
    BINS,
    DETOURS_DEFINITION_MULTI,
    FOUND_PARTITION_DEFINITION,
    PARTS,
    SET_BINS,
    SETS_DEFINITION,
    TABLE3_DEFINITION,
    TABLE3_DEFINITION_MULTI,
    TABLES,
    deletable_bin,
    deletion_setting,
    found_step_parts,
    histogram,
    set_bin,
    share,
    step_thirds,
    summary,
)
from pp_r2r.stats.read import GraphLengths, InputPath, open_dataset, read_split

__all__ = ["STATS_SCHEMA_ID", "STATS_SCHEMA_VERSION", "MULTI_ONLY", "split_sections",
           "dataset_stats"]

STATS_SCHEMA_VERSION = "1.0.0"
STATS_SCHEMA_ID = "https://pp-r2r.github.io/schemas/1.0.0/stats.schema.json"

MULTI_ONLY = {
    "table2": ("sets",),
    "table3": ("deleted_steps",),
    "detours": ("detours", "detours_per_episode", "detours_per_episode_histogram",
                "detour_length"),
}
"""Fields of a split's sections shown for ``--deletions K >= 2`` only: for ``K = 1`` the output
is the paper's tables, as it was before several deletions existed."""

Lengths = Callable[[str, list, str], float]


def _table1(paths: list[InputPath], lengths: Lengths | None) -> tuple[dict, int]:
    """Table 1, and how many R2R distances are unknown (paths without an episode, no graph)."""
    episodes = [e for p in paths for e in p.episodes]
    distances, unknown = [], 0
    for p in paths:
        if p.episodes:
            distances.append(p.episodes[0]["original_distance"])
        elif lengths is not None:
            distances.append(lengths(p.scan, p.path, p.where))
        else:
            unknown += 1
    table = {
        "r2r": {
            "trajectories": len(paths),
            "steps": summary(len(p.path) for p in paths),
            "distance": None if unknown else summary(distances),
        },
        "pp_r2r": {
            "trajectories": sum(bool(p.qualifying) for p in paths),
            "episodes": len(episodes),
            "steps": summary(len(e["path"]) for e in episodes),
            "distance": summary(e["distance"] for e in episodes),
        },
    }
    return table, unknown


def _table2(paths: list[InputPath]) -> dict:
    perturbable = [p for p in paths if p.qualifying]
    ks = [len(p.deletable) for p in perturbable]
    n_sets = [len(p.qualifying) for p in perturbable]
    candidates = [c for p in paths for c in p.candidates]
    rejected = Counter(reason for _, reason in candidates if reason is not None)
    return {
        "paths": len(ks),
        "deletable_steps": summary(ks),
        "histogram": histogram(ks),
        "bins": {b: share(sum(deletable_bin(k) == b for k in ks), len(ks)) for b in BINS},
        "sets": {
            "per_path": summary(n_sets),
            "histogram": histogram(n_sets),
            "bins": {b: share(sum(set_bin(n) == b for n in n_sets), len(n_sets))
                     for b in SET_BINS},
            "candidates": len(candidates),
            "rejected": share(sum(rejected.values()), len(candidates)),
            "rejected_by_reason": dict(sorted(rejected.items())),
            "paths_without_set": sum(bool(p.deletable) and not p.qualifying for p in paths),
        },
    }


def _parts_hit(parts: list[tuple[str, ...]], p: InputPath) -> set[str]:
    """The parts a perturbable path counts for: those of its deleted steps."""
    return {part for ts in p.qualifying for t in ts for part in parts[t]}


def _table3(paths: list[InputPath]) -> dict:
    hit: Counter = Counter()
    steps: Counter = Counter()
    found: Counter = Counter()
    n_paths = n_steps = n_found = 0
    for p in paths:
        if not p.qualifying:
            continue
        n_paths += 1
        thirds = step_thirds(len(p.path))
        hit.update(_parts_hit(thirds, p))
        for ts in p.qualifying:
            n_steps += len(ts)
            for t in ts:
                steps.update(thirds[t])
        found_parts = found_step_parts(len(p.path))
        if found_parts is not None:
            n_found += 1
            found.update(_parts_hit(found_parts, p))
    return {
        "paths": n_paths,
        **{part: share(hit[part], n_paths) for part in PARTS},
        "deleted_steps": {"count": n_steps, **{part: share(steps[part], n_steps)
                                               for part in PARTS}},
        "found_partition": {"paths": n_found, **{part: found[part] for part in PARTS}},
    }


def _detours(paths: list[InputPath]) -> dict:
    """Per episode, then per detour; the backtracking rule as the module :mod:`pp_r2r.stats`
    defines it (a viewpoint the path had left before the detour's start)."""
    episodes = [(e, c) for p in paths for e, c in zip(p.episodes, p.cuts)]
    extra_steps = [len(e["path"]) - len(e["original_path"]) for e, _ in episodes]
    offsets, lengths, per_episode = [], [], []
    at_goal = backtracking = 0
    for e, c in episodes:
        original, walked, pos = e["original_path"], [], 0
        per_episode.append(len(c.detours))
        for d in c.detours:
            walked.extend(original[pos : d.step])
            offsets.append(d.rejoin_index - d.step)
            lengths.append(d.length)
            at_goal += d.rejoin_index == len(original) - 1
            backtracking += not set(d.path[1:]).isdisjoint(walked)
            walked.extend(d.path[:-1])
            pos = d.rejoin_index
    n = len(offsets)
    return {
        "episodes": len(episodes),
        "extra_steps": summary(extra_steps),
        "extra_steps_histogram": histogram(extra_steps),
        "extra_metres": summary(e["distance"] - e["original_distance"] for e, _ in episodes),
        "rejoin_offset": summary(offsets),
        "rejoin_offset_histogram": histogram(offsets),
        "rejoin_at_next": share(sum(o == 1 for o in offsets), n),
        "rejoin_at_goal": share(at_goal, n),
        "backtracking": share(backtracking, n),
        "detours": n,
        "detours_per_episode": summary(per_episode),
        "detours_per_episode_histogram": histogram(per_episode),
        "detour_length": summary(lengths),
    }


def split_sections(paths: list[InputPath], lengths: Lengths | None = None,
                   k: int = 1) -> tuple[dict, int]:
    """A split's ``table1``, ``table2``, ``table3`` and ``detours``, and the number of its
    paths whose R2R distance is unknown (no episode and no ``lengths``).

    ``k`` is the build's ``K``: for ``K = 1`` the fields of :data:`MULTI_ONLY` are left out.
    """
    table1, unknown = _table1(paths, lengths)
    sections = {"table1": table1, "table2": _table2(paths), "table3": _table3(paths),
                "detours": _detours(paths)}
    if k == 1:
        for section, fields in MULTI_ONLY.items():
            for field in fields:
                del sections[section][field]
    return sections, unknown


def _scans(per_split: list[tuple[str, list[InputPath]]], radius_per_scan: dict) -> list[dict]:
    scans: dict = {}
    for name, paths in per_split:
        for p in paths:
            row = scans.setdefault(p.scan, {"scan": p.scan, "splits": [], "num_input_paths": 0,
                                            "num_perturbable_paths": 0, "num_episodes": 0})
            if name not in row["splits"]:
                row["splits"].append(name)
            row["num_input_paths"] += 1
            row["num_perturbable_paths"] += bool(p.episodes)
            row["num_episodes"] += len(p.episodes)
    for row in scans.values():
        row["radius"] = radius_per_scan.get(row["scan"])
    return [scans[s] for s in sorted(scans)]


def _config(config: dict) -> tuple[dict, dict]:
    """The statistics' ``config`` and ``definitions``: the paper's setting says only its
    radius; another ground truth, or ``K >= 2``, says so, and an NDH build its ``format`` and
    ``path_field``."""
    deletions, consecutive, policy = deletion_setting(config)
    out: dict = {"radius": config["radius"]}
    if config.get("format") == "ndh":
        out.update(format="ndh", path_field=config.get("path_field"))
    definitions = {"table3": TABLE3_DEFINITION}
    if deletions > 1:
        out.update(deletions=deletions, consecutive=consecutive, gt_policy=policy)
        definitions = {"table2": SETS_DEFINITION, "table3": TABLE3_DEFINITION_MULTI,
                       "detours": DETOURS_DEFINITION_MULTI}
    elif policy != "rejoin":  # the paper's ground truth is rejoin: say when it is another
        out.update(gt_policy=policy)
    definitions["table3.found_partition"] = FOUND_PARTITION_DEFINITION
    return out, definitions


def _source(ds, kind: str) -> dict:
    m = ds.manifest
    annotations = [{"split": a["split"], "file": a["file"], "sha256": a["sha256"]}
                   for a in m["inputs"]["annotations"]]
    if kind == "r2r":
        return {"kind": "r2r", "annotations": annotations}
    return {"kind": "dataset", "name": m["name"], "version": m["version"],
            "manifest_sha256": file_sha256(ds.manifest_path)[1], "annotations": annotations}


def dataset_stats(directory: str | os.PathLike, *, connectivity=None,
                  source: str = "dataset", verify: bool = True) -> dict:
    """Tables 1-3, detour statistics and per-scan counts of a PP-R2R dataset directory.

    Parameters
    ----------
    directory : path
        ``OUT/NAME/VERSION`` as ``pp-r2r build`` writes it: ``manifest.json``, the split files
        (JSON array or JSON Lines, maybe gzipped) and ``deletable_edges/``.
    connectivity : path, optional
        The connectivity folder the dataset was built from. Only needed for the R2R distance of
        paths with no deletable step (see :mod:`pp_r2r.stats`); its files are checked
        against the SHA-256 the manifest records.
    source : {"dataset", "r2r"}
        ``"r2r"`` when ``directory`` is a build of R2R files made only to measure them (what
        ``pp-r2r stats`` does with R2R files): ``source`` then names the annotation files only.
    verify : bool
        Refuse a split file or table that is not the one the manifest lists (size and SHA-256,
        :class:`pp_r2r.io.dataset.Dataset`); ``False`` reads them anyway.

    Returns
    -------
    dict
        JSON-ready, valid against ``schemas/stats.schema.json``: ``source``, ``config``,
        ``splits`` (per split ``table1``, ``table2``, ``table3``, ``detours``), ``scans``,
        ``radius`` and ``notes`` (``{"table", "text"}``: what a table cannot show, and why).
        For a ``--deletions K >= 2`` dataset ``config`` also holds ``deletions``,
        ``consecutive`` and ``gt_policy``, and the sections the fields of :data:`MULTI_ONLY`.

    Raises
    ------
    InputError
        The directory or a file in it is missing, not valid JSON, breaks its schema (the
        message names the file, the entry and the field), or disagrees with the manifest's
        counts (``num_*``, ``sets_rejected``, ``paths_skipped.no_deletion_set``).
    ConnectivityError
        A connectivity file is missing, malformed or not the one the build read.
    ChecksumMismatch
        With ``verify``: a file is not the one the manifest lists.
    """
    ds = open_dataset(directory, verify=verify)
    manifest = ds.manifest
    k = deletion_setting(manifest["config"])[0]
    lengths = GraphLengths(ds, connectivity) if connectivity is not None else None
    splits, per_split, unknown = [], [], []
    for split in ds.splits:
        paths = read_split(ds, split, k)
        sections, n_unknown = split_sections(paths, lengths, k)
        record = split.record
        splits.append({"name": split.name, "file": record["file"], **sections,
                       "paths_skipped": record["paths_skipped"],
                       "steps_rejected": record["steps_rejected"]})
        per_split.append((split.name, paths))
        if n_unknown:
            unknown.append(f"{split.name} {n_unknown} of {len(paths)}")
    scans = _scans(per_split, manifest["radius_per_scan"] or {})
    notes = []
    if unknown:
        notes.append({"table": "1", "text": (
            "R2R distance unknown where paths were not perturbed (" + ", ".join(unknown)
            + " paths): the dataset does not hold their length - pass --connectivity DIR to "
            "measure them on the graph"
        )})
    config, definitions = _config(manifest["config"])
    radii = [row["radius"] for row in scans if row["radius"] is not None]
    return {
        "schema": STATS_SCHEMA_ID,
        "schema_version": STATS_SCHEMA_VERSION,
        "generator": {"pp_r2r": __version__},
        "source": _source(ds, source),
        "config": config,
        "tables": list(TABLES[:-1]),
        "definitions": definitions,
        "splits": splits,
        "scans": scans,
        "radius": None if config["radius"] == "none" else summary(radii),
        "notes": notes,
    }
