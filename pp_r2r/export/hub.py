"""Write a Parquet release of a dataset, ready for a dataset hub: ``DIR/data/{split}.parquet``
(:mod:`pp_r2r.export.parquet`) and the dataset card ``DIR/README.md``
(:mod:`pp_r2r.export.card`), the card's facts read from the dataset's manifest through
:class:`pp_r2r.io.dataset.Dataset`.

The release is written into a temporary folder beside ``DIR`` and renamed into place once
every file is made: ``DIR`` holds a whole release or is left as it was. An existing ``DIR``
is replaced only with ``force`` (an empty folder is replaced without).
"""

from __future__ import annotations

import re
import shutil
import tempfile
from pathlib import Path
from typing import Sequence

from pp_r2r.errors import InputError, OutputError
from pp_r2r.export.card import CardInfo, SplitInfo, dataset_card
from pp_r2r.export.parquet import entries_table, parquet_bytes
from pp_r2r.io.connectivity import released_connectivity
from pp_r2r.io.dataset import Dataset, SplitFile
from pp_r2r.io.jsonio import sha256_bytes
from pp_r2r.io.releases import describe_input

__all__ = ["write_release", "connectivity_words"]

_SPLIT_NAME = re.compile(r"\w+(\.\w+)*")
"""The split names the hub's loader accepts."""


def connectivity_words(recorded: Sequence) -> str:
    """The connectivity a build read (the manifest's ``inputs.connectivity``), in words: the
    Matterport3D simulator's release where every file is one of its files."""
    known = released_connectivity()
    shas = [r.get("sha256", "") for r in recorded if isinstance(r, dict)]
    if shas and all(s.lower() in known for s in shas):
        return (f"{len(shas)} scans of the Matterport3D simulator's connectivity "
                "(peteanderson80/Matterport3DSimulator, commit 589d091b), every file as "
                "released")
    return (f"{len(shas)} connectivity files, not all of them the Matterport3D simulator's "
            "release")


def _card_info(ds: Dataset, splits: list[SplitInfo], columns: list[tuple[str, str]]
               ) -> CardInfo:
    m, inputs = ds.manifest, ds.manifest.get("inputs") or {}
    annotations = [f"`{a.get('file')}`: "
                   f"{describe_input(str(a.get('file')), str(a.get('sha256', '')))[0]}"
                   for a in inputs.get("annotations", ()) if isinstance(a, dict)]
    return CardInfo(str(m.get("name", ds.directory.parent.name)),
                    str(m.get("version", ds.directory.name)), splits, ds.config,
                    m.get("generator") or {}, connectivity_words(inputs.get("connectivity", ())),
                    annotations, columns)


def _release_files(ds: Dataset, chosen: Sequence[SplitFile]) -> tuple[dict[str, bytes], dict]:
    files: dict[str, bytes] = {}
    splits, columns, counts = [], {}, {}
    for sf in chosen:
        if not _SPLIT_NAME.fullmatch(sf.name):
            raise InputError(f"{ds.manifest_path}: split name {sf.name!r} is not one a dataset "
                             "hub accepts (letters, digits, _ and dots)")
        table = entries_table(ds.read_entries(sf), sf.path)
        rel = f"data/{sf.name}.parquet"
        files[rel] = parquet_bytes(table)
        counts[Path(rel).name] = table.num_rows
        columns.update({f.name: str(f.type) for f in table.schema})
        splits.append(SplitInfo(sf.name, rel, table.num_rows, sha256_bytes(files[rel]),
                                sf.path.name, (sf.record or {}).get("sha256")))
    card = dataset_card(_card_info(ds, splits, list(columns.items())))
    files["README.md"] = card.encode()
    return files, counts


def _replace(tmp: Path, out: Path, force: bool) -> None:
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out} exists and is not a folder - pass another --out")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise OutputError(f"{out} exists - pass --force to replace it")
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".old", dir=out.parent))
        out.rename(old / out.name)
        tmp.rename(out)
        shutil.rmtree(old)
        return
    if out.is_dir():
        out.rmdir()
    tmp.rename(out)


def write_release(ds: Dataset, chosen: Sequence[SplitFile], out: Path, force: bool
                  ) -> tuple[list[Path], dict[str, int]]:
    """Write the release of the ``chosen`` splits to ``out`` (see the module's docstring);
    return the files written and the rows of each Parquet file, by file name."""
    if out.is_dir() and any(out.iterdir()) and not force:
        raise OutputError(f"{out} exists - pass --force to replace it")
    if not out.parent.is_dir():
        raise OutputError(f"cannot write {out}: folder {out.parent} does not exist")
    files, counts = _release_files(ds, chosen)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".incomplete", dir=out.parent))
    try:
        for rel, data in files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_bytes(data)
        _replace(tmp, out, force)
    except OSError as err:
        raise OutputError(f"cannot write {out}: {err}") from err
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return sorted(out / rel for rel in files), counts
