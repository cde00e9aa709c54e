"""Chunks of entries, perturbed in this process or by worker processes, handed back in input
order.

With ``workers > 1`` every scan belongs to one worker process (:class:`_Router`), which alone
reads its connectivity file and keeps its searches and per-path memo; each chunk is cut into one
part per worker, and the parts' bytes are put back in input order. An entry's output depends
only on the entry, so the bytes are the same for every number of workers. A worker leaves a
part's bytes in a file and returns only their lengths and the counts (see :func:`chunk_results`).
"""

from __future__ import annotations

import contextlib
import gc
import mmap
import os
import re
import shutil
import signal
from collections import deque
from pathlib import Path
from typing import Callable, Iterator

import orjson

from pp_r2r.builder.worker import Chunk, Config, Worker, join_episodes, separated
from pp_r2r.errors import PPR2RError
from pp_r2r.io.annotations import AnnotationReader, check_entry, parse_lines
from pp_r2r.io.connectivity import connectivity_path
from pp_r2r.io.jsonio import is_jsonl

__all__ = ["CHUNK", "AUTO_MIN_BYTES", "auto_workers", "no_gc", "chunk_results", "unspill"]

CHUNK = 4000
"""Entries per unit of work."""
AUTO_MIN_BYTES = 1 << 20
"""``workers="auto"`` uses several processes only for annotation files at least this large."""
AUTO_MAX_WORKERS = 8
"""... and at most this many: beyond it the main process, which writes and hashes every byte,
is the bottleneck."""


def auto_workers(paths: list[Path]) -> int:
    """The number of worker processes for ``workers="auto"``: one per core this process may
    run on (at most :data:`AUTO_MAX_WORKERS`) when the annotation files ``paths`` hold at least
    :data:`AUTO_MIN_BYTES` together, else 1 (starting processes would cost more than they
    save).

    >>> auto_workers([])
    1
    """
    size = sum(p.stat().st_size for p in paths if p.is_file())
    if size < AUTO_MIN_BYTES:
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(cores or 1, AUTO_MAX_WORKERS))

SPILL_BUFFER = 1 << 20
"""The buffer through which a worker writes a part's bytes to its file."""
_POPULATE = getattr(mmap, "MAP_POPULATE", 0)
"""Map a part's file with its pages at once (Linux), not one page fault at a time."""

_WORKER: Worker | None = None


def _init_worker(config: Config) -> None:
    global _WORKER
    gc.disable()  # see no_gc: a worker process only runs chunks
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to report
    _WORKER = Worker(config)


@contextlib.contextmanager
def no_gc() -> Iterator[None]:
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


def _run_part(args) -> Chunk | tuple[tuple[int, int], PPR2RError]:
    """A worker's part of a chunk, its bytes left in the file ``spill``; or ``((stage, index),
    error)`` for its first wrong entry: ``stage`` 0 for JSON that does not parse, 1 for an
    entry's structure, 2 for its perturbation. Each stage covers the whole part before the next,
    as for a chunk in one process, so the chunk's error is the parts' smallest."""
    file, indices, data, lines, jsonl, spill = args
    stage, ids = 0, []
    try:
        entries = parse_lines(file, 0, data, indices) if lines else orjson.loads(data)
        stage = 1
        for i, e in zip(indices, entries):
            ids.append(check_entry(file, i, e, _WORKER.config.id_field,
                                   _WORKER.config.path_field))
        stage = 2
        part = _WORKER.perturb(file, indices, entries, jsonl)
    except PPR2RError as err:
        if stage == 0:  # parse_lines stopped at the part's first line that does not parse
            at = next(i for i, line in zip(indices, data.splitlines()) if not _parses(line))
        else:
            at = _WORKER.index if stage == 2 else indices[len(ids)]
        return (stage, at), err
    part.ids = ids
    with open(spill, "wb", buffering=SPILL_BUFFER) as f:  # a file, not the result pipe
        f.writelines(part.pieces)
        f.writelines(part.records)
    part.spill = (spill, [len(p) for p in part.pieces], [len(r) for r in part.records])
    part.pieces, part.records = [], []
    return part


def _parses(line: bytes) -> bool:
    try:
        orjson.loads(line)
    except orjson.JSONDecodeError:
        return False
    return True


def unspill(part: Chunk) -> Chunk:
    """The part with the bytes its worker left in a file (see :func:`chunk_results`), which is
    deleted: its pieces and records, as views of the file, mapped into memory where the system
    can delete a mapped file (read, elsewhere)."""
    path, pieces, records = part.spill
    with open(path, "rb") as f:
        if os.name == "posix" and os.fstat(f.fileno()).st_size:
            # the file's pages as they are, not copied into a new buffer (a part's are ~8 MB)
            data = memoryview(mmap.mmap(f.fileno(), 0, mmap.MAP_SHARED | _POPULATE,
                                        mmap.PROT_READ))
        else:
            data = memoryview(f.read())
    os.unlink(path)
    at = 0
    for lengths, out in ((pieces, part.pieces), (records, part.records)):
        for n in lengths:
            out.append(data[at:at + n])
            at += n
    part.spill = None
    return part


class _Router:
    """Which worker perturbs the entries of each scan.

    A scan is given, when first seen, to the worker with the least work so far. Its work is
    counted in viewpoints of the entries' paths for a JSON array (parsed here anyway) and in
    entries for JSON Lines (routed unparsed), plus, once, the reading of its connectivity file:
    ``file_size(scan) // unit``, where ``unit`` is the bytes of connectivity file that take as
    long to parse as one unit of work (the parse of the larger scans is a large share of a
    worker's time on the real R2R splits); the scans of a chunk in
    decreasing order of their work in it, ties in order of appearance. Deterministic for the
    input and the connectivity files.
    """

    def __init__(self, workers: int, file_size: Callable[[str], int] = lambda scan: 0):
        self.owner: dict[str, int] = {}
        self.load = [0] * workers
        self.file_size = file_size

    def route(self, entries: list[tuple], unit: int = 0) -> list[int]:
        """The worker of each entry, given as ``(scan, work)`` (any scan value: an entry
        without a string scan is wrong, and its worker says so)."""
        new: dict = {}
        for scan, work in entries:
            if scan not in self.owner:
                if scan not in new:
                    new[scan] = self.file_size(scan) // unit if unit and scan else 0
                new[scan] += work
        for scan in sorted(new, key=lambda s: -new[s]):
            self.owner[scan] = w = self.load.index(min(self.load))
            self.load[w] += new[scan]
        owners = [self.owner[scan] for scan, _ in entries]
        for (scan, work), w in zip(entries, owners):
            if scan not in new:
                self.load[w] += work
        return owners


def _chunks(splits: list[AnnotationReader]) -> Iterator[tuple[int, str, int, list, bool]]:
    for s, reader in enumerate(splits):
        file, jsonl = str(reader.source.path), is_jsonl(reader.source.path)
        for start, chunk in reader.raw_chunks(CHUNK):
            yield s, file, start, chunk, jsonl


def chunk_results(config: Config, splits: list[AnnotationReader], workers: int,
                  spill: Path) -> Iterator[tuple[int, Chunk]]:
    """``(split index, chunk)`` in input order, computed here or by ``workers`` processes.

    A worker leaves a part's output bytes (about 15 MB of JSON for 4000 entries) in a file of the
    folder ``spill`` (made here, inside the dataset's temporary folder, and removed at the end)
    and returns only their lengths and the counts: the bytes are copied twice, where returned
    through a pool's result pipe they were pickled, pushed through its 64 KB buffer, read and
    unpickled (BENCHMARKS.md: about a fifth of the CPU time of a large build). Each file is
    deleted as soon as it is read, so the folder holds at most the parts in flight.
    """
    jobs = _chunks(splits)
    if workers <= 1:
        worker = Worker(config)
        for s, file, start, entries, jsonl in jobs:
            yield s, worker.run(file, start, entries, jsonl)
        return
    import multiprocessing  # only here: a build in one process starts without it

    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    ctx = multiprocessing.get_context(method)
    spill.mkdir()
    try:
        with contextlib.ExitStack() as stack:
            # one single-process pool per worker, so that a scan's entries reach its worker
            pools = [stack.enter_context(ctx.Pool(1, _init_worker, (config,)))
                     for _ in range(workers)]
            yield from _dispatch(jobs, pools, spill, _file_size(config.connectivity))
    finally:
        shutil.rmtree(spill, ignore_errors=True)


def _dispatch(jobs, pools: list, spill: Path,
              file_size: Callable[[str], int]) -> Iterator[tuple[int, Chunk]]:
    """Cut each chunk into parts by scan, hand them to their pools, a bounded window of chunks
    in flight (memory stays flat however large the input); the chunks, put back together in
    order. An error is that of the first wrong entry in input order (reading a file's next
    chunk, here, comes after the chunks before it)."""
    router, window = _Router(len(pools), file_size), deque()
    while True:
        try:
            job = next(jobs, None)
        except PPR2RError:
            while window:  # an earlier chunk's error comes first
                _gather(*window.popleft())
            raise
        if job is None:  # every part is handed out: each worker exits when its last is done,
            for pool in pools:  # its memory freed while this process gathers and writes
                pool.close()
            break
        s, file, start, raw, jsonl = job
        lines = isinstance(raw, bytes)
        items = raw.splitlines() if lines else raw
        owners = router.route([_scan_of(x) for x in items] if lines else
                              [_scan_work(e) for e in items],
                              ENTRY_BYTES if lines else VIEWPOINT_BYTES)
        parts = []
        for w, pool in enumerate(pools):
            ks = [k for k, o in enumerate(owners) if o == w]
            if ks:
                data = b"\n".join([items[k] for k in ks]) if lines else \
                    orjson.dumps([items[k] for k in ks])
                args = (file, [start + k for k in ks], data, lines, jsonl,
                        str(spill / f"{s}-{start}-{w}"))
                parts.append((w, pool.apply_async(_run_part, (args,))))
        window.append((s, start, owners, parts, jsonl))
        if len(window) >= 4 * len(pools):
            yield _gather(*window.popleft())
    while window:
        yield _gather(*window.popleft())


VIEWPOINT_BYTES = 700
"""The bytes of a connectivity file that count as one viewpoint of a path (its step answers,
episodes and record). Reading alone takes about one viewpoint's time per 2,700 bytes, but a
larger file is also a larger graph, whose searches cost more: routed from each scan's measured
cost (one process, the four R2R splits), units of 700 to 4,000 bytes all give the two
workers shares within 4 % of an even split (700: 3 % with ``--radius none``, under 1 % with
``mean``)."""
ENTRY_BYTES = 4000
"""The same for an entry of JSON Lines (R2R's paths have about 6 viewpoints)."""


def _file_size(connectivity: str) -> Callable[[str], int]:
    """The size of a scan's connectivity file, for :class:`_Router` (0 where there is none: its
    worker says what is wrong)."""
    def size(scan: str) -> int:
        try:
            return connectivity_path(connectivity, scan).stat().st_size
        except (OSError, PPR2RError):
            return 0
    return size


def _scan_work(entry) -> tuple[str | None, int]:
    """``(scan, viewpoints)`` of a parsed entry, for routing (``None`` for a wrong one)."""
    if not isinstance(entry, dict):
        return None, 1
    scan, path = entry.get("scan"), entry.get("path")
    return (scan if isinstance(scan, str) else None), (len(path) if isinstance(path, list) else 1)


_SCAN_VALUE = re.compile(rb'\s*:\s*"([^"\\]*)"')
"""What follows a ``"scan"`` key: the colon and a string without escapes (its group 1)."""


def _scan_of(line: bytes) -> tuple[str | None, int]:
    """``(scan, 1)`` for routing a JSON Lines entry without parsing it: the string after its
    first ``"scan":`` key. An unescaped ``"scan":`` can only be a key, so this is the entry's
    scan unless an object nested before it has one too; a wrong guess costs only time (the
    entry's worker reads the scan it needs), never a byte of the output. Matched in place, not
    on copies of the rest of the line.

    >>> _scan_of(b'{"distance": 1.5, "scan" : "17DRP5sb8fy", "path": []}')
    ('17DRP5sb8fy', 1)
    >>> _scan_of(rb'{"scan": "a\\"b"}'), _scan_of(b'{"scan": 3}'), _scan_of(b'{"path": []}')
    ((None, 1), (None, 1), (None, 1))
    """
    k = line.find(b'"scan"')
    if k >= 0:
        m = _SCAN_VALUE.match(line, k + 6)
        if m is not None:
            return m.group(1).decode("utf-8", "replace"), 1
    return None, 1


def _gather(s: int, start: int, owners: list[int], parts: list,
            jsonl: bool) -> tuple[int, Chunk]:
    """``(s, chunk)``: the parts of a chunk, their ids and bytes in input order."""
    done, errors = {}, []
    for w, pending in parts:
        result = pending.get()
        if isinstance(result, tuple):
            errors.append(result)
        else:
            done[w] = unspill(result)
    if errors:
        raise min(errors, key=lambda e: e[0])[1]
    chunk = Chunk(start=start)
    for part in done.values():
        chunk.add(part)
    taken = dict.fromkeys(done, 0)
    pieces, records = [], []
    for w in owners:
        k = taken[w]
        part = done[w]
        pieces.append(part.pieces[k])
        records.append(part.records[k])
        chunk.ids.append(part.ids[k])
        taken[w] = k + 1
    chunk.episodes, chunk.opa = join_episodes(pieces, jsonl), separated(records, b",")
    return s, chunk
