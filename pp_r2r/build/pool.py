"""Chunks of entries, perturbed in this process or by a pool of worker processes, handed back
in input order.

Each chunk's output depends only on its entries, so the bytes are the same for every number of
workers. A worker leaves a chunk's output bytes in a file and returns only the counts (see
:func:`chunk_results`).
"""

from __future__ import annotations

import contextlib
import gc
import multiprocessing
import os
import shutil
from collections import deque
from pathlib import Path
from typing import Iterator

import orjson

from pp_r2r.build.worker import Chunk, Config, Worker
from pp_r2r.io.annotations import AnnotationReader
from pp_r2r.io.jsonio import is_jsonl

__all__ = ["CHUNK", "no_gc", "chunk_results", "unspill"]

CHUNK = 4000
"""Entries per unit of work."""

_WORKER: Worker | None = None


def _init_worker(config: Config) -> None:
    global _WORKER
    gc.disable()  # see no_gc: a worker process only runs chunks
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


def _run_chunk(args) -> Chunk:
    file, start, data, jsonl, lines, spill = args
    chunk = _WORKER.run(file, start, data if lines else orjson.loads(data), jsonl)
    with open(spill, "wb") as f:  # the bytes go through a file, not the result pipe
        f.write(chunk.episodes)
        f.write(chunk.opa)
    chunk.spill = (spill, len(chunk.episodes))
    chunk.episodes = chunk.opa = b""
    return chunk


def unspill(chunk: Chunk) -> Chunk:
    """The chunk with the bytes its worker left in a file (see :func:`chunk_results`), which is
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


def chunk_results(config: Config, splits: list[AnnotationReader], workers: int,
            spill: Path) -> Iterator[tuple[int, Chunk]]:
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
        worker = Worker(config)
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
                    yield s0, unspill(pending.get())
            while window:
                s0, pending = window.popleft()
                yield s0, unspill(pending.get())
    finally:
        shutil.rmtree(spill, ignore_errors=True)
