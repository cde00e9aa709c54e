"""Build a versioned PP-R2R dataset directory from connectivity graphs and R2R-family splits.

The directory ``OUT/NAME/VERSION/`` holds, for every input annotation file:

* the split file, under the input's own file name and in its container (``R2R_val_seen.json``
  in, ``R2R_val_seen.json`` out; JSON Lines in, JSON Lines out; gzip in, gzip out): one entry per
  perturbed episode, every input field kept, ``path`` and ``distance`` replaced by the
  perturbation-aware path and its length, new ids (see :func:`new_id`), and the fields of
  :data:`ADDED_FIELDS` (``perturbation`` in either form of :mod:`pp_r2r.core.entry`);
* ``deletable_edges/<name>.json``: Algorithm 1's ``OPA`` for that split, one record per input
  path with every step, whether it is deletable and, if not, why (and with ``deletions >= 2``
  every candidate set of deletable steps, its verdict and its episode's id);
* ``manifest.json``, written last (see :mod:`pp_r2r.build.manifest`).

The directory is assembled under a temporary name and renamed into place, so a finished dataset
is never half-written. Entries are processed in chunks, by ``workers`` processes when asked;
each chunk's output depends only on its entries, so the bytes are the same for every
``workers``.
"""

from __future__ import annotations

import contextlib
import gc
import gzip
import hashlib
import multiprocessing
import os
import re
import shutil
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Callable, Iterable, Iterator, Sequence, TypeVar

import orjson

from pp_r2r.core.graph import ScanGraph
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.annotations import (
    AnnotationFile,
    AnnotationReader,
    check_entry,
    describe_entry,
    parse_lines,
)
from pp_r2r.errors import AnnotationError, InputError, OutputError
from pp_r2r.io.jsonio import atomic_directory, dumps_meta, is_gzip, is_jsonl, open_regular
from pp_r2r.build.manifest import build_manifest
from pp_r2r.core.entry import ADDED_FIELDS, episode_entry
from pp_r2r.core.ids import ID_STRIDE, ID_STRIDE_MULTI, MAX_ORIGINAL_ID, id_scheme, set_rank
from pp_r2r.io.dataset import table_file
from pp_r2r.core.perturb import (
    Perturber,
    check_policy,
    parse_radius,
    scan_radius,
)

__all__ = [
    "BuildResult",
    "SplitResult",
    "build_dataset",
]

T = TypeVar("T")

SKIP_SINGLE = "single_viewpoint"
SKIP_NONE_DELETABLE = "no_deletable_step"
SKIP_NO_SET = "no_deletion_set"
"""``--deletions K``: the path has deletable steps, but no set of ``K`` of them qualifies."""

CHUNK = 4000
"""Entries per unit of work."""
MEMO_PATHS = 250_000
"""Distinct paths whose results a worker keeps: RxR's guides share a path between lines, and
augmentation sets repeat paths (the 1M-path benchmark set has about 211k distinct ones)."""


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
    sets_rejected: Counter = field(default_factory=Counter)
    """``--deletions K``: candidate sets of deletable steps the joint rule rejected, by reason."""

    @property
    def format(self) -> str:
        return "jsonl" if is_jsonl(self.file) else "json"

    @property
    def compression(self) -> str | None:
        return "gzip" if is_gzip(self.file) else None


@dataclass
class BuildResult:
    """The finished dataset directory and its manifest."""

    directory: Path
    manifest: dict
    splits: list[SplitResult]
    asymmetric_pairs: dict[str, int]


def _identity(iterable: Iterable[T], label: str) -> Iterable[T]:
    return iterable


# --- the per-entry work (runs in worker processes when workers > 1) ---------------------------


@dataclass(frozen=True)
class _Config:
    connectivity: str
    radius: str | float
    id_field: str
    gt_policy: str = "rejoin"
    deletions: int = 1
    consecutive: bool = False


@dataclass
class _Chunk:
    """What one chunk of entries gives: output bytes and counts, in input order."""

    episodes: bytes = b""
    num_episodes: int = 0
    opa: bytes = b""
    num_perturbable_paths: int = 0
    num_instructions: int = 0
    paths_skipped: Counter = field(default_factory=Counter)
    steps_rejected: Counter = field(default_factory=Counter)
    sets_rejected: Counter = field(default_factory=Counter)
    scans: dict = field(default_factory=dict)
    """``scan -> (ScanFile, asymmetric pair count, r)`` for every scan the worker has read."""
    string_ids: list = field(default_factory=list)
    start: int = 0
    ids: list = field(default_factory=list)
    """``(id, key)`` of each entry, for :meth:`AnnotationReader.register`."""
    spill: tuple[str, int] | None = None
    """``(file, length of the episodes)`` while a worker's bytes wait in a file."""


class _Worker:
    """Per-process state: graphs, one :class:`Perturber` per scan, results per shared path."""

    def __init__(self, config: _Config):
        self.config = config
        self.store = ConnectivityStore(config.connectivity)
        self.perturbers: dict[str, Perturber] = {}
        self.radius: dict[str, float | None] = {}
        self.memo: dict[tuple, list] = {}

    def perturber(self, scan: str) -> Perturber:
        p = self.perturbers.get(scan)
        if p is None:
            sg = self.store.scan(scan)
            self.radius[scan] = scan_radius(sg, self.config.radius)
            p = self.perturbers[scan] = Perturber.from_scan(
                sg, self.radius[scan], policy=self.config.gt_policy
            )
        return p

    def evaluate(self, scan: str, path: list[str], where: Callable[[], str]):
        """What ``path`` gives, once per path (a per-worker memo).

        With one deletion ``[(step, reason, perturbation)]`` for every step, then the path's
        length; with ``config.deletions`` K >= 2 ``(singles, sets, length)`` of
        :meth:`Perturber.evaluate_sets`. A path that is not a walk of the scan is an error
        naming the field.
        """
        key = (scan, tuple(path))
        hit = self.memo.get(key)
        if hit is not None:
            return hit
        perturber, k = self.perturber(scan), self.config.deletions
        if k == 1 and len(path) - 1 >= ID_STRIDE:
            raise AnnotationError(f"{where()}: field 'path' has more than {ID_STRIDE} steps")
        try:
            if k == 1:
                hit = [(t, *r) for t, r in enumerate(perturber.evaluate_path(path))]
                hit.append(perturber.length(path))
            else:
                singles, sets = perturber.evaluate_sets(path, k, self.config.consecutive)
                hit = (singles, sets, perturber.length(path))
        except Exception:
            _check_walk(self.store.scan(scan), perturber, path, where)  # says what is wrong
            raise
        for steps, _, result in hit[1] if k > 1 else ():
            if result is not None and set_rank(steps) >= ID_STRIDE_MULTI:
                raise AnnotationError(
                    f"{where()}: field 'path': deleting steps {list(steps)} needs id rank "
                    f"{set_rank(steps)}, beyond the id scheme's {ID_STRIDE_MULTI} per path "
                    "(the path is too long for this many deletions with integer ids)"
                )
        if len(self.memo) >= MEMO_PATHS:
            self.memo.clear()
        self.memo[key] = hit
        return hit

    def run(self, file: str, start: int, chunk: bytes | list, jsonl: bool) -> _Chunk:
        """Perturb one chunk: JSON Lines bytes or a list of entries (see ``raw_chunks``)."""
        out = _Chunk()
        id_field = self.config.id_field
        entries = parse_lines(file, start, chunk) if isinstance(chunk, bytes) else chunk
        out.start = start
        out.ids = [check_entry(file, i, e, id_field) for i, e in enumerate(entries, start)]
        episodes: list[bytes] = []
        opa: list[bytes] = []
        for offset, entry in enumerate(entries):
            def where(index=start + offset, entry=entry) -> str:  # only built for an error
                return describe_entry(file, index, entry, id_field)

            _check_ids(entry, id_field, where)
            if self.config.deletions > 1:
                self._add_sets(out, entry, where, episodes, opa)
                continue
            *steps, original_length = self.evaluate(entry["scan"], entry["path"], where)
            table, made = [], 0
            for t, reason, perturbation in steps:
                nid = None
                if perturbation is None:
                    out.steps_rejected[reason] += 1
                else:
                    nid = self._emit(out, episodes, entry, t, perturbation, original_length)
                    made += 1
                table.append({"step": t, "edge": [entry["path"][t], entry["path"][t + 1]],
                              "deletable": perturbation is not None, "reason": reason,
                              "new_path_id": nid})
            opa.append(orjson.dumps({"path_id": entry[id_field], "scan": entry["scan"],
                                     "path": entry["path"], "steps": table}))
            if len(entry["path"]) == 1:
                out.paths_skipped[SKIP_SINGLE] += 1
            elif not made:
                out.paths_skipped[SKIP_NONE_DELETABLE] += 1
            else:
                out.num_perturbable_paths += 1
            out.num_episodes += made
        return self._finish(out, episodes, opa, jsonl)

    def _emit(self, out: _Chunk, episodes: list[bytes], entry: dict, t, perturbation,
              original_length: float):
        """Serialise the episode of ``entry`` that deletes step(s) ``t``, count it; its id."""
        config = self.config
        episode = episode_entry(entry, config.id_field, t, perturbation, original_length,
                                self.radius[entry["scan"]], config.gt_policy)
        nid = episode[config.id_field]
        if isinstance(nid, str):
            out.string_ids.append(nid)
        episodes.append(orjson.dumps(episode))
        instructions = entry.get("instructions")
        if isinstance(instructions, list):
            out.num_instructions += len(instructions)
        return nid

    def _add_sets(self, out: _Chunk, entry: dict, where: Callable[[], str],
                  episodes: list[bytes], opa: list[bytes]) -> None:
        """One entry of a ``--deletions K`` build (``K >= 2``): an episode per qualifying set."""
        config, path = self.config, entry["path"]
        singles, sets, original_length = self.evaluate(entry["scan"], path, where)
        table = [{"step": t, "edge": [path[t], path[t + 1]], "deletable": p is not None,
                  "reason": reason, "new_path_id": None}
                 for t, (reason, p) in enumerate(singles)]
        out.steps_rejected.update(reason for reason, p in singles if p is None)
        records, made = [], 0
        for steps, reason, perturbation in sets:
            nid = None
            if perturbation is None:
                out.sets_rejected[reason] += 1
            else:
                nid = self._emit(out, episodes, entry, steps, perturbation, original_length)
                made += 1
            records.append({"steps": list(steps), "reason": reason, "new_path_id": nid})
        opa.append(orjson.dumps({"path_id": entry[config.id_field], "scan": entry["scan"],
                                 "path": path, "steps": table, "sets": records}))
        if len(path) == 1:
            out.paths_skipped[SKIP_SINGLE] += 1
        elif made:
            out.num_perturbable_paths += 1
        elif any(p is not None for _, p in singles):
            out.paths_skipped[SKIP_NO_SET] += 1
        else:
            out.paths_skipped[SKIP_NONE_DELETABLE] += 1
        out.num_episodes += made

    def _finish(self, out: _Chunk, episodes: list[bytes], opa: list[bytes],
                jsonl: bool) -> _Chunk:
        if jsonl:
            out.episodes = b"\n".join(episodes) + b"\n" if episodes else b""
        else:
            out.episodes = b",".join(episodes)
        out.opa = b",".join(opa)
        out.scans = {
            f.scan: (f, len(self.store.scan(f.scan).asymmetric_pairs), self.radius[f.scan])
            for f in self.store.files
        }
        return out


def _check_walk(sg: ScanGraph, perturber: Perturber, path: Sequence[str],
                where: Callable[[], str]) -> None:
    scan = sg.scan
    for k, vp in enumerate(path):
        if vp not in perturber:
            what = "an excluded" if vp in sg.excluded else "not a"
            raise AnnotationError(
                f"{where()}: field 'path[{k}]': {vp} is {what} viewpoint of scan {scan}"
            )
    for k, (a, b) in enumerate(zip(path, path[1:])):
        if not perturber.is_edge(a, b):
            raise AnnotationError(
                f"{where()}: field 'path[{k + 1}]': {b} is not a navigable neighbour of "
                f"path[{k}] {a} in scan {scan}"
            )


def _check_ids(entry: dict, id_field: str, where: Callable[[], str]) -> None:
    for name in (id_field, "path_id") if id_field != "path_id" else (id_field,):
        value = entry.get(name)
        if isinstance(value, int) and not 0 <= value < MAX_ORIGINAL_ID:
            raise AnnotationError(
                f"{where()}: field '{name}' must lie in [0, {MAX_ORIGINAL_ID}) for the id scheme"
            )
    if not entry.keys().isdisjoint(ADDED_FIELDS) or f"original_{id_field}" in entry:
        added = ADDED_FIELDS + ((f"original_{id_field}",) if id_field != "path_id" else ())
        clash = [f for f in added if f in entry]
        raise AnnotationError(
            f"{where()}: field '{clash[0]}' is one the build adds - is this already PP-R2R?"
        )


_WORKER: _Worker | None = None


def _init_worker(config: _Config) -> None:
    global _WORKER
    gc.disable()  # see _no_gc: a worker process only runs chunks
    _WORKER = _Worker(config)


@contextlib.contextmanager
def _no_gc() -> Iterator[None]:
    """Suspend the cyclic garbage collector while chunks are processed.

    The loop allocates millions of small dicts and lists and makes no reference cycles, while the
    per-worker caches keep millions of objects alive, which every full collection would walk
    again: switching it off saves about a fifth of the CPU time of a large build (measured on
    300k synthetic paths). Reference counting still frees everything as usual.
    """
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _run_chunk(args) -> _Chunk:
    file, start, data, jsonl, lines, spill = args
    chunk = _WORKER.run(file, start, data if lines else orjson.loads(data), jsonl)
    with open(spill, "wb") as f:  # the bytes go through a file, not the result pipe
        f.write(chunk.episodes)
        f.write(chunk.opa)
    chunk.spill = (spill, len(chunk.episodes))
    chunk.episodes = chunk.opa = b""
    return chunk


def _unspill(chunk: _Chunk) -> _Chunk:
    """The chunk with the bytes its worker left in a file (see :func:`_results`), which is
    deleted."""
    path, split = chunk.spill
    with open(path, "rb") as f:
        data = memoryview(f.read())
    os.unlink(path)
    chunk.episodes, chunk.opa, chunk.spill = data[:split], data[split:], None
    return chunk


def _chunks(splits: list[AnnotationReader]) -> Iterator[tuple[int, str, int, list, bool]]:
    for s, reader in enumerate(splits):
        file, jsonl = str(reader.source.path), is_jsonl(reader.source.path)
        for start, chunk in reader.raw_chunks(CHUNK):
            yield s, file, start, chunk, jsonl


def _results(config: _Config, splits: list[AnnotationReader], workers: int, spill: Path):
    """``(split index, chunk)`` in input order, computed here or by ``workers`` processes.

    A worker leaves a chunk's output bytes (about 15 MB of JSON for 4000 entries) in a file of
    the folder ``spill`` (made here, inside the dataset's temporary folder, and removed at the
    end) and returns only the counts: the bytes are copied twice, where returned through the
    pool's result pipe they were pickled, pushed through its 64 KB buffer, read and unpickled
    (BENCHMARKS.md: about a fifth of the CPU time of a large build). Each file is deleted as
    soon as it is read, so the folder holds at most the chunks in flight.
    """
    jobs = _chunks(splits)
    if workers <= 1:
        worker = _Worker(config)
        for s, file, start, entries, jsonl in jobs:
            yield s, worker.run(file, start, entries, jsonl)
        return
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    ctx = multiprocessing.get_context(method)
    spill.mkdir()
    try:
        with ctx.Pool(workers, initializer=_init_worker, initargs=(config,)) as pool:
            # a bounded window of chunks in flight keeps memory flat however large the input
            window: deque = deque()
            for s, file, start, entries, jsonl in jobs:
                lines = isinstance(entries, bytes)
                data = entries if lines else orjson.dumps(entries)
                args = (file, start, data, jsonl, lines, str(spill / f"{s}-{start}"))
                window.append((s, pool.apply_async(_run_chunk, (args,))))
                if len(window) >= 4 * workers:
                    s0, pending = window.popleft()
                    yield s0, _unspill(pending.get())
            while window:
                s0, pending = window.popleft()
                yield s0, _unspill(pending.get())
    finally:
        shutil.rmtree(spill, ignore_errors=True)


# --- writing ---------------------------------------------------------------------------------


class _HashingWriter:
    """A binary file wrapper that counts and hashes what goes through it."""

    def __init__(self, f: BinaryIO):
        self.f = f
        self.sha = hashlib.sha256()
        self.size = 0

    def write(self, data: bytes) -> int:
        self.f.write(data)
        self.sha.update(data)
        self.size += len(data)
        return len(data)

    def flush(self) -> None:
        self.f.flush()


class _SplitWriter:
    """Streams one split file (JSON array or JSON Lines, maybe gzipped) and its OPA table."""

    def __init__(self, directory: Path, result: SplitResult):
        self.result = result
        self.jsonl = is_jsonl(result.file)
        self._raw = open(directory / result.file, "wb")
        self._hash = _HashingWriter(self._raw)
        self._out = (
            gzip.GzipFile(filename="", mode="wb", fileobj=self._hash, mtime=0)
            if is_gzip(result.file) else self._hash
        )
        self._opa_raw = open(directory / table_file(result.file), "wb")
        self._opa = _HashingWriter(self._opa_raw)
        if not self.jsonl:
            self._out.write(b"[")
        self._opa.write(b"[")
        self._any_episode = self._any_path = False

    def add(self, chunk: _Chunk) -> None:
        if chunk.num_episodes:
            if not self.jsonl and self._any_episode:
                self._out.write(b",")
            self._out.write(chunk.episodes)
            self._any_episode = True
        if chunk.opa:
            if self._any_path:
                self._opa.write(b",")
            self._opa.write(chunk.opa)
            self._any_path = True

    def __enter__(self) -> _SplitWriter:
        return self

    def __exit__(self, *exc) -> None:
        self._raw.close()
        self._opa_raw.close()

    def finish(self) -> dict[str, tuple[int, str]]:
        """Close both files; ``{file: (num_bytes, sha256)}``."""
        if not self.jsonl:
            self._out.write(b"]\n")
        if self._out is not self._hash:
            self._out.close()
        self._raw.close()
        self._opa.write(b"]\n")
        self._opa_raw.close()
        return {
            self.result.file: (self._hash.size, self._hash.sha.hexdigest()),
            table_file(self.result.file): (self._opa.size, self._opa.sha.hexdigest()),
        }


def build_dataset(
    connectivity: str | Path,
    annotations: Sequence[AnnotationFile],
    out: str | Path = "out",
    *,
    radius: str | float = "mean",
    gt_policy: str = "rejoin",
    deletions: int = 1,
    consecutive: bool = False,
    name: str = "pp_r2r",
    version: str = "1.0.0",
    id_field: str = "path_id",
    workers: int = 1,
    force: bool = False,
    progress: Callable[[Iterable[T], str], Iterable[T]] = _identity,
) -> BuildResult:
    """Build PP-R2R from a connectivity folder and R2R-family annotation files.

    Parameters
    ----------
    connectivity : path
        Folder of ``{scan}_connectivity.json`` files; only the scans the annotations use are read.
    annotations : sequence of AnnotationFile
        The input splits (see :func:`pp_r2r.io.annotations.parse_annotation_arg`): JSON arrays or JSON
        Lines, gzipped or not.
    out : path
        Parent folder; the dataset is written to ``out/name/version``.
    radius : {"none", "mean", "median"} or float
        The neighbour-distance rule of Section C.2 (see :func:`pp_r2r.core.perturb.scan_radius`).
    gt_policy : {"rejoin", "local-detour", "replan"}
        The ground-truth policy (see :data:`pp_r2r.core.perturb.POLICIES`): ``rejoin`` (Eq. 2-3, the
        default) rejoins the original path at its node nearest to ``v_t``, ``local-detour`` at
        ``v_{t+1}`` (the shortest way round the cut edge), ``replan`` at the goal (the shortest
        way from ``v_t`` to it). The same steps are deletable under each. Recorded in the
        manifest (``config.gt_policy``) and in each entry (``perturbation.policy``).
    deletions : int
        ``K``, the edges deleted per episode (``config.deletions``). With ``K = 1`` (the paper)
        each deletable step is one episode; with ``K >= 2`` each set of ``K`` deletable steps
        whose joint removal keeps the goal reachable from every cut point (see
        :meth:`pp_r2r.core.perturb.Perturber.evaluate_sets`), written in the plural form of
        :mod:`pp_r2r.core.entry`.
    consecutive : bool
        With ``K >= 2``, only runs of ``K`` consecutive steps (R2R-UNO's choice).
    name, version : str
        Dataset name and semantic version ``X.Y.Z``.
    id_field : str
        The entry field whose value identifies an entry and is rewritten per episode (see
        :func:`new_id`); integer or string ids.
    workers : int
        Processes that perturb entries; the output is byte-identical for every value.
    force : bool
        Replace an existing ``out/name/version``.
    progress : callable
        ``progress(iterable, label)`` wraps the loop over chunks of entries (the CLI passes a
        progress bar).

    Returns
    -------
    BuildResult

    Raises
    ------
    InputError, ConnectivityError, AnnotationError
        Bad input, naming the file, the entry and the field. Nothing is left behind.
    OutputError
        The target exists (without ``force``) or cannot be written.
    """
    radius = parse_radius(radius)
    gt_policy = check_policy(gt_policy)
    if isinstance(deletions, bool) or not isinstance(deletions, int) or deletions < 1:
        raise ValueError(f"deletions must be a whole number of at least 1, not {deletions!r}")
    if not re.fullmatch(r"\d+\.\d+\.\d+", version):
        raise ValueError(f"version {version!r} is not MAJOR.MINOR.PATCH")
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", name) or name in (".", ".."):
        raise ValueError(f"dataset name {name!r} may hold only letters, digits, '_', '-', '.'")
    if not annotations:
        raise InputError("no annotation files given")
    target = Path(out) / name / version
    if target.exists() and not force:
        raise OutputError(f"{target} already exists - pass --force to replace it")

    ConnectivityStore(connectivity)  # fails early on a missing folder
    splits = _read_all(annotations, id_field)
    config = _Config(str(connectivity), radius, id_field, gt_policy, deletions, consecutive)
    results = [SplitResult(a.source, a.source.path.name, 0) for a in splits]
    scans: dict[str, tuple] = {}
    files: dict[str, tuple[int, str]] = {}
    made_ids: list[set[str]] = [set() for _ in splits]
    with atomic_directory(target, force=force) as tmp, contextlib.ExitStack() as stack, _no_gc():
        (tmp / "deletable_edges").mkdir()
        writers = [stack.enter_context(_SplitWriter(tmp, r)) for r in results]
        chunks = stack.enter_context(contextlib.closing(
            _results(config, splits, workers, tmp / ".chunks")))
        for s, chunk in progress(chunks, "perturbing"):
            splits[s].register(chunk.start, chunk.ids)
            writers[s].add(chunk)
            made_ids[s].update(chunk.string_ids)
            r = results[s]
            r.num_examples += chunk.num_episodes
            r.num_perturbable_paths += chunk.num_perturbable_paths
            r.num_instructions += chunk.num_instructions
            r.paths_skipped.update(chunk.paths_skipped)
            r.steps_rejected.update(chunk.steps_rejected)
            r.sets_rejected.update(chunk.sets_rejected)
            scans.update(chunk.scans)
        for w in writers:
            files.update(w.finish())
        for r, reader in zip(results, splits):
            r.num_input_paths = reader.num_entries
        # a new string id must not equal any input id (of its own file)
        for s, reader in enumerate(splits):
            clash = min((i for i in made_ids[s] if i in reader.string_ids), default=None)
            if clash is not None:
                raise AnnotationError(
                    f"{reader.source.path}: new {id_field} {clash!r} equals an input {id_field}"
                )
        manifest = build_manifest(
            name=name,
            version=version,
            config={"radius": radius, "gt_policy": gt_policy, "deletions": deletions,
                    "consecutive": bool(consecutive), "id_field": id_field,
                    "id_scheme": id_scheme(deletions)},
            annotations=splits,
            connectivity=[scans[s][0] for s in sorted(scans)],
            radius_per_scan={s: scans[s][2] for s in sorted(scans)} if radius != "none" else None,
            splits=results,
            files=files,
            asymmetric_pairs={s: scans[s][1] for s in sorted(scans) if scans[s][1]},
        )
        (tmp / "manifest.json").write_bytes(dumps_meta(manifest))
    return BuildResult(target, manifest, results, manifest["warnings"]["asymmetric_pairs"])


def _read_all(annotations: Sequence[AnnotationFile], id_field: str) -> list[AnnotationReader]:
    names: dict[str, AnnotationFile] = {}
    splits: dict[str, AnnotationFile] = {}
    opa: dict[str, AnnotationFile] = {}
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
        if table_file(a.path.name) in opa:
            raise InputError(
                f"{a.path}: its deletable-edge table would overwrite that of "
                f"{opa[table_file(a.path.name)].path}; rename one of them"
            )
        if a.path.name == "manifest.json":
            raise InputError(f"{a.path}: an input may not be called manifest.json")
        names[a.path.name] = splits[a.split] = opa[table_file(a.path.name)] = a
        if not a.path.exists():
            raise InputError(f"{a.path}: annotation file not found")
        with open_regular(a.path):  # a folder or a named pipe is refused, without waiting
            pass
    return [AnnotationReader(a, id_field) for a in annotations]
