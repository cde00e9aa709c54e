"""Write a PP-R2R dataset in the files other codebases read (``pp-r2r export``).

Formats
-------
``r2r-uno``
    R2R-UNO's ``block_{K}_edge_list.json`` (github.com/honghd16/ObstructedVLN), which its DUET
    fork reads next to the R2R annotations to run obstructed episodes::

        {scan: {str(path_id): [[comb, new_path, original_path, detailed_path], ...]}}

    keyed by the **R2R** ``path_id`` (a PP-R2R entry's ``original_path_id``), one list element
    per PP-R2R entry of that path, in split-file order: ``comb`` the deleted edges
    (``[[u, v], ...]``), ``new_path`` and ``detailed_path`` the PP-R2R ``path`` (what its
    teacher follows and what its evaluator measures against), ``original_path`` the R2R path.
    ``K`` is the number of deleted edges of the dataset (``--deletions K``, 1 for PP-R2R). Every
    split of the dataset goes into the one file, as R2R-UNO keeps all splits in one. Its loader
    reads ``block_1`` to ``block_N`` for its ``--max_*_edge N``: write ``{}`` to those of the
    other ``K``.
``r2r-enc``
    The ``R2R_{split}_enc.json`` HAMT and DUET read (and R2R-UNO): each PP-R2R entry of the
    split with the ``instr_encodings`` of the R2R entry whose ``path_id`` is its
    ``original_path_id``, taken from the codebase's own ``R2R_{split}_enc.json`` (one
    ``--enc`` file per split; its name gives the split). The instructions are the original's,
    so its encodings are theirs. (Alternatively, build PP-R2R from the ``_enc`` files
    themselves: ``pp-r2r build`` keeps every field of an input entry.)

``parquet``
    A release for a dataset hub: ``data/{split}.parquet`` per split, every field of the
    entries as typed columns (:mod:`pp_r2r.export.parquet`), and the dataset card
    ``README.md`` in the Hugging Face format (:mod:`pp_r2r.export.card`), written as one
    folder (:mod:`pp_r2r.export.hub`). Needs ``pyarrow`` (the ``hub`` extra).

The JSON files are written atomically, with deterministic bytes (sorted keys, two-space
indent); the Parquet release as a whole folder renamed into place.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

from pp_r2r.core.entry import cuts_of
from pp_r2r.errors import AnnotationError, InputError, OutputError
from pp_r2r.io.annotations import split_name
from pp_r2r.io.dataset import Dataset, SplitFile
from pp_r2r.io.files import LIMITS, read_user_content
from pp_r2r.io.jsonio import dumps_meta, parse_entries, write_atomic
from pp_r2r.io.names import check_input_file_name

__all__ = ["FORMATS", "ExportResult", "export", "r2r_uno_blocks", "with_encodings"]

FORMATS = ("r2r-uno", "r2r-enc", "parquet")


@dataclass
class ExportResult:
    """The files written, with the number of entries each holds."""

    files: list[Path] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)


def _where(path: Path, k: int, entry) -> str:
    pid = entry.get("path_id") if isinstance(entry, dict) else None
    return f"{path}: entry {k}" + (f" (path_id {pid})" if pid is not None else "")


def r2r_uno_blocks(entries: Sequence[dict], source: Path, blocks: dict | None = None
                   ) -> tuple[dict, int | None]:
    """Add the PP-R2R ``entries`` of one split to R2R-UNO's ``blocks`` (see the module's
    docstring); return it and the entries' number of deleted edges (``None`` for none).

    >>> e = {"scan": "s", "path_id": 7000000, "original_path_id": 7, "path": ["a", "x", "b"],
    ...      "original_path": ["a", "b"], "perturbation": {"step": 0, "deleted_edge": ["a", "b"],
    ...      "rejoin_index": 1, "rejoin_node": "b", "detour": ["a", "x", "b"], "detour_length": 2}}
    >>> r2r_uno_blocks([e], Path("R2R_val.json"))
    ({'s': {'7': [[[['a', 'b']], ['a', 'x', 'b'], ['a', 'b'], ['a', 'x', 'b']]]}}, 1)

    Raises :class:`AnnotationError` for an entry without a perturbation or an original path
    id, or entries with different numbers of deleted edges.
    """
    blocks = {} if blocks is None else blocks
    k_all = None
    for k, e in enumerate(entries):
        where = _where(source, k, e)
        if not isinstance(e, dict) or not isinstance(e.get("perturbation"), dict):
            raise AnnotationError(f"{where}: field 'perturbation' missing - export --to r2r-uno "
                                  "takes a PP-R2R dataset, not plain R2R")
        if e.get("original_path_id") is None:
            raise AnnotationError(f"{where}: field 'original_path_id' missing - R2R-UNO keys "
                                  "its episodes by the R2R path id")
        edges = [list(x) for x in cuts_of(e["perturbation"]).deleted_edges]
        if k_all is not None and len(edges) != k_all:
            raise AnnotationError(f"{where}: {len(edges)} deleted edges, but earlier entries "
                                  f"have {k_all} - R2R-UNO keeps each number in its own file")
        k_all = len(edges)
        path = list(e["path"])
        blocks.setdefault(e["scan"], {}).setdefault(str(e["original_path_id"]), []).append(
            [edges, path, list(e["original_path"]), path])
    return blocks, k_all


def with_encodings(entries: Sequence[dict], source: Path, enc: Sequence, enc_path: Path
                   ) -> list[dict]:
    """The PP-R2R ``entries`` with the ``instr_encodings`` of their original in ``enc``.

    Raises :class:`AnnotationError` where an entry's original is not in ``enc`` or has other
    instructions.
    """
    by_id = {}
    for k, r in enumerate(enc):
        if not isinstance(r, dict) or "path_id" not in r or "instr_encodings" not in r:
            raise AnnotationError(f"{_where(enc_path, k, r)}: fields 'path_id' and "
                                  "'instr_encodings' needed - is this an R2R_{split}_enc.json?")
        by_id[r["path_id"]] = r
    out = []
    for k, e in enumerate(entries):
        original = by_id.get(e.get("original_path_id"))
        if original is None:
            raise AnnotationError(
                f"{_where(source, k, e)}: field 'original_path_id': {e.get('original_path_id')} "
                f"is not a path_id of {enc_path} - give the _enc file of the same split")
        if original.get("instructions") != e.get("instructions"):
            raise AnnotationError(
                f"{_where(source, k, e)}: field 'instructions' differs from path_id "
                f"{original['path_id']} of {enc_path}, so its encodings do not apply")
        out.append(dict(e, instr_encodings=original["instr_encodings"]))
    return out


def export(dataset: str | os.PathLike, to: str, out: str | os.PathLike, *,
           splits: Sequence[str] = (), enc: Sequence[str | os.PathLike] = (),
           force: bool = False, verify: bool = True) -> ExportResult:
    """Export the splits of ``dataset`` (all of them, or ``splits``) to ``out`` as ``to``.

    ``enc`` are the codebase's ``R2R_{split}_enc.json`` files (``r2r-enc``: one for each split
    written, and none for a split that is not). Existing files are replaced only with
    ``force`` (``parquet``: the folder ``out`` as a whole). Nothing is written unless every
    file could be made. With ``verify`` (the default) a split file that is not the one the
    manifest lists (size and SHA-256, :class:`~pp_r2r.io.dataset.Dataset`) is refused.

    Raises
    ------
    InputError, AnnotationError
        A missing dataset, split or ``_enc`` file (``r2r-enc``: a chosen split without its
        ``_enc`` file, or an ``_enc`` file of a split not chosen), or an entry that cannot be
        exported.
    MissingDependency
        ``parquet`` without pyarrow.
    ChecksumMismatch
        With ``verify``: a split file is not the one the manifest lists.
    OutputError
        ``out`` exists and is not a folder, or a file there exists without ``force``.
    """
    if to not in FORMATS:
        raise ValueError(f"to must be one of {FORMATS}, not {to!r}")
    ds = Dataset.open(dataset, verify=verify)
    chosen = [ds.split(s) for s in splits] if splits else ds.splits
    files: dict[Path, bytes] = {}
    counts: dict[str, int] = {}
    out = Path(out)
    if to == "parquet":
        from pp_r2r.export.hub import write_release

        return ExportResult(*write_release(ds, chosen, out, force))
    if to == "r2r-uno":
        blocks, k = {}, None
        for sf in chosen:
            _, k_split = r2r_uno_blocks(ds.read_entries(sf), sf.path, blocks)
            if k_split is not None and k is not None and k_split != k:
                raise AnnotationError(f"{sf.path}: {k_split} deleted edges per entry, other "
                                      f"splits {k}")
            k = k_split if k_split is not None else k
        name = f"block_{k or ds.deletions}_edge_list.json"
        files[out / name] = dumps_meta(blocks)
        counts[name] = sum(len(v) for paths in blocks.values() for v in paths.values())
    else:
        files, counts = _enc_files(ds, chosen, enc, out)
    _write(files, force)
    return ExportResult(sorted(files), counts)


def _enc_files(ds: Dataset, chosen: Sequence[SplitFile], enc: Sequence[str | os.PathLike],
               out: Path) -> tuple[dict[Path, bytes], dict[str, int]]:
    """The ``R2R_{split}_enc.json`` of every chosen split: each needs its ``--enc`` file, and
    every ``--enc`` file must be for a chosen split (nothing is skipped without a word)."""
    if not enc:
        raise InputError("export --to r2r-enc needs the codebase's R2R_{split}_enc.json "
                         "files (--enc)")
    by_split: dict[str, Path] = {}
    names = {sf.name for sf in chosen}
    for e in map(check_input_file_name, enc):  # its name is that of the file written
        sf = ds.split(split_name(e))
        if sf.name not in names:
            raise InputError(f"{e}: an _enc file of split {sf.name}, which --split leaves out "
                             "- add --split " + sf.name)
        if sf.name in by_split:
            raise InputError(f"{e}: a second _enc file of split {sf.name} (the first: "
                             f"{by_split[sf.name]})")
        by_split[sf.name] = e
    for sf in chosen:
        if sf.name not in by_split:
            raise InputError(f"{ds.manifest_path}: split {sf.name} has no --enc file "
                             f"(R2R_{sf.name}_enc.json) - give it, or choose the splits to "
                             "write with --split")
    files: dict[Path, bytes] = {}
    counts: dict[str, int] = {}
    for sf in chosen:
        e = by_split[sf.name]
        encodings = parse_entries(read_user_content(e, "--enc file", LIMITS["annotations"]), e)
        entries = with_encodings(ds.read_entries(sf), sf.path, encodings, e)
        files[out / e.name] = dumps_meta(entries)
        counts[e.name] = len(entries)
    return files, counts


def _write(files: dict[Path, bytes], force: bool) -> None:
    for path in files:
        if path.parent.exists() and not path.parent.is_dir():
            raise OutputError(f"{path.parent} exists and is not a folder - pass another --out")
        if path.exists() and not force:
            raise OutputError(f"{path} exists - pass --force to replace it")
    for path, data in files.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, data)
