"""Read R2R-family annotation files: one JSON array of path entries per split."""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

from pp_r2r.errors import AnnotationError
from pp_r2r.jsonio import is_jsonl, parse_entries, read_bytes

__all__ = [
    "AnnotationFile",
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
    where = f"line {index + 1}" if is_jsonl(file) else f"entry {index}"
    pid = entry.get(id_field) if isinstance(entry, dict) else None
    return f"{file}: {where}" + (f" ({id_field} {pid})" if pid is not None else "")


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

    Raises
    ------
    InputError
        The file is missing or unreadable, or not a JSON array / JSON Lines of objects.
    AnnotationError
        An entry misses a field or has a field of the wrong type, or repeats an id with another
        path; the message names the file, the entry (or line) and the field.
    """
    file = str(source.path)
    raw, data = read_bytes(source.path)
    entries = parse_entries(data, source.path)
    seen: dict[object, int] = {}
    kind = None
    for i, entry in enumerate(entries):
        where = describe_entry(file, i, entry, id_field)
        if not isinstance(entry, dict):
            raise AnnotationError(f"{where}: expected an object, got {type(entry).__name__}")
        if not isinstance(entry.get("scan"), str):
            raise AnnotationError(f"{where}: field 'scan' is missing or not a string")
        path = entry.get("path")
        if not isinstance(path, list) or not path:
            raise AnnotationError(f"{where}: field 'path' is missing or not a non-empty list")
        for k, vp in enumerate(path):
            if not isinstance(vp, str):
                raise AnnotationError(f"{where}: field 'path[{k}]' is not a viewpoint id string")
        pid = entry.get(id_field)
        if isinstance(pid, bool) or not isinstance(pid, (int, str)) or pid == "":
            raise AnnotationError(
                f"{where}: field '{id_field}' is missing or not an integer or string id"
            )
        if kind is None:
            kind = type(pid)
        elif type(pid) is not kind:
            raise AnnotationError(
                f"{where}: field '{id_field}' is a {type(pid).__name__}, but earlier ids are "
                f"{kind.__name__}s"
            )
        first = seen.setdefault(pid, i)
        if first != i:
            other = entries[first]
            if other["scan"] != entry["scan"] or other["path"] != path:
                raise AnnotationError(
                    f"{where}: field '{id_field}' repeats the {id_field} of "
                    f"{'line ' + str(first + 1) if is_jsonl(file) else 'entry ' + str(first)} "
                    "with a different path"
                )
    return Annotations(source, entries, len(raw), hashlib.sha256(raw).hexdigest())
