"""The per-entry work of a build: perturb the entries of one chunk, serialise their episodes
and deletable-edge records, count what was made and skipped.

A :class:`Worker` runs in the building process or in each worker process of the pool
(:mod:`pp_r2r.build.pool`); it keeps one :class:`~pp_r2r.core.perturb.Perturber` per scan and a
memo of what each distinct path gave, so a chunk's output depends only on its entries.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Callable

import orjson

from pp_r2r.core.entry import ADDED_FIELDS, episode_entry
from pp_r2r.core.graph import walk_problem
from pp_r2r.core.ids import ID_STRIDE, ID_STRIDE_MULTI, MAX_ORIGINAL_ID, set_rank
from pp_r2r.core.perturb import PathOutcome, Perturber, scan_radius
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


@dataclass(frozen=True)
class Config:
    """The options of a build that the per-entry work needs."""

    connectivity: str
    radius: str | float
    id_field: str
    gt_policy: str = "rejoin"
    deletions: int = 1
    consecutive: bool = False


@dataclass
class Chunk:
    """What one chunk of entries gives: output bytes and counts, in input order."""

    episodes: bytes = b""
    num_episodes: int = 0
    opa: bytes = b""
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
    spill: tuple[str, int] | None = None
    """``(file, length of the episodes)`` while a worker's bytes wait in a file."""


class Worker:
    """Per-process state: graphs, one :class:`Perturber` per scan, results per shared path."""

    def __init__(self, config: Config):
        self.config = config
        self.store = ConnectivityStore(config.connectivity)
        self.perturbers: dict[str, Perturber] = {}
        self.radius: dict[str, float | None] = {}
        self.memo: dict[tuple, PathOutcome] = {}

    def perturber(self, scan: str) -> Perturber:
        p = self.perturbers.get(scan)
        if p is None:
            sg = self.store.scan(scan)
            self.radius[scan] = scan_radius(sg, self.config.radius)
            p = self.perturbers[scan] = Perturber.from_scan(
                sg, self.radius[scan], policy=self.config.gt_policy
            )
        return p

    def outcome(self, scan: str, path: list[str], where: Callable[[], str]) -> PathOutcome:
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
            raise AnnotationError(f"{where()}: field 'path' has more than {ID_STRIDE} steps")
        try:
            hit = perturber.outcome(path, k, self.config.consecutive)
        except Exception:
            problem = walk_problem(perturber, path, scan, self.store.scan(scan).excluded)
            if problem is not None:
                raise AnnotationError(f"{where()}: field 'path[{problem[0]}]': {problem[1]}")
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
        """Perturb one chunk: JSON Lines bytes or a list of entries (see ``raw_chunks``)."""
        out = Chunk(start=start)
        id_field = self.config.id_field
        entries = parse_lines(file, start, chunk) if isinstance(chunk, bytes) else chunk
        out.ids = [check_entry(file, i, e, id_field) for i, e in enumerate(entries, start)]
        episodes: list[bytes] = []
        opa: list[bytes] = []
        for offset, entry in enumerate(entries):
            def where(index=start + offset, entry=entry) -> str:  # only built for an error
                return describe_entry(file, index, entry, id_field)

            check_ids(entry, id_field, where)
            outcome = self.outcome(entry["scan"], entry["path"], where)
            opa.append(self._entry(out, episodes, entry, outcome))
        return self._finish(out, episodes, opa, jsonl)

    def _entry(self, out: Chunk, episodes: list[bytes], entry: dict,
               outcome: PathOutcome) -> bytes:
        """Serialise the episodes of ``entry`` (one per qualifying set of deleted steps, for
        every ``K``) and count them; the bytes of its deletable-edge record."""
        single, path = self.config.deletions == 1, entry["path"]
        step_ids = [None] * len(outcome.steps)  # the new id of each deleted step (K = 1)
        records, made = [], 0
        for steps, reason, perturbation in outcome.sets:
            nid = None
            if perturbation is None:
                out.sets_rejected[reason] += 1
            else:
                t = steps[0] if single else steps
                nid = self._emit(out, episodes, entry, t, perturbation, outcome.length)
                made += 1
                if single:
                    step_ids[t] = nid
            if not single:
                records.append({"steps": list(steps), "reason": reason, "new_path_id": nid})
        table = []
        for t, (reason, perturbation) in enumerate(outcome.steps):
            if perturbation is None:
                out.steps_rejected[reason] += 1
            table.append({"step": t, "edge": [path[t], path[t + 1]],
                          "deletable": perturbation is not None, "reason": reason,
                          "new_path_id": step_ids[t]})
        record = {"path_id": entry[self.config.id_field], "scan": entry["scan"], "path": path,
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
        return orjson.dumps(record)

    def _emit(self, out: Chunk, episodes: list[bytes], entry: dict, t, perturbation,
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

    def _finish(self, out: Chunk, episodes: list[bytes], opa: list[bytes], jsonl: bool) -> Chunk:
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


def check_ids(entry: dict, id_field: str, where: Callable[[], str]) -> None:
    """An entry's ids must fit the id scheme, and it must hold none of the fields a build adds."""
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
