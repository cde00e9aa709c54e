"""Streams a build's output files: each split file (a JSON array or JSON Lines, gzipped or
not) and its deletable-edge table, hashed and counted as they are written, for the manifest."""

from __future__ import annotations

import gzip
import hashlib
from pathlib import Path
from typing import BinaryIO

from pp_r2r.build.results import SplitResult
from pp_r2r.build.worker import Chunk
from pp_r2r.io.dataset import table_file
from pp_r2r.io.jsonio import is_gzip, is_jsonl

__all__ = ["SplitWriter"]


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


class SplitWriter:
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

    def add(self, chunk: Chunk) -> None:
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

    def __enter__(self) -> SplitWriter:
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
