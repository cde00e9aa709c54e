"""Finding the entries an id names, in a dataset directory or in one split file."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from pp_r2r.core.entry import cuts_of
from pp_r2r.core.ndh import ID_FIELD, is_ndh
from pp_r2r.errors import InputError
from pp_r2r.io.dataset import Dataset, SplitFile, open_source
from pp_r2r.io.jsonio import parse_entries, read_bytes
from pp_r2r.io.names import id_text, printable

__all__ = ["EpisodeMatch", "find_episodes"]


@dataclass(frozen=True)
class EpisodeMatch:
    """The entries an id matched, all in one split file.

    ``by`` is ``"id"`` when the id is the entries' own id (one entry), ``"original"`` when it is
    their original id (every perturbation of that path, in step order).
    """

    split: str
    file: Path
    entries: tuple[dict, ...]
    by: str
    id_field: str
    manifest: dict | None


def find_episodes(
    source: str | os.PathLike, episode_id: str | int, *, split: str | None = None,
    verify: bool = True,
) -> EpisodeMatch:
    """The entries of a dataset directory or split file that ``episode_id`` names.

    Parameters
    ----------
    source : path
        A dataset directory (``OUT/NAME/VERSION``; every split its manifest lists is searched)
        or one split file (PP-R2R or plain R2R, PP-NDH or plain NDH; JSON array or JSON Lines,
        maybe gzipped).
    episode_id : str or int
        An entry's id (the manifest's ``config.id_field``, ``path_id`` by default; an NDH
        entry's ``inst_idx``), or an original id (``original_path_id``,
        ``original_inst_idx``): then every perturbation of that path.
    split : str, optional
        Search only this split (its name or file name).
    verify : bool
        Read a dataset's files only when they are the ones its manifest lists (size and
        SHA-256, :class:`pp_r2r.io.dataset.Dataset`); ``False`` reads them anyway.

    Returns
    -------
    EpisodeMatch

    Raises
    ------
    InputError
        No entry has the id (the message names what was searched and, where the deletable-edge
        table knows the path, why it has no episode), entries of several splits have it (pass
        ``split``), or a file is missing or malformed.
    ChecksumMismatch
        With ``verify``: a file searched is not the one the manifest lists.
    """
    source = Path(source)
    key = str(episode_id).strip()
    ds, splits = open_source(source, split, verify=verify)
    id_field = "path_id" if ds is None else ds.id_field
    found = _search(ds, splits, key, id_field)
    by = "id" if found["id"] else "original"
    matches = found[by]
    if len(matches) > 1:
        raise InputError(
            f"{source}: {id_field} {printable(key)} is in several splits ("
            + ", ".join(f"{s.name} ({s.path.name})" for s, _ in matches)
            + ") - pass --split NAME"
        )
    if not matches:
        if ds is None and _holds_ndh(splits):
            id_field = ID_FIELD
        raise InputError(_not_found(source, ds, key, id_field, splits))
    s, hits = matches[0]
    if ds is None and is_ndh(hits[0]):  # a split file of NDH entries: their ids are inst_idx
        id_field = ID_FIELD
    if by == "original":
        hits.sort(key=_steps)
    return EpisodeMatch(s.name, s.path, tuple(hits), by, id_field,
                        None if ds is None else ds.manifest)


def _search(ds: Dataset | None, splits: list[SplitFile], key: str, id_field: str) -> dict:
    """``{"id": [(split, entries)], "original": [...]}``: the entries of each split whose own
    id, or whose original id, is ``key`` (a dataset's files read through ``ds``; an NDH
    entry's id is its ``inst_idx``)."""
    own = tuple(dict.fromkeys((id_field, "path_id", ID_FIELD)))
    orig = tuple(dict.fromkeys((f"original_{id_field}", "original_path_id",
                                f"original_{ID_FIELD}")))
    # A cheap test on the bytes before parsing a file (safe for ids JSON writes verbatim).
    needle = key.encode() if re.fullmatch(r"[\w.:-]+", key) else None
    found: dict[str, list[tuple[SplitFile, list[dict]]]] = {"id": [], "original": []}
    for s in splits:
        data = read_bytes(s.path)[1] if ds is None else ds.read_bytes(s)
        if needle is not None and needle not in data:
            continue
        entries = [e for e in parse_entries(data, s.path) if isinstance(e, dict)]
        for by, fields in (("id", own), ("original", orig)):
            hits = [e for e in entries if any(id_text(e.get(f)) == key for f in fields)]
            if hits:
                found[by].append((s, hits))
    return found


def _holds_ndh(splits: list[SplitFile]) -> bool:
    """Whether the first entry of a lone split file is an NDH entry (its ids are then
    ``inst_idx``), for the message of an id it does not hold."""
    try:
        entries = parse_entries(read_bytes(splits[0].path)[1], splits[0].path)
    except InputError:
        return False
    return bool(entries) and is_ndh(entries[0])


def _steps(entry: dict) -> tuple[int, ...]:
    """The sort key of a perturbation: its deleted steps ``(t_1, ..., t_K)`` (``(-1,)`` where
    the entry has none, or no readable ones: drawing it will say what is wrong)."""
    try:
        steps = cuts_of(entry["perturbation"]).steps
    except (KeyError, TypeError, ValueError, AttributeError):
        return (-1,)
    return tuple(t if type(t) is int else -1 for t in steps) or (-1,)


def _not_found(source: Path, ds: Dataset | None, key: str, id_field: str,
               splits: list[SplitFile]) -> str:
    for s in splits if ds is not None else ():
        table = s.table
        if table is None or not table.is_file():
            continue
        try:
            rows = ds.read_table(s)
        except InputError:
            continue
        for row in rows:
            if isinstance(row, dict) and id_text(row.get("path_id")) == key:
                reasons = sorted({
                    printable(t.get("reason")) for t in row.get("steps", []) if isinstance(t, dict)
                })
                return (
                    f"{source}: path {printable(key)} of split {s.name} has no deletable step ("
                    + ", ".join(reasons)
                    + f"; see {table.relative_to(ds.directory)}), so the dataset holds no "
                    "episode of it - render it from the input R2R file instead"
                )
    searched = ", ".join(s.path.name for s in splits)
    return (
        f"{source}: no entry has {id_field} or original_{id_field} {printable(key)} (searched "
        f"{searched})"
    )
