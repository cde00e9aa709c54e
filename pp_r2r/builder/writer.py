"""Streams a build's output files: each split file (a JSON array or JSON Lines, gzipped or
not) and its deletable-edge table, hashed and counted as they are written, for the manifest."""

from __future__ import annotations

import gzip
import hashlib
import io
from pathlib import Path
from typing import BinaryIO

from pp_r2r.builder.results import SplitResult
from pp_r2r.builder.worker import Chunk
from pp_r2r.io.dataset import table_file
from pp_r2r.io.jsonio import is_gzip, is_jsonl

__all__ = ["SplitWriter"]

WRITE_BUFFER = 1 << 20


class _HashingFile(io.RawIOBase):
    """A file opened for writing, unbuffered, that counts and hashes what is written to it."""

    def __init__(self, path: Path):
        self._f = open(path, "wb", buffering=0)
        self.sha = hashlib.sha256()
        self.size = 0

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        n = self._f.write(data)
        self.sha.update(data if n == len(data) else memoryview(data)[:n])
        self.size += n
        return n

    def close(self) -> None:
        self._f.close()
        super().close()


def _hashing_writer(path: Path) -> io.BufferedWriter:
    """A buffered file whose ``raw`` is a :class:`_HashingFile`: a chunk's many small buffers
    (one or two per entry) are gathered into large writes, each hashed once."""
    return io.BufferedWriter(_HashingFile(path), buffer_size=WRITE_BUFFER)


class SplitWriter:
    """Streams one split file (JSON array or JSON Lines, maybe gzipped) and its OPA table."""

    def __init__(self, directory: Path, result: SplitResult):
        self.result = result
        self.jsonl = is_jsonl(result.file)
        self._file = _hashing_writer(directory / result.file)
        self._out = (
            gzip.GzipFile(filename="", mode="wb", fileobj=self._file, mtime=0)
            if is_gzip(result.file) else self._file
        )
        self._opa = _hashing_writer(directory / table_file(result.file))
        if not self.jsonl:
            self._out.write(b"[")
        self._opa.write(b"[")
        self._any_episode = self._any_path = False

    def add(self, chunk: Chunk) -> None:
        """Write a chunk's episodes and deletable-edge records (lists of buffers)."""
        if chunk.num_episodes:
            if not self.jsonl and self._any_episode:
                self._out.write(b",")
            self._out.writelines(chunk.episodes)
            self._any_episode = True
        if chunk.opa:
            if self._any_path:
                self._opa.write(b",")
            self._opa.writelines(chunk.opa)
            self._any_path = True

    def __enter__(self) -> SplitWriter:
        return self

    def __exit__(self, *exc) -> None:
        self._file.raw.close()  # not flushed: after an error the files are thrown away
        self._opa.raw.close()

    def finish(self) -> dict[str, tuple[int, str]]:
        """Close both files; ``{file: (num_bytes, sha256)}``."""
        if not self.jsonl:
            self._out.write(b"]\n")
        if self._out is not self._file:
            self._out.close()
        self._file.close()
        self._opa.write(b"]\n")
        self._opa.close()
        out, opa = self._file.raw, self._opa.raw
        return {
            self.result.file: (out.size, out.sha.hexdigest()),
            table_file(self.result.file): (opa.size, opa.sha.hexdigest()),
        }
