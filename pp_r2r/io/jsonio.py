"""Deterministic JSON bytes, SHA-256, atomic output files and the reading of split files."""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path
from typing import BinaryIO, Iterator

import orjson

from pp_r2r.errors import InputError, OutputError
from pp_r2r.io.files import LIMITS, gunzip_bounded, open_user_file, remove_dead_leftovers, writer_tag

__all__ = [
    "dumps_data",
    "dumps_meta",
    "sha256_bytes",
    "file_sha256",
    "write_atomic",
    "is_jsonl",
    "is_gzip",
    "open_regular",
    "read_stored",
    "decompressed",
    "read_bytes",
    "parse_entries",
    "read_entries",
]


def dumps_data(obj) -> bytes:
    """Compact JSON as R2R ships it, keys in the order given, with a trailing newline."""
    return orjson.dumps(obj) + b"\n"


def dumps_meta(obj) -> bytes:
    """Indented JSON with sorted keys and a trailing newline (manifests, reports).

    >>> dumps_meta({"b": 1, "a": [1, 2]})
    b'{\\n  "a": [\\n    1,\\n    2\\n  ],\\n  "b": 1\\n}\\n'
    """
    return orjson.dumps(obj, option=orjson.OPT_INDENT_2 | orjson.OPT_SORT_KEYS) + b"\n"


def sha256_bytes(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def file_sha256(path: str | os.PathLike, chunk: int = 1 << 20) -> tuple[int, str]:
    """``(num_bytes, hex SHA-256)`` of a regular file (see :func:`open_regular`), read in
    chunks of ``chunk`` bytes."""
    h = hashlib.sha256()
    size = 0
    with open_regular(path) as (f, _):
        while block := f.read(chunk):
            h.update(block)
            size += len(block)
    return size, h.hexdigest()


def write_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in its folder, renamed into place.

    Raises :class:`~pp_r2r.errors.OutputError` if ``path`` is a folder or its folder does not
    exist or cannot be written; ``path`` is then untouched. The temporary name carries this
    process's id, and the temporary files a killed writer left in the folder are removed first.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{path}: is a folder - pass a file name")
    if not path.parent.is_dir():
        raise OutputError(f"cannot write {path}: folder {path.parent} does not exist")
    remove_dead_leftovers(path.parent, ".incomplete")  # what a killed writer left here
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{writer_tag()}.", suffix=".incomplete",
                                   dir=path.parent)
    except OSError as err:
        raise OutputError(f"cannot write {path}: {err}") from err
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise OutputError(f"cannot write {path}: {err}") from err
        raise


def is_jsonl(path: str | os.PathLike) -> bool:
    """Whether a split file is JSON Lines (``.jsonl`` or ``.jsonl.gz``)."""
    return Path(path).name.removesuffix(".gz").endswith(".jsonl")


def is_gzip(path: str | os.PathLike) -> bool:
    """Whether a split file is gzip-compressed (``.gz``)."""
    return Path(path).name.endswith(".gz")


@contextlib.contextmanager
def open_regular(path: str | os.PathLike, hint: str = "",
                 limit: int | None = LIMITS["annotations"]) -> Iterator[tuple[BinaryIO, int]]:
    """``(file, size)``: a split or annotation file opened by the one opener of user files
    (:func:`pp_r2r.io.files.open_user_file`: regular files only, never waiting on a pipe, at most
    ``limit`` bytes), ``hint`` saying what to do when it is not one."""
    with open_user_file(path, "file", limit, hint) as opened:
        yield opened


def read_stored(f: BinaryIO, path: str | os.PathLike) -> bytes:
    """The bytes of ``f`` (from :func:`open_regular`), as stored, with ``path`` in errors."""
    try:
        return f.read()
    except OSError as err:
        raise InputError(f"{path}: cannot read: {err.strerror or err}") from err


def decompressed(raw: bytes, path: str | os.PathLike) -> bytes:
    """``raw``, decompressed (within the bound of an annotation file) when ``path`` names a
    ``.gz`` file."""
    if not is_gzip(path):
        return raw
    return gunzip_bounded(raw, path, LIMITS["annotations"])


def read_bytes(path: str | os.PathLike) -> tuple[bytes, bytes]:
    """``(raw, data)``: the bytes of a regular file (see :func:`open_regular`) and, for
    ``.gz``, its decompressed content."""
    path = Path(path)
    with open_regular(path) as (f, _):
        raw = read_stored(f, path)
    return raw, decompressed(raw, path)


def parse_entries(data: bytes, path: str | os.PathLike) -> list:
    """Parse a split file's (decompressed) bytes: a JSON array, or JSON Lines by its name."""
    if is_jsonl(path):
        entries = []
        for n, line in enumerate(data.splitlines(), 1):
            if line.strip():
                try:
                    entries.append(orjson.loads(line))
                except orjson.JSONDecodeError as err:
                    raise InputError(f"{path}: line {n}: not valid JSON ({err})") from err
        return entries
    try:
        entries = orjson.loads(data)
    except orjson.JSONDecodeError as err:
        raise InputError(f"{path}: not valid JSON ({err})") from err
    if not isinstance(entries, list):
        raise InputError(f"{path}: top level is a {type(entries).__name__}, expected an array "
                         f"of entries{_what_it_is(entries)}")
    return entries


def _what_it_is(top) -> str:
    """What a top-level object that is no array of entries looks like it is, and what to do.

    >>> _what_it_is({"episodes": [{"episode_id": 1, "reference_path": []}]})[:48]
    ' - it looks like a VLN-CE file ({"episodes": ...'
    >>> _what_it_is(7)
    ''
    """
    if isinstance(top, dict) and isinstance(top.get("episodes"), list):
        return (' - it looks like a VLN-CE file ({"episodes": [...]}, continuous environments, '
                "positions in metres): pp-r2r reads the discrete R2R-family files, an array of "
                "entries with scan, path (viewpoint ids) and path_id, such as R2R_val_seen.json "
                "of the R2R release (pp-r2r download)")
    return ""


def read_entries(path: str | os.PathLike) -> list:
    """The entries of a split file: a JSON array, or JSON Lines (``.jsonl``), either gzipped (``.gz``).

    Raises :class:`~pp_r2r.errors.InputError` naming the file (and the line, for JSON Lines).
    """
    return parse_entries(read_bytes(path)[1], path)
