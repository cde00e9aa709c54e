"""A dataset directory as ``pp-r2r build`` writes it: its manifest, split files, deletable-edge
tables and the connectivity graphs it was built from.

``OUT/NAME/VERSION/`` holds ``manifest.json``, one split file per input annotation file (under
the input's name) and ``deletable_edges/<stem>.json`` per split (see :func:`table_file`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from pp_r2r.errors import ConnectivityError, InputError
from pp_r2r.io.annotations import split_name
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.jsonio import read_entries

__all__ = [
    "Split",
    "table_file",
    "read_manifest",
    "split_files",
    "load_split",
    "default_connectivity",
    "check_connectivity",
]


@dataclass(frozen=True)
class Split:
    """The entries of one split file, with the dataset manifest when there is one."""

    name: str
    path: Path
    entries: list
    manifest: dict | None = None


def table_file(split_file: str) -> str:
    """``deletable_edges/`` file of a split file: always a JSON array.

    >>> table_file("R2R_train.json"), table_file("rxr_val.jsonl.gz")
    ('deletable_edges/R2R_train.json', 'deletable_edges/rxr_val.json')
    """
    stem = split_file.removesuffix(".gz").removesuffix(".jsonl").removesuffix(".json")
    return f"deletable_edges/{stem}.json"



def read_manifest(path: Path) -> dict:
    import orjson

    try:
        manifest = orjson.loads(path.read_bytes())
    except (OSError, orjson.JSONDecodeError) as err:
        raise InputError(f"{path}: cannot read the manifest: {err}") from err
    if not isinstance(manifest, dict) or not isinstance(manifest.get("splits"), list):
        raise InputError(f"{path}: not a pp-r2r manifest (no 'splits' list)")
    return manifest


def split_files(dataset: str | os.PathLike, split: str | None = None):
    """``(manifest or None, [(split name, file, split record or None)])`` of a dataset or file.

    ``dataset`` is a dataset directory (every split of its manifest, or those whose name or file
    name is ``split``) or a split file (``split`` is then only a label; the manifest next to it,
    if it lists the file, comes with it).

    Raises
    ------
    InputError
        A missing directory, manifest or file, an unknown split, or an unreadable manifest.
    """
    source = Path(dataset)
    if source.is_dir():
        mpath = source / "manifest.json"
        if not mpath.is_file():
            raise InputError(
                f"{source}: not a dataset directory (no manifest.json) - pass the OUT/NAME/VERSION "
                "folder that pp-r2r build wrote, or a split file"
            )
        manifest = read_manifest(mpath)
        splits = [s for s in manifest["splits"] if isinstance(s, dict)]
        names = [str(s.get("name")) for s in splits]
        if split is not None:
            splits = [s for s in splits if split in (s.get("name"), s.get("file"))]
            if not splits:
                raise InputError(
                    f"{mpath}: no split named '{split}' - the splits are: {', '.join(names)}"
                )
        return manifest, [(str(s.get("name")), source / str(s.get("file")), s) for s in splits]
    if not source.exists():
        raise InputError(f"{source}: no such dataset directory or split file")
    manifest = None
    mpath = source.parent / "manifest.json"
    if mpath.is_file():
        m = read_manifest(mpath)
        if any(isinstance(s, dict) and s.get("file") == source.name for s in m["splits"]):
            manifest = m
    return manifest, [(split or split_name(source), source, None)]


def load_split(dataset: str | os.PathLike, split: str | None = None) -> Split:
    """The split to score (see :func:`split_files`); a dataset directory needs ``split``.

    Raises
    ------
    InputError
        A missing directory, manifest or file, an unknown or unnamed split, or an unreadable file.
    """
    manifest, files = split_files(dataset, split)
    if Path(dataset).is_dir() and split is None:
        names = ", ".join(name for name, _, _ in files)
        raise InputError(f"{dataset}: name the split to score, one of: {names}")
    name, file, _ = files[0]
    return Split(name, file, read_entries(file), manifest)


def default_connectivity(dataset: str | os.PathLike) -> Path | None:
    """The connectivity folder a dataset's manifest locates, or ``None``.

    A manifest records each connectivity file's SHA-256, not its folder; the bundled demo
    sample's folder is found by those checksums. Any other dataset needs ``--connectivity``.
    """
    from pp_r2r.io.demo import DEMO_DIR
    from pp_r2r.io.jsonio import sha256_bytes

    path = Path(dataset)
    mpath = path / "manifest.json" if path.is_dir() else path.parent / "manifest.json"
    if not mpath.is_file():
        return None
    try:
        recorded = read_manifest(mpath)["inputs"]["connectivity"]
    except (InputError, KeyError, TypeError):
        return None
    demo = DEMO_DIR / "connectivity"
    if not recorded:
        return None
    for item in recorded:
        candidate = demo / str(item.get("file", ""))
        if not candidate.is_file() or sha256_bytes(candidate.read_bytes()) != item.get("sha256"):
            return None
    return demo


def check_connectivity(split: Split, store: ConnectivityStore) -> None:
    """Refuse a connectivity file that is not the one the split's build read (by SHA-256)."""
    if split.manifest is None:
        return
    recorded = {
        c.get("scan"): c.get("sha256")
        for c in split.manifest.get("inputs", {}).get("connectivity", [])
        if isinstance(c, dict)
    }
    for f in store.files:
        if f.scan in recorded and recorded[f.scan] != f.sha256:
            raise ConnectivityError(
                f"{store.directory / f.file}: differs from the connectivity file the dataset was "
                f"built with (SHA-256 {f.sha256[:12]}... against "
                f"{str(recorded[f.scan])[:12]}...) - pass the --connectivity folder used for the "
                "build"
            )
