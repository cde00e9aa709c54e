"""Where a build writes: its output directory, assembled under a temporary name, and the split
files streamed into it.

* :func:`output_directory`: ``OUT/NAME/VERSION`` made under ``.VERSION.pidPID.XXXX.incomplete``
  beside it and renamed into place when the build succeeds, removed when it fails. The writer's
  process id in the name lets the next build in the same folder remove what a killed build left
  (:func:`sweep_dead`); an OS error while writing (no space left, a file-size limit, no
  permission, a read-only file system) is one :class:`~pp_r2r.errors.OutputError` naming the
  path.
* :class:`SplitWriter`: each split file (a JSON array or JSON Lines, gzipped or not) and its
  deletable-edge table, hashed and counted as they are written, for the manifest.
"""

from __future__ import annotations

import contextlib
import errno
import gzip
import hashlib
import io
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from pp_r2r.errors import OutputError
from pp_r2r.io.files import remove_dead_leftovers, writer_tag

from pp_r2r.builder.results import SplitResult
from pp_r2r.builder.worker import Chunk
from pp_r2r.io.dataset import table_file
from pp_r2r.io.jsonio import is_gzip, is_jsonl

__all__ = ["SplitWriter", "output_directory", "sweep_dead", "WRITE_ERRORS"]

WRITE_BUFFER = 1 << 20


class _HashingFile(io.RawIOBase):
    """A file opened for writing, unbuffered, that counts and hashes what is written to it."""

    def __init__(self, path: Path):
        self.path = path
        self._f = open(path, "wb", buffering=0)
        self.sha = hashlib.sha256()
        self.size = 0

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        try:
            n = self._f.write(data)
        except OSError as err:  # a write's error names no file: this one names it
            raise OSError(err.errno, err.strerror, str(self.path)) from None
        self.sha.update(data if n == len(data) else memoryview(data)[:n])
        self.size += n
        return n

    def close(self) -> None:
        try:
            self._f.close()
        except OSError as err:
            raise OSError(err.errno, err.strerror, str(self.path)) from None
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


WRITE_ERRORS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EACCES, errno.EROFS, errno.EDQUOT,
                          errno.EPERM, errno.EIO})
"""The errors of writing (and of making folders) that stop a build with one line naming the
path, rather than a traceback: no space left, a file-size limit (``ulimit -f``), no permission,
a read-only file system, a disk quota, an I/O error."""


def sweep_dead(final: Path) -> list[str]:
    """Remove what builds that are no longer running left beside ``final``: their
    ``.NAME.pidPID.XXXX.incomplete`` folders (and ``--force``'s ``.NAME.pidPID.XXXX.old``
    copies of a dataset being replaced); the paths removed. Those of a running build are
    kept."""
    return [p for suffix in (".incomplete", ".old")
            for p in remove_dead_leftovers(final.parent, suffix)]


def _shown(path: str | None, tmp: Path, final: Path) -> Path:
    """Where ``path`` (inside the temporary folder) will be in the dataset, as errors show it."""
    if path is None:
        return final
    p = Path(os.fsdecode(path))
    try:
        return final / p.relative_to(tmp)
    except ValueError:
        return p


def _write_error(err: OSError, tmp: Path, final: Path) -> OutputError:
    return OutputError(f"cannot write {_shown(err.filename, tmp, final)}: "
                       f"{err.strerror or err} - the build stopped and left nothing behind")


@contextlib.contextmanager
def output_directory(final: Path, *, force: bool = False) -> Iterator[Path]:
    """Yield a fresh temporary sibling of ``final``; rename it to ``final`` on success.

    Nothing is ever left half-written at ``final``: the work happens in
    ``.{name}.pid{pid}.XXXX.incomplete`` beside it, removed on error, and a killed build's folder
    is removed by the next build of ``final`` (:func:`sweep_dead`). On error the parent folders
    made for ``final`` are removed too. With ``force``, an existing ``final`` is replaced
    (moved aside, then deleted once the new one is in place); without it, an existing ``final``
    is an error. An OS error of :data:`WRITE_ERRORS` while the block writes is an
    :class:`~pp_r2r.errors.OutputError` naming the path.
    """
    final = Path(final)
    if final.exists() and not force:
        raise OutputError(f"{final} already exists - pass --force to replace it")
    created = [p for p in [final.parent, *final.parent.parents] if not p.exists()]
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        sweep_dead(final)
        tmp = Path(tempfile.mkdtemp(prefix=f".{final.name}.{writer_tag()}.", suffix=".incomplete",
                                    dir=final.parent))
    except OSError as err:
        _remove_made(created)
        raise OutputError(f"cannot create {final}: {err.strerror or err}") from None
    try:
        yield tmp
        _into_place(tmp, final, force)
    except BaseException as err:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_made(created)
        if isinstance(err, OSError) and _is_ours(err, tmp):
            raise _write_error(err, tmp, final) from None
        raise


def _is_ours(err: OSError, tmp: Path) -> bool:
    """Whether ``err`` is an error of writing the build's output: one of :data:`WRITE_ERRORS`
    (the inputs' own read errors are reported by their readers before this), or any error on a
    path inside ``tmp``."""
    if err.errno in WRITE_ERRORS or err.filename is None:
        return err.errno in WRITE_ERRORS
    p = Path(os.fsdecode(err.filename))
    return p == tmp or tmp in p.parents


def _into_place(tmp: Path, final: Path, force: bool) -> None:
    os.chmod(tmp, 0o755)
    if final.exists():
        if not force:
            raise OutputError(f"{final} appeared during the build - pass --force to replace it")
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.{writer_tag()}.", suffix=".old",
                                    dir=final.parent))
        old.rmdir()
        os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, final)


def _remove_made(created: list[Path]) -> None:
    for parent in created:  # the folders made for this output, innermost first
        with contextlib.suppress(OSError):
            parent.rmdir()
