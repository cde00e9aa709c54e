"""Read R2R-family annotation files: one JSON array of path entries per split."""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import orjson

from pp_r2r.core.ndh import is_ndh, resolve_field
from pp_r2r.errors import AnnotationError, InputError
from pp_r2r.io.files import LIMITS, gunzip_bounded, open_user_file, read_user_bytes, show_path
from pp_r2r.io.jsonio import is_gzip, is_jsonl, parse_entries, sha256_bytes
from pp_r2r.io.names import (are_ids_shaped, check_id, check_input_file_name, is_id_shaped,
                              printable)

_CONTROL = re.compile(r"[\x00-\x1f\x7f]")

__all__ = [
    "AnnotationFile",
    "AnnotationReader",
    "check_entry",
    "first_entry",
    "is_path",
    "parse_lines",
    "Annotations",
    "split_name",
    "parse_annotation_arg",
    "read_annotations",
    "describe_entry",
]

_SPLIT_RE = re.compile(r"(?:^|_)(val_train_seen|val_unseen|val_seen|train|test|val|aug)(?:_|$)")


def split_name(path: str | os.PathLike) -> str:
    """The split name of an annotation file, from its name.

    The first known split word (``train``, ``val_seen``, ``val_unseen``, ``val_train_seen``,
    ``val``, ``test``, ``aug``) between underscores names the split; otherwise the file name
    without its extension and without a leading ``R2R_`` does.

    >>> split_name("R2R_val_seen.json"), split_name("data/R2R_val_unseen_enc.json")
    ('val_seen', 'val_unseen')
    >>> split_name("R2R_literal_speaker_data_augmentation_paths.json")
    'literal_speaker_data_augmentation_paths'
    """
    stem = Path(path).name.split(".", 1)[0]
    m = _SPLIT_RE.search(stem)
    if m:
        return m.group(1)
    return stem[4:] if stem.startswith("R2R_") else stem


@dataclass(frozen=True)
class AnnotationFile:
    """An annotation file given to ``build``, with the split name it stands for."""

    split: str
    path: Path


def parse_annotation_arg(arg: str) -> AnnotationFile:
    """Parse ``PATH`` or ``NAME=PATH`` (the split name then is ``NAME``).

    >>> parse_annotation_arg("val_seen=/data/R2R_val_seen.json").split
    'val_seen'
    >>> parse_annotation_arg("R2R_train.json").split
    'train'
    """
    name, sep, rest = arg.partition("=")
    if sep and name and re.fullmatch(r"[A-Za-z0-9_.-]+", name) and not Path(arg).exists():
        return AnnotationFile(name, Path(rest))
    return AnnotationFile(split_name(arg), Path(arg))


def describe_entry(file: str, index: int, entry: object, id_field: str = "path_id") -> str:
    """``FILE: entry I (path_id X)`` for error messages (``line I+1`` for JSON Lines)."""
    pid = entry.get(id_field) if isinstance(entry, dict) else None
    return _describe(file, index, id_field, pid)


def _describe(file: str, index: int, id_field: str, pid) -> str:
    where = f"line {index + 1}" if is_jsonl(file) else f"entry {index}"
    return f"{file}: {where}" + (f" ({id_field} {printable(pid)})" if pid is not None else "")


def check_entry(file: str, index: int, entry: object, id_field: str = "path_id",
                path_field: str = "path") -> tuple:
    """Check one entry's structure; ``(id, key)`` where ``key`` hashes its scan and path.

    ``path_field`` names the path: ``path`` (R2R), or for NDH entries one of
    :data:`pp_r2r.core.ndh.PATH_FIELDS` (``trusted_path`` needs both of NDH's paths). The scan
    and every viewpoint must have the shape of a Matterport3D id
    (:data:`pp_r2r.io.names.ID_PATTERN`: a scan id becomes a file name), and a string id holds
    no control character (ids end up in messages and file names).

    Raises :class:`~pp_r2r.errors.AnnotationError` naming the file, the entry and the field
    (:class:`~pp_r2r.io.names.UnsafeName` for an id of the wrong shape).
    """
    fields = ("planner_path", "player_path") if path_field == "trusted_path" else (path_field,)
    if isinstance(entry, dict):
        scan, pid = entry.get("scan"), entry.get(id_field)
        if (
            is_id_shaped(scan)
            and all(are_ids_shaped(entry.get(f)) for f in fields)
            and (isinstance(pid, int) or isinstance(pid, str) and pid and not _CONTROL.search(pid))
            and not isinstance(pid, bool)
        ):
            path = entry[resolve_field(entry, path_field) if len(fields) > 1 else path_field]
            return pid, hash((scan, *path))
    where = describe_entry(file, index, entry, id_field)
    if not isinstance(entry, dict):
        raise AnnotationError(f"{where}: expected an object, got {type(entry).__name__}")
    if not isinstance(entry.get("scan"), str):
        raise AnnotationError(f"{where}: field 'scan' is missing or not a string")
    check_id(entry["scan"], f"{where}: field 'scan'")
    for f in fields:
        path = entry.get(f)
        if not isinstance(path, list) or not path:
            hint = ""
            if f == "path" and is_ndh(entry):
                hint = " (this is an NDH entry: build it with --format ndh)"
            raise AnnotationError(f"{where}: field '{f}' is missing or not a non-empty list{hint}")
        for k, vp in enumerate(path):
            if not isinstance(vp, str):
                raise AnnotationError(f"{where}: field '{f}[{k}]' is not a viewpoint id string")
            check_id(vp, f"{where}: field '{f}[{k}]'", "viewpoint id")
    pid = entry.get(id_field)
    if isinstance(pid, str) and _CONTROL.search(pid):
        raise AnnotationError(f"{where}: field '{id_field}': {printable(pid)} holds a control "
                              "character - an id is a number or a text on one line")
    raise AnnotationError(f"{where}: field '{id_field}' is missing or not an integer or string id")


def is_path(path) -> bool:
    return isinstance(path, list) and bool(path) and all(isinstance(vp, str) for vp in path)


def first_entry(path: str | os.PathLike, limit: int = 1 << 20) -> object:
    """The first entry of an annotation file, read from at most its first ``limit`` bytes (of
    its content, after gzip), or ``None`` where it cannot be read so (an empty, unreadable or
    malformed file, whose errors the full read reports, or a first entry larger than ``limit``).

    ``build`` tells an NDH file from an R2R one by it without reading the file twice.
    """
    size = min(1 << 16, limit)  # an R2R entry is about 1 kB: read more only where needed
    try:
        with open_user_file(path, "annotation file", LIMITS["annotations"]) as (raw, _):
            f = gzip.GzipFile(fileobj=raw, mode="rb") if is_gzip(path) else raw
            head = f.read(size)
            while True:
                found = _first(head, is_jsonl(path))
                if found is not None or len(head) < size or size >= limit:
                    return found
                size = min(4 * size, limit)
                head += f.read(size - len(head))
    except (OSError, EOFError, InputError):
        return None


def _first(head: bytes, jsonl: bool) -> object:
    """The first entry of a file that begins with ``head``, or ``None`` where ``head`` holds no
    complete one."""
    if jsonl:
        head = head.split(b"\n", 1)[0]
        try:
            return orjson.loads(head)
        except orjson.JSONDecodeError:
            return None
    text = head.decode("utf-8", "replace").lstrip()
    if not text.startswith("["):
        return None
    try:
        return json.JSONDecoder().raw_decode(text, len(text) - len(text[1:].lstrip()))[0]
    except ValueError:
        return None


def parse_lines(file: str, start: int, data: bytes, indices: list[int] | None = None) -> list:
    """Parse a chunk of JSON Lines whose first line is entry ``start`` of ``file`` (or whose
    lines are the entries ``indices``, when given)."""
    out = []
    lines = data.splitlines()
    for n, line in zip((i + 1 for i in indices) if indices is not None
                       else range(start + 1, start + 1 + len(lines)), lines):
        try:
            out.append(orjson.loads(line))
        except orjson.JSONDecodeError as err:
            raise InputError(f"{file}: line {n}: not valid JSON ({err})") from err
    return out


class _HashingReader(io.RawIOBase):
    """A raw binary stream that counts and hashes the bytes read from the file under it."""

    def __init__(self, f):
        self.f = f
        self.sha = hashlib.sha256()
        self.size = 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer) -> int:
        n = self.f.readinto(buffer)
        if n:
            self.sha.update(memoryview(buffer)[:n])
            self.size += n
        return n


ENTRY_LINE_LIMIT = 16 << 20
"""The longest line of a JSON Lines annotation file, in bytes (an R2R entry is about 1 kB, an
NDH entry with its dialog a few kB)."""


def _bounded_lines(stream, path: Path) -> Iterator[bytes]:
    """The lines of a JSON Lines file, each at most :data:`ENTRY_LINE_LIMIT` bytes and all of
    them (after gzip) at most ``LIMITS["annotations"]``: a line without end, or a small gzip
    file that inflates to gigabytes, is refused at the bound, never held whole."""
    total = 0
    for n, line in enumerate(iter(lambda: stream.readline(ENTRY_LINE_LIMIT + 1), b""), 1):
        total += len(line)
        if len(line) > ENTRY_LINE_LIMIT and not line.endswith(b"\n"):
            raise InputError(f"{show_path(path)}: line {n}: longer than {ENTRY_LINE_LIMIT} "
                             "bytes - is it the right file?")
        if total > LIMITS["annotations"]:
            raise InputError(f"{show_path(path)}: more than the {LIMITS['annotations']} bytes "
                             "an annotation file may hold - is it the right file?")
        yield line


class AnnotationReader:
    """Streams the checked entries of one annotation file, in chunks, without keeping them.

    JSON Lines files (``.jsonl``, ``.jsonl.gz``) are read line by line; a JSON array is parsed
    whole and handed out in slices. Each entry is checked as in :func:`read_annotations` when its
    chunk is read; the file's size and SHA-256 (of its bytes as stored) are known once every chunk
    has been read. Only a hash of each entry's path is kept, for the repeated-id check.
    """

    def __init__(self, source: AnnotationFile, id_field: str = "path_id",
                 path_field: str = "path"):
        check_input_file_name(source.path)  # its split file keeps the name: one that can be
        self.source = source
        self.id_field = id_field
        self.path_field = path_field
        self.num_entries = 0
        self.num_bytes = 0
        self.sha256 = ""
        self.string_ids: set[str] = set()
        self._seen: dict[object, tuple[int, int]] = {}
        self._kind: type | None = None

    def raw_chunks(self, size: int) -> Iterator[tuple[int, bytes | list]]:
        """``(index of the first entry, chunk)`` for consecutive chunks of ``size`` entries.

        A chunk of a JSON Lines file is its lines, unparsed (``bytes``: see :func:`parse_lines`);
        one of a JSON array is a list of entries. Whoever parses a chunk checks its entries
        (:func:`check_entry`) and hands their ids to :meth:`register`, in order.
        """
        path = self.source.path
        if not is_jsonl(path):
            raw = read_user_bytes(path, "annotation file", LIMITS["annotations"])
            data = (gunzip_bounded(raw, path, LIMITS["annotations"], "annotation file")
                    if is_gzip(path) else raw)
            self.num_bytes, self.sha256 = len(raw), sha256_bytes(raw)
            entries = parse_entries(data, path)
            del raw, data
            for start in range(0, len(entries), size):
                yield start, entries[start : start + size]
            return
        with open_user_file(path, "annotation file", LIMITS["annotations"]) as (f, _):
            hasher = _HashingReader(f)
            stream = io.BufferedReader(hasher, 1 << 20)
            if is_gzip(path):
                stream = gzip.GzipFile(fileobj=stream, mode="rb")
            lines: list[bytes] = []
            start = 0
            blank = 0  # first empty line seen; only the end of the file may follow it
            try:
                for n, line in enumerate(_bounded_lines(stream, path), 1):
                    if not line.strip():
                        blank = blank or n
                        continue
                    if blank:
                        raise InputError(f"{path}: line {blank}: empty line")
                    lines.append(line)
                    if len(lines) == size:
                        yield start, b"".join(lines)
                        start, lines = start + size, []
                while hasher.readinto(bytearray(1 << 16)):  # whatever gzip left unread
                    pass
            except (OSError, EOFError, gzip.BadGzipFile) as err:
                raise InputError(f"{path}: cannot read: {err}") from err
            if lines:
                yield start, b"".join(lines)
            self.num_bytes, self.sha256 = hasher.size, hasher.sha.hexdigest()

    def chunks(self, size: int) -> Iterator[tuple[int, list[dict]]]:
        """Like :meth:`raw_chunks`, parsed and checked."""
        file = str(self.source.path)
        for start, chunk in self.raw_chunks(size):
            entries = parse_lines(file, start, chunk) if isinstance(chunk, bytes) else chunk
            self.register(
                start, [check_entry(file, i, e, self.id_field, self.path_field)
                        for i, e in enumerate(entries, start)]
            )
            yield start, entries

    def register(self, start: int, ids: list[tuple]) -> None:
        """Record the ``(id, key)`` of entries ``start, start + 1, ...``: an id may repeat only
        with the same scan and path, and ids are all integers or all strings."""
        file, id_field, seen = str(self.source.path), self.id_field, self._seen
        for i, (pid, key) in enumerate(ids, start):
            if self._kind is None:
                self._kind = type(pid)
            elif type(pid) is not self._kind:
                raise AnnotationError(
                    f"{_describe(file, i, id_field, pid)}: field '{id_field}' is a "
                    f"{type(pid).__name__}, but earlier ids are {self._kind.__name__}s"
                )
            first = seen.setdefault(pid, (i, key))
            if first[0] != i and first[1] != key:
                other = f"line {first[0] + 1}" if is_jsonl(file) else f"entry {first[0]}"
                raise AnnotationError(
                    f"{_describe(file, i, id_field, pid)}: field '{id_field}' repeats the "
                    f"{id_field} of {other} with a different path"
                )
            if isinstance(pid, str):
                self.string_ids.add(pid)
        self.num_entries = start + len(ids)


@dataclass(frozen=True)
class Annotations:
    """The entries of one annotation file, checked for structure, with provenance."""

    source: AnnotationFile
    entries: list[dict]
    num_bytes: int
    sha256: str


def read_annotations(source: AnnotationFile, id_field: str = "path_id") -> Annotations:
    """Read and check one R2R-family annotation file (JSON array or JSON Lines, maybe gzipped).

    Each entry must be an object with ``scan`` (a string), ``path`` (a non-empty list of
    viewpoint ids) and an id in ``id_field``: an integer (R2R's ``path_id``) or a non-empty string
    (REVERIE's ``id``), one kind for the whole file. An id may repeat only on entries that share
    the same scan and path (RxR's guides: several instructions of one path). Other fields are kept
    as they are. Graph checks (known viewpoints, neighbouring steps) happen at build time.
    JSON Lines may end with a newline but hold no empty line.

    Raises
    ------
    InputError
        The file is missing or unreadable, or not a JSON array / JSON Lines of objects.
    AnnotationError
        An entry misses a field or has a field of the wrong type, or repeats an id with another
        path; the message names the file, the entry (or line) and the field.
    """
    reader = AnnotationReader(source, id_field)
    entries = [e for _, chunk in reader.chunks(1 << 16) for e in chunk]
    return Annotations(source, entries, reader.num_bytes, reader.sha256)
