"""Build a versioned PP-R2R dataset directory from connectivity graphs and R2R-format splits.

The directory ``OUT/NAME/VERSION/`` holds, for every input annotation file:

* the split file, under the input's own file name (``R2R_val_seen.json`` in, ``R2R_val_seen.json``
  out): one entry per perturbed episode, every input field kept, ``path`` and ``distance``
  replaced by the perturbation-aware path and its length, a new integer ``path_id`` (see
  :func:`episode_id`), and the fields of :data:`ADDED_FIELDS`;
* ``deletable_edges/<file name>``: Algorithm 1's ``OPA`` for that split, one record per input path
  with every step, whether it is deletable and, if not, why;
* ``manifest.json``, written last (see :mod:`pp_r2r.manifest`).

The directory is assembled under a temporary name and renamed into place, so a finished dataset
is never half-written.
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Sequence, TypeVar

import networkx as nx

from pp_r2r.connectivity import ConnectivityStore
from pp_r2r.episodes import AnnotationFile, Annotations, describe_entry, read_annotations
from pp_r2r.errors import AnnotationError, InputError, OutputError
from pp_r2r.jsonio import atomic_directory, dumps_data, dumps_meta, sha256_bytes
from pp_r2r.manifest import build_manifest
from pp_r2r.perturb import Perturbation, Perturber, path_length, scan_radius

__all__ = [
    "ADDED_FIELDS",
    "ID_OFFSET",
    "ID_STRIDE",
    "BuildResult",
    "SplitResult",
    "episode_id",
    "parse_radius",
    "build_dataset",
]

T = TypeVar("T")

ID_OFFSET = 10**12
"""Every new ``path_id`` is at least this large, so it never equals an input id below it."""
ID_STRIDE = 1000
"""Steps per original path the id scheme can number (``t < ID_STRIDE``)."""
MAX_ORIGINAL_ID = 10**9
"""Original ids must lie in ``[0, MAX_ORIGINAL_ID)`` for the scheme to stay injective."""

ID_SCHEME = {
    "name": "offset-stride",
    "formula": f"{ID_OFFSET} + original_path_id * {ID_STRIDE} + step",
    "offset": ID_OFFSET,
    "stride": ID_STRIDE,
}

ADDED_FIELDS = ("original_path_id", "original_path", "original_distance", "perturbation")
"""Fields a build adds to each entry (an input entry that already has one is rejected)."""

RADIUS_MODES = ("none", "mean", "median")

SKIP_SINGLE = "single_viewpoint"
SKIP_NONE_DELETABLE = "no_deletable_step"


def episode_id(original_path_id: int, step: int) -> int:
    """The ``path_id`` of the episode that deletes step ``step`` of path ``original_path_id``.

    ``ID_OFFSET + original_path_id * ID_STRIDE + step``: injective, stable, and readable (the
    last three digits are the step, the digits before them after the leading ``1`` the original
    id). It is disjoint from every original id below ``ID_OFFSET``.

    >>> episode_id(5593, 2)
    1000005593002
    >>> divmod(episode_id(5593, 2) - ID_OFFSET, ID_STRIDE)
    (5593, 2)
    """
    if not 0 <= original_path_id < MAX_ORIGINAL_ID:
        raise ValueError(f"path_id {original_path_id} is outside [0, {MAX_ORIGINAL_ID})")
    if not 0 <= step < ID_STRIDE:
        raise ValueError(f"step {step} is outside [0, {ID_STRIDE})")
    return ID_OFFSET + original_path_id * ID_STRIDE + step


def parse_radius(value: str | float | None) -> str | float:
    """Normalise a ``--radius`` value: ``none``, ``mean``, ``median`` or positive metres.

    >>> parse_radius("Mean"), parse_radius("1.5"), parse_radius(None)
    ('mean', 1.5, 'none')
    """
    if value is None:
        return "none"
    if isinstance(value, str):
        text = value.strip().lower()
        if text in RADIUS_MODES:
            return text
        try:
            value = float(text)
        except ValueError:
            raise ValueError(
                f"{value!r} is not a radius: use none, mean, median or a distance in metres"
            ) from None
    value = float(value)
    if not value > 0 or value == float("inf"):
        raise ValueError(f"radius {value} must be a positive, finite number of metres")
    return value


@dataclass
class SplitResult:
    """What the build did with one annotation file."""

    source: AnnotationFile
    file: str
    num_input_paths: int
    num_perturbable_paths: int = 0
    num_examples: int = 0
    num_instructions: int = 0
    paths_skipped: Counter = field(default_factory=Counter)
    steps_rejected: Counter = field(default_factory=Counter)


@dataclass
class BuildResult:
    """The finished dataset directory and its manifest."""

    directory: Path
    manifest: dict
    splits: list[SplitResult]
    asymmetric_pairs: dict[str, int]


def _identity(iterable: Iterable[T], label: str) -> Iterable[T]:
    return iterable


def _check_walk(G: nx.Graph, path: Sequence[str], where: str) -> None:
    scan = G.graph.get("scan")
    for k, vp in enumerate(path):
        if vp not in G:
            what = "an excluded" if vp in G.graph.get("excluded", ()) else "not a"
            raise AnnotationError(
                f"{where}: field 'path[{k}]': {vp} is {what} viewpoint of scan {scan}"
            )
    for k, (a, b) in enumerate(zip(path, path[1:])):
        if not G.has_edge(a, b):
            raise AnnotationError(
                f"{where}: field 'path[{k + 1}]': {b} is not a navigable neighbour of "
                f"path[{k}] {a} in scan {scan}"
            )


def _episode(entry: dict, new_id: int, p: Perturbation, original_length: float, r) -> dict:
    out = dict(entry)
    out["path_id"] = new_id
    out["path"] = list(p.path)
    out["distance"] = p.length
    out["original_path_id"] = entry["path_id"]
    out["original_path"] = entry["path"]
    out["original_distance"] = entry.get("distance", original_length)
    out["perturbation"] = {
        "step": p.step,
        "deleted_edge": list(p.deleted_edge),
        "rejoin_index": p.rejoin_index,
        "rejoin_node": p.rejoin_node,
        "detour": list(p.detour),
        "detour_length": p.detour_length,
        "radius": r,
        "nearest_alternative": p.nearest_alternative,
    }
    return out


def build_dataset(
    connectivity: str | Path,
    annotations: Sequence[AnnotationFile],
    out: str | Path = "out",
    *,
    radius: str | float = "mean",
    name: str = "pp_r2r",
    version: str = "1.0.0",
    force: bool = False,
    progress: Callable[[Iterable[T], str], Iterable[T]] = _identity,
) -> BuildResult:
    """Build PP-R2R from a connectivity folder and R2R-format annotation files.

    Parameters
    ----------
    connectivity : path
        Folder of ``{scan}_connectivity.json`` files; only the scans the annotations use are read.
    annotations : sequence of AnnotationFile
        The input splits (see :func:`pp_r2r.episodes.parse_annotation_arg`).
    out : path
        Parent folder; the dataset is written to ``out/name/version``.
    radius : {"none", "mean", "median"} or float
        The neighbour-distance rule of Section C.2 (see :func:`pp_r2r.perturb.scan_radius`).
    name, version : str
        Dataset name and semantic version ``X.Y.Z``.
    force : bool
        Replace an existing ``out/name/version``.
    progress : callable
        ``progress(iterable, label)`` wraps the per-scan loop (the CLI passes a progress bar).

    Returns
    -------
    BuildResult

    Raises
    ------
    InputError, ConnectivityError, AnnotationError
        Bad input, naming the file, the entry and the field. Nothing is written.
    OutputError
        The target exists (without ``force``) or cannot be written.
    """
    radius = parse_radius(radius)
    if not re.fullmatch(r"\d+\.\d+\.\d+", version):
        raise ValueError(f"version {version!r} is not MAJOR.MINOR.PATCH")
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", name) or name in (".", ".."):
        raise ValueError(f"dataset name {name!r} may hold only letters, digits, '_', '-', '.'")
    if not annotations:
        raise InputError("no annotation files given")
    target = Path(out) / name / version
    if target.exists() and not force:
        raise OutputError(f"{target} already exists - pass --force to replace it")

    store = ConnectivityStore(connectivity)
    splits = _read_all(annotations)

    # Work scan by scan so that each scan's shortest-path cache is shared by every split and
    # then released; results are put back in input order.
    jobs: dict[str, list[tuple[int, int]]] = {}
    for s, ann in enumerate(splits):
        for i, entry in enumerate(ann.entries):
            jobs.setdefault(entry["scan"], []).append((s, i))
    episodes: list[list[list[dict] | None]] = [[None] * len(a.entries) for a in splits]
    opa: list[list[dict | None]] = [[None] * len(a.entries) for a in splits]
    results = [
        SplitResult(a.source, a.source.path.name, len(a.entries)) for a in splits
    ]
    radius_per_scan: dict[str, float | None] = {}
    for scan in progress(sorted(jobs), "perturbing"):
        G = store.graph(scan)
        r = scan_radius(G, radius)
        radius_per_scan[scan] = r
        perturber = Perturber(G, r)
        for s, i in jobs[scan]:
            entry = splits[s].entries[i]
            where = describe_entry(str(splits[s].source.path), i, entry)
            path = entry["path"]
            _check_walk(G, path, where)
            if len(path) - 1 >= ID_STRIDE:
                raise AnnotationError(f"{where}: field 'path' has more than {ID_STRIDE} steps")
            if not 0 <= entry["path_id"] < MAX_ORIGINAL_ID:
                raise AnnotationError(
                    f"{where}: field 'path_id' must lie in [0, {MAX_ORIGINAL_ID}) for the id scheme"
                )
            clash = [f for f in ADDED_FIELDS if f in entry]
            if clash:
                raise AnnotationError(
                    f"{where}: field '{clash[0]}' is one the build adds - is this already PP-R2R?"
                )
            original_length = path_length(G, path)
            steps, made = [], []
            for t in range(len(path) - 1):
                reason, perturbation = perturber.evaluate(path, t)
                new_id = None
                if perturbation is not None:
                    new_id = episode_id(entry["path_id"], t)
                    made.append(_episode(entry, new_id, perturbation, original_length, r))
                else:
                    results[s].steps_rejected[reason] += 1
                steps.append(
                    {"step": t, "edge": [path[t], path[t + 1]], "deletable": reason is None,
                     "reason": reason, "new_path_id": new_id}
                )
            episodes[s][i] = made
            opa[s][i] = {"path_id": entry["path_id"], "scan": scan, "path": path, "steps": steps}
            res = results[s]
            if len(path) == 1:
                res.paths_skipped[SKIP_SINGLE] += 1
            elif not made:
                res.paths_skipped[SKIP_NONE_DELETABLE] += 1
            else:
                res.num_perturbable_paths += 1
                res.num_examples += len(made)
                res.num_instructions += sum(
                    len(e["instructions"]) for e in made if isinstance(e.get("instructions"), list)
                )

    _check_ids_disjoint(splits, episodes)

    files: dict[str, bytes] = {}
    for s, ann in enumerate(splits):
        files[ann.source.path.name] = dumps_data([e for made in episodes[s] for e in made])
        files[f"deletable_edges/{ann.source.path.name}"] = dumps_data(opa[s])
    manifest = build_manifest(
        name=name,
        version=version,
        config={"radius": radius, "id_scheme": ID_SCHEME, "format": "json"},
        annotations=splits,
        connectivity=store.files,
        radius_per_scan=radius_per_scan if radius != "none" else None,
        splits=results,
        files={k: (len(v), sha256_bytes(v)) for k, v in files.items()},
        asymmetric_pairs={
            s: len(store.graph(s).graph["asymmetric_pairs"])
            for s in sorted(jobs)
            if store.graph(s).graph["asymmetric_pairs"]
        },
    )
    with atomic_directory(target, force=force) as tmp:
        (tmp / "deletable_edges").mkdir()
        for rel, data in files.items():
            (tmp / rel).write_bytes(data)
        (tmp / "manifest.json").write_bytes(dumps_meta(manifest))
    return BuildResult(target, manifest, results, manifest["warnings"]["asymmetric_pairs"])


def _read_all(annotations: Sequence[AnnotationFile]) -> list[Annotations]:
    names: dict[str, AnnotationFile] = {}
    splits: dict[str, AnnotationFile] = {}
    for a in annotations:
        if a.path.name in names:
            raise InputError(
                f"{a.path}: same file name as {names[a.path.name].path}; split files keep their "
                "input names, so two inputs cannot share one"
            )
        if a.split in splits:
            raise InputError(
                f"{a.path}: split name '{a.split}' is also that of {splits[a.split].path} - "
                "name them with NAME=PATH"
            )
        if a.path.name == "manifest.json":
            raise InputError(f"{a.path}: an input may not be called manifest.json")
        names[a.path.name] = splits[a.split] = a
    return [read_annotations(a) for a in annotations]


def _check_ids_disjoint(splits: list[Annotations], episodes) -> None:
    original = {}
    for ann in splits:
        for e in ann.entries:
            original.setdefault(e["path_id"], ann.source.path)
    for ann, per_split in zip(splits, episodes):
        for made in per_split:
            for e in made:
                if e["path_id"] in original:
                    raise AnnotationError(
                        f"{ann.source.path}: new path_id {e['path_id']} equals an input path_id "
                        f"of {original[e['path_id']]}"
                    )
