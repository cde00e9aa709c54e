"""A dataset's ``manifest.json``: the one place that locates and reads it (every command,
``validate`` included, goes through :func:`manifest_bytes`), and the counts per split that it
records from the deletable-edge tables (:func:`split_counts`, which ``validate`` and ``stats``
both compare the manifest with)."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path
from typing import Callable, Sequence

import orjson

from pp_r2r.errors import InputError
from pp_r2r.io.jsonio import open_regular, read_stored
from pp_r2r.io.names import inside

__all__ = ["MANIFEST", "ManifestNotFound", "manifest_bytes", "parse_manifest", "read_manifest",
           "split_counts", "SKIP_SINGLE", "SKIP_NONE_DELETABLE", "SKIP_NO_SET"]

MANIFEST = "manifest.json"
"""The manifest's file name: a directory without one is not a finished dataset."""
SKIP_SINGLE = "single_viewpoint"
SKIP_NONE_DELETABLE = "no_deletable_step"
SKIP_NO_SET = "no_deletion_set"
"""The reasons of ``paths_skipped``: a path of one viewpoint, no deletable step, and (with
``--deletions K >= 2``) deletable steps but no qualifying set."""


class ManifestNotFound(InputError):
    """A folder without ``manifest.json``: not a dataset directory, or an unfinished build."""


def manifest_bytes(directory: str | os.PathLike) -> tuple[Path, bytes]:
    """``(path, bytes)`` of the ``manifest.json`` of ``directory``, as stored: the one place
    that locates and opens a dataset's manifest.

    Raises
    ------
    ManifestNotFound
        There is no ``manifest.json`` in ``directory``.
    UnsafeName
        ``manifest.json`` is a symbolic link out of ``directory``
        (:func:`pp_r2r.io.names.inside`).
    InputError
        It is not a regular file (a named pipe is refused without waiting on it), or reading
        it failed.
    """
    directory = Path(directory)
    path = directory / MANIFEST
    if not os.path.lexists(path):
        raise ManifestNotFound(
            f"{directory}: not a dataset directory (no {MANIFEST}) - pass the "
            "OUT/NAME/VERSION folder that pp-r2r build wrote, or a split file"
        )
    inside(directory, MANIFEST, f"{directory}: {MANIFEST}")
    with open_regular(path) as (f, _):
        return path, read_stored(f, path)


def parse_manifest(raw: bytes, path: Path):
    """The JSON value of a manifest's bytes (any JSON value: what it must hold is the
    reader's to check); :class:`~pp_r2r.errors.InputError` naming ``path`` where it is not
    JSON, the parser's words kept as the error's cause."""
    try:
        return orjson.loads(raw)
    except orjson.JSONDecodeError as err:
        raise InputError(f"{path}: cannot read the manifest: {err}") from err


def read_manifest(directory: str | os.PathLike) -> dict:
    """The manifest of the dataset directory ``directory``, checked to be an object with a
    ``splits`` list (:func:`manifest_bytes`, :func:`parse_manifest`).

    Raises :class:`~pp_r2r.errors.InputError` naming the file.
    """
    path, raw = manifest_bytes(directory)
    manifest = parse_manifest(raw, path)
    if not isinstance(manifest, dict) or not isinstance(manifest.get("splits"), list):
        raise InputError(f"{path}: not a pp-r2r manifest (no 'splits' list)")
    return manifest


def split_counts(records: Sequence[dict], candidates: Sequence[Sequence[tuple]],
                 multi: Callable[[dict], bool]) -> dict:
    """The counts of a manifest's split record that its deletable-edge table gives:
    ``num_perturbable_paths``, ``paths_skipped``, ``steps_rejected`` and ``sets_rejected``.

    ``records`` are the table's (schema-valid) records, ``candidates[k]`` the candidate
    deletion sets of record ``k`` as ``(steps, reason)`` (``reason`` ``None`` for one that
    gives an episode), and ``multi(record)`` whether the record is of a ``--deletions K >= 2``
    build, whose rejected sets are counted. ``validate`` and ``stats`` both compare the
    manifest with these.

    >>> rec = {"path": ["a", "b", "c"], "steps": [{"deletable": True},
    ...        {"deletable": False, "reason": "bridge"}]}
    >>> split_counts([rec, {"path": ["a"], "steps": []}], [[((0,), None)], []], lambda r: False)
    ... # doctest: +NORMALIZE_WHITESPACE
    {'num_perturbable_paths': 1, 'paths_skipped': {'single_viewpoint': 1},
     'steps_rejected': {'bridge': 1}, 'sets_rejected': {}}
    """
    perturbable, skipped, rejected, sets_rejected = 0, Counter(), Counter(), Counter()
    for rec, sets in zip(records, candidates):
        made = sum(reason is None for _, reason in sets)
        if multi(rec):
            sets_rejected.update(reason for _, reason in sets if reason is not None)
        perturbable += made > 0
        if len(rec["path"]) == 1:
            skipped[SKIP_SINGLE] += 1
        elif not made:
            n = sum(st["deletable"] for st in rec["steps"])
            skipped[SKIP_NO_SET if n else SKIP_NONE_DELETABLE] += 1
        rejected.update(st["reason"] for st in rec["steps"] if not st["deletable"])
    return {"num_perturbable_paths": perturbable,
            "paths_skipped": dict(sorted(skipped.items())),
            "steps_rejected": dict(sorted(rejected.items())),
            "sets_rejected": dict(sorted(sets_rejected.items()))}
