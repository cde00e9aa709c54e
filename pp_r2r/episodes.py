"""Read R2R-family annotation files: one JSON array of path entries per split."""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

import orjson

from pp_r2r.errors import AnnotationError, InputError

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


def describe_entry(file: str, index: int, entry: object) -> str:
    """``FILE: entry I (path_id X)`` for error messages."""
    pid = entry.get("path_id") if isinstance(entry, dict) else None
    return f"{file}: entry {index}" + (f" (path_id {pid})" if pid is not None else "")


@dataclass(frozen=True)
class Annotations:
    """The entries of one annotation file, checked for structure, with provenance."""

    source: AnnotationFile
    entries: list[dict]
    num_bytes: int
    sha256: str


def read_annotations(source: AnnotationFile) -> Annotations:
    """Read and check one R2R-format annotation file.

    Each entry must be an object with ``scan`` (a string), ``path`` (a non-empty list of
    viewpoint ids) and an integer ``path_id`` unique in the file. Other fields are kept as they
    are. Graph checks (known viewpoints, neighbouring steps) happen at build time.

    Raises
    ------
    InputError
        The file is missing or unreadable, or not a JSON array.
    AnnotationError
        An entry misses a field or has a field of the wrong type, or repeats a ``path_id``;
        the message names the file, the entry index and the field.
    """
    file = str(source.path)
    try:
        data = source.path.read_bytes()
    except FileNotFoundError as err:
        raise InputError(f"{file}: annotation file not found") from err
    except OSError as err:
        raise InputError(f"{file}: cannot read: {err}") from err
    try:
        entries = orjson.loads(data)
    except orjson.JSONDecodeError as err:
        raise InputError(f"{file}: not valid JSON ({err})") from err
    if not isinstance(entries, list):
        raise InputError(
            f"{file}: top level is a {type(entries).__name__}, expected an array of path entries"
        )
    seen: dict[int, int] = {}
    for i, entry in enumerate(entries):
        where = describe_entry(file, i, entry)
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
        pid = entry.get("path_id")
        if not isinstance(pid, int) or isinstance(pid, bool):
            raise AnnotationError(f"{where}: field 'path_id' is missing or not an integer")
        if pid in seen:
            raise AnnotationError(
                f"{where}: field 'path_id' repeats the path_id of entry {seen[pid]}"
            )
        seen[pid] = i
    return Annotations(source, entries, len(data), hashlib.sha256(data).hexdigest())
