"""The per-entry work of a build: perturb the entries of one chunk, serialise their episodes
and deletable-edge records, count what was made and skipped.

A :class:`Worker` runs in the building process or in each worker process of the pool
(:mod:`pp_r2r.builder.pool`); it keeps one :class:`~pp_r2r.core.perturb.Perturber` per scan and a
memo of what each distinct path gave, so a chunk's output depends only on its entries.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Iterable

import orjson

from pp_r2r.core.entry import ADDED_FIELDS, episode_entry, instruction_count
from pp_r2r.core.graph import walk_problem
from pp_r2r.core.ndh import NDH_ADDED, path_field_of
from pp_r2r.core.ids import ID_STRIDE, ID_STRIDE_MULTI, MAX_ORIGINAL_ID, set_rank
from pp_r2r.core.perturb import Perturber
from pp_r2r.core.radius import scan_radius
from pp_r2r.core.records import PathOutcome
from pp_r2r.errors import AnnotationError
from pp_r2r.io.annotations import check_entry, describe_entry, parse_lines
from pp_r2r.io.connectivity import ConnectivityStore

__all__ = ["Config", "Chunk", "Worker", "SKIP_SINGLE", "SKIP_NONE_DELETABLE", "SKIP_NO_SET"]

SKIP_SINGLE = "single_viewpoint"
SKIP_NONE_DELETABLE = "no_deletable_step"
SKIP_NO_SET = "no_deletion_set"
"""``--deletions K``: the path has deletable steps, but no set of ``K`` of them qualifies."""

MEMO_PATHS = 250_000
"""Distinct paths whose results a worker keeps: RxR's guides share a path between lines, and
augmentation sets repeat paths."""
STEPS_KEPT = 1_000_000
"""Step outcomes a worker keeps over all its scans (about 300 MB), shared by the paths that
cross an edge with the same rejoin candidates; all are forgotten past it."""


@dataclass(frozen=True)
class Config:
    """The options of a build that the per-entry work needs."""

    connectivity: str
    radius: str | float
    id_field: str
    gt_policy: str = "rejoin"
    deletions: int = 1
    consecutive: bool = False
    path_field: str = "path"
    """The path that is cut: ``path``, or for NDH one of :data:`pp_r2r.core.ndh.PATH_FIELDS`."""


@dataclass
class Chunk:
    """What a chunk of entries, or a worker's part of one, gives: bytes and counts, in input
    order."""

    episodes: list = field(default_factory=list)
    """The chunk's bytes of the split file, as buffers to write in order (see
    :func:`join_episodes`)."""
    num_episodes: int = 0
    opa: list = field(default_factory=list)
    """The chunk's bytes of the deletable-edge table, as buffers to write in order: its records,
    with commas between them."""
    pieces: list = field(default_factory=list)
    """Per entry: its episodes' bytes (see :func:`join_episodes`), before they are joined."""
    records: list = field(default_factory=list)
    """Per entry: the bytes of its deletable-edge record, before they are joined."""
    num_perturbable_paths: int = 0
    num_instructions: int = 0
    paths_skipped: Counter = field(default_factory=Counter)
    steps_rejected: Counter = field(default_factory=Counter)
    sets_rejected: Counter = field(default_factory=Counter)
    """``--deletions K``: candidate sets of deletable steps the joint rule rejected, by reason."""
    scans: dict = field(default_factory=dict)
    """``scan -> (ScanFile, asymmetric pair count, r)`` for every scan the worker has read."""
    string_ids: list = field(default_factory=list)
    start: int = 0
    ids: list = field(default_factory=list)
    """``(id, key)`` of each entry, for :meth:`AnnotationReader.register`."""
    spill: tuple | None = None
    """``(file, piece lengths, record lengths)`` while a worker's bytes wait in a file."""

    def add(self, other: Chunk) -> None:
        """Count ``other``'s episodes, paths and rejections in (not its bytes)."""
        self.num_episodes += other.num_episodes
        self.num_perturbable_paths += other.num_perturbable_paths
        self.num_instructions += other.num_instructions
        self.paths_skipped.update(other.paths_skipped)
        self.steps_rejected.update(other.steps_rejected)
        self.sets_rejected.update(other.sets_rejected)
        self.scans.update(other.scans)
        self.string_ids.extend(other.string_ids)


def join_episodes(pieces: list, jsonl: bool) -> list:
    """A chunk's bytes of the split file from its entries' pieces, as buffers to write in
    order: for JSON Lines each episode ends with a newline, so the pieces follow each other; in
    a JSON array the episodes are joined by commas, within a piece and between the pieces that
    hold any.

    The pieces are not copied into one ``bytes`` (a chunk's are about 15 MB): the writer's
    buffer takes them as they are.

    >>> join_episodes([b'{"a":1}', b"", b'{"b":2},{"c":3}'], jsonl=False)
    [b'{"a":1}', b',', b'{"b":2},{"c":3}']
    >>> join_episodes([b"1 ", b"", b"2 3 "], jsonl=True)
    [b'1 ', b'2 3 ']
    """
    return separated(pieces, b"" if jsonl else b",")


def separated(buffers: list, sep: bytes) -> list:
    """The non-empty ``buffers`` with ``sep`` between each two of them.

    >>> separated([b"a", b"", b"b", b"c"], b",")
    [b'a', b',', b'b', b',', b'c']
    """
    out = []
    for b in buffers:
        if b:
            if out and sep:
                out.append(sep)
            out.append(b)
    return out


def check_chunk(file: str, start: int, entries: list, id_field: str,
                path_field: str = "path") -> list[tuple]:
    """:func:`~pp_r2r.io.annotations.check_entry` of each entry of a chunk whose first entry is
    entry ``start`` of ``file``: their ``(id, key)``."""
    return [check_entry(file, i, e, id_field, path_field) for i, e in enumerate(entries, start)]


class Worker:
    """Per-process state: graphs, one :class:`Perturber` per scan, results per shared path."""

    def __init__(self, config: Config):
        self.config = config
        self.store = ConnectivityStore(config.connectivity)
        self.perturbers: dict[str, Perturber] = {}
        self.radius: dict[str, float | None] = {}
        self.memo: dict[tuple, PathOutcome] = {}
        self.index = -1
        """The index of the entry :meth:`perturb` is at (the one that is wrong, after an
        error)."""

    def perturber(self, scan: str) -> Perturber:
        p = self.perturbers.get(scan)
        if p is None:
            sg = self.store.scan(scan)
            self.radius[scan] = scan_radius(sg, self.config.radius)
            p = self.perturbers[scan] = Perturber.from_scan(
                sg, self.radius[scan], policy=self.config.gt_policy
            )
        return p

    def outcome(self, scan: str, path: list[str], where: Callable[[], str],
                field: str = "path") -> PathOutcome:
        """:meth:`Perturber.outcome` of ``path``, once per path (a per-worker memo).

        A path that is not a walk of the scan, or whose episodes the id scheme cannot number,
        is an error naming the field.
        """
        key = (scan, tuple(path))
        hit = self.memo.get(key)
        if hit is not None:
            return hit
        perturber, k = self.perturber(scan), self.config.deletions
        if k == 1 and len(path) - 1 >= ID_STRIDE:
            raise AnnotationError(f"{where()}: field '{field}' has more than {ID_STRIDE} steps")
        try:
            hit = perturber.outcome(path, k, self.config.consecutive)
        except Exception:
            problem = walk_problem(perturber, path, scan, self.store.scan(scan).excluded)
            if problem is not None:
                raise AnnotationError(f"{where()}: field '{field}[{problem[0]}]': {problem[1]}")
            raise
        for steps, _, result in hit.sets if k > 1 else ():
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

    def run(self, file: str, start: int, chunk: bytes | list, jsonl: bool) -> Chunk:
        """Perturb one chunk in this process: JSON Lines bytes or a list of entries (see
        ``raw_chunks``)."""
        entries = parse_lines(file, start, chunk) if isinstance(chunk, bytes) else chunk
        ids = check_chunk(file, start, entries, self.config.id_field, self.config.path_field)
        out = self.perturb(file, range(start, start + len(entries)), entries, jsonl)
        out.start, out.ids = start, ids
        out.episodes, out.opa = join_episodes(out.pieces, jsonl), separated(out.records, b",")
        out.pieces, out.records = [], []
        return out

    def perturb(self, file: str, indices: Iterable[int], entries: list, jsonl: bool) -> Chunk:
        """The episodes and the deletable-edge record of each of ``entries`` (checked by
        :func:`check_chunk`; ``indices`` their places in ``file``), as bytes per entry, and
        their counts."""
        out = Chunk()
        id_field = self.config.id_field
        for index, entry in zip(indices, entries):
            self.index = index

            def where(index=index, entry=entry) -> str:  # only called for an error
                return describe_entry(file, index, entry, id_field)

            check_ids(entry, id_field, where)
            field = path_field_of(entry, self.config.path_field)
            outcome = self.outcome(entry["scan"], entry[field], where, field)
            out.records.append(self._entry(out, entry, outcome, jsonl, field))
        out.scans = {
            f.scan: (f, len(self.store.scan(f.scan).asymmetric_pairs), self.radius[f.scan])
            for f in self.store.files
        }
        if sum(p.cached_steps for p in self.perturbers.values()) > STEPS_KEPT:
            for p in self.perturbers.values():
                p.forget()
        return out

    def _entry(self, out: Chunk, entry: dict, outcome: PathOutcome, jsonl: bool,
               field: str = "path") -> bytes:
        """Serialise the episodes of ``entry`` (one per qualifying set of deleted steps, for
        every ``K``) into a piece of ``out`` and count them; the bytes of its deletable-edge
        record."""
        config = self.config
        single, path, id_field = config.deletions == 1, entry[field], config.id_field
        episodes: list[bytes] = []
        step_ids = [None] * len(outcome.steps)  # the new id of each deleted step (K = 1)
        records, made, r = [], 0, self.radius[entry["scan"]]
        for steps, reason, perturbation in outcome.sets:
            nid = None
            if perturbation is None:
                out.sets_rejected[reason] += 1
            else:
                t = steps[0] if single else steps
                episode = episode_entry(entry, id_field, t, perturbation, outcome.length, r,
                                        config.gt_policy, field)
                episodes.append(orjson.dumps(episode))
                nid = episode[id_field]
                if isinstance(nid, str):
                    out.string_ids.append(nid)
                made += 1
                if single:
                    step_ids[t] = nid
            if not single:
                records.append({"steps": list(steps), "reason": reason, "new_path_id": nid})
        table = []
        for t, (reason, perturbation) in enumerate(outcome.steps):
            if perturbation is None:
                out.steps_rejected[reason] += 1
            table.append({"step": t, "edge": (path[t], path[t + 1]),  # an array, as a list
                          "deletable": perturbation is not None, "reason": reason,
                          "new_path_id": step_ids[t]})
        record = {"path_id": entry[id_field], "scan": entry["scan"], "path": path,
                  "steps": table}
        if not single:
            record["sets"] = records
        if len(path) == 1:
            out.paths_skipped[SKIP_SINGLE] += 1
        elif made:
            out.num_perturbable_paths += 1
        elif any(p is not None for _, p in outcome.steps):
            out.paths_skipped[SKIP_NO_SET] += 1
        else:
            out.paths_skipped[SKIP_NONE_DELETABLE] += 1
        out.num_episodes += made
        if made:
            out.num_instructions += made * instruction_count(entry)
        if not episodes:
            out.pieces.append(b"")
        else:
            if jsonl:
                episodes.append(b"")  # each line ends with a newline
            out.pieces.append(b"\n".join(episodes) if jsonl else b",".join(episodes))
        return orjson.dumps(record)


def check_ids(entry: dict, id_field: str, where: Callable[[], str]) -> None:
    """An entry's ids must fit the id scheme, and it must hold none of the fields a build adds."""
    for name in (id_field, "path_id") if id_field != "path_id" else (id_field,):
        value = entry.get(name)
        if isinstance(value, int) and not 0 <= value < MAX_ORIGINAL_ID:
            raise AnnotationError(
                f"{where()}: field '{name}' must lie in [0, {MAX_ORIGINAL_ID}) for the id scheme"
            )
    ndh = NDH_ADDED if "path" not in entry else ()
    if (not entry.keys().isdisjoint(ADDED_FIELDS) or f"original_{id_field}" in entry
            or not entry.keys().isdisjoint(ndh)):
        added = ADDED_FIELDS + ((f"original_{id_field}",) if id_field != "path_id" else ()) + ndh
        clash = [f for f in added if f in entry]
        raise AnnotationError(
            f"{where()}: field '{clash[0]}' is one the build adds - is this already PP-R2R?"
        )
