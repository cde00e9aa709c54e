"""A dataset directory as ``pp-r2r build`` writes it, read in one place for every command.

``OUT/NAME/VERSION/`` holds ``manifest.json``, one split file per input annotation file (under
the input's own name) and the deletable-edge table of each split (:func:`table_file`). Every
command that reads a dataset (``eval``, ``stats``, ``render``, ``train``, the adapters) goes
through :class:`Dataset`: it finds the directory and its manifest, names the splits, reads a
split's entries and its table, and locates the connectivity graphs the build read
(:meth:`Dataset.connectivity`). ``validate`` reads the same files with its own rules, so that
it can report what this reader refuses.

>>> import tempfile, orjson
>>> d = Path(tempfile.mkdtemp())
>>> _ = (d / "R2R_val.json").write_bytes(b"[]")
>>> _ = (d / "manifest.json").write_bytes(orjson.dumps({"splits": [
...     {"name": "val", "file": "R2R_val.json"}], "config": {"id_field": "path_id"}}))
>>> ds = Dataset.open(d)
>>> [s.name for s in ds.splits], ds.split("R2R_val.json").name, ds.read_entries("val")
(['val'], 'val', [])
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import orjson

from pp_r2r.errors import ConnectivityError, InputError
from pp_r2r.io.annotations import split_name
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.jsonio import parse_entries, read_bytes, read_entries

__all__ = [
    "MANIFEST",
    "TABLES",
    "Dataset",
    "SplitFile",
    "Split",
    "table_file",
    "read_manifest",
    "open_source",
    "split_files",
    "load_split",
    "default_connectivity",
    "check_connectivity",
]

MANIFEST = "manifest.json"
"""The manifest's file name: a directory without one is not a finished dataset."""
TABLES = "deletable_edges"
"""The folder of the deletable-edge tables."""


def table_file(split_file: str) -> str:
    """The deletable-edge table of a split file, relative to the dataset: always a JSON array.

    >>> table_file("R2R_train.json"), table_file("rxr_val.jsonl.gz")
    ('deletable_edges/R2R_train.json', 'deletable_edges/rxr_val.json')
    """
    stem = split_file.removesuffix(".gz").removesuffix(".jsonl").removesuffix(".json")
    return f"{TABLES}/{stem}.json"


@dataclass(frozen=True)
class SplitFile:
    """One split of a dataset (or a split file given on its own)."""

    name: str
    """The split's name (``val_seen``), or for a lone file the name its file name gives."""
    path: Path
    record: dict | None = None
    """The manifest's record of the split (``file``, ``sha256``, counts...), if there is one."""

    @property
    def table(self) -> Path | None:
        """The split's deletable-edge table, for a split of a dataset."""
        if self.record is None:
            return None
        return self.path.parent / table_file(self.path.name)


@dataclass(frozen=True)
class Split:
    """The entries of one split file, with the dataset manifest when there is one."""

    name: str
    path: Path
    entries: list
    manifest: dict | None = None


def read_manifest(path: Path) -> dict:
    """The manifest at ``path``, checked to be an object with a ``splits`` list.

    Raises :class:`~pp_r2r.errors.InputError` naming the file.
    """
    try:
        manifest = orjson.loads(path.read_bytes())
    except (OSError, orjson.JSONDecodeError) as err:
        raise InputError(f"{path}: cannot read the manifest: {err}") from err
    if not isinstance(manifest, dict) or not isinstance(manifest.get("splits"), list):
        raise InputError(f"{path}: not a pp-r2r manifest (no 'splits' list)")
    return manifest


class Dataset:
    """A finished dataset directory, read through its manifest.

    Use :meth:`open`; ``manifest`` is the parsed ``manifest.json``.
    """

    def __init__(self, directory: Path, manifest: dict):
        self.directory = directory
        self.manifest = manifest

    @classmethod
    def open(cls, directory: str | os.PathLike) -> Dataset:
        """The dataset at ``directory`` (``OUT/NAME/VERSION``).

        Raises
        ------
        InputError
            ``directory`` does not exist, is not a folder, has no manifest, or its manifest is
            unreadable.
        """
        directory = Path(directory)
        if not directory.exists():
            raise InputError(
                f"{directory}: dataset directory not found - pass the OUT/NAME/VERSION folder "
                "that pp-r2r build wrote"
            )
        if not directory.is_dir():
            raise InputError(f"{directory}: not a dataset directory (a file, not a folder)")
        path = directory / MANIFEST
        if not path.is_file():
            raise InputError(
                f"{directory}: not a dataset directory (no {MANIFEST}) - pass the "
                "OUT/NAME/VERSION folder that pp-r2r build wrote, or a split file"
            )
        return cls(directory, read_manifest(path))

    @property
    def manifest_path(self) -> Path:
        return self.directory / MANIFEST

    @property
    def config(self) -> dict:
        """The build's configuration (``config``), ``{}`` where the manifest has none."""
        config = self.manifest.get("config")
        return config if isinstance(config, dict) else {}

    @property
    def id_field(self) -> str:
        """The entry field that holds an episode's id (``path_id`` unless built otherwise)."""
        return str(self.config.get("id_field") or "path_id")

    @property
    def deletions(self) -> int:
        """``K``, the edges deleted per episode (1 for datasets built before ``K`` existed)."""
        return int(self.config.get("deletions", 1))

    @property
    def splits(self) -> list[SplitFile]:
        """Every split the manifest lists, in its order."""
        return [SplitFile(str(s.get("name")), self.directory / str(s.get("file")), s)
                for s in self.manifest["splits"] if isinstance(s, dict)]

    def split(self, name: str) -> SplitFile:
        """The split named ``name`` (its name or its file name).

        Raises :class:`~pp_r2r.errors.InputError` listing the splits there are.
        """
        for s in self.splits:
            if name in (s.name, s.path.name):
                return s
        names = ", ".join(s.name for s in self.splits)
        raise InputError(f"{self.manifest_path}: no split named '{name}' - the splits are: {names}")

    def _split(self, split: str | SplitFile) -> SplitFile:
        return split if isinstance(split, SplitFile) else self.split(split)

    def read_entries(self, split: str | SplitFile) -> list:
        """The entries of a split file (a JSON array or JSON Lines, maybe gzipped)."""
        return read_entries(self._split(split).path)

    def read_bytes(self, split: str | SplitFile) -> bytes:
        """The (decompressed) bytes of a split file, unparsed."""
        return read_bytes(self._split(split).path)[1]

    def parse(self, split: str | SplitFile, data: bytes) -> list:
        """The entries in ``data``, the bytes :meth:`read_bytes` gave for ``split``."""
        return parse_entries(data, self._split(split).path)

    def read_table(self, split: str | SplitFile) -> list:
        """The deletable-edge table of a split: one record per input path."""
        return read_entries(self._split(split).table)

    def connectivity(self) -> Path | None:
        """The connectivity folder this dataset was built from, where it can be found.

        A manifest records each connectivity file's SHA-256; a folder whose files have those
        checksums is the one (the bundled demo sample's is found this way). ``None`` when none
        is found: pass ``--connectivity``.
        """
        from pp_r2r.io.demo import DEMO_DIR

        recorded = (self.manifest.get("inputs") or {}).get("connectivity")
        if not isinstance(recorded, list) or not recorded:
            return None
        demo = DEMO_DIR / "connectivity"
        return demo if _holds(demo, recorded) else None

    def check_connectivity(self, store: ConnectivityStore) -> None:
        """Refuse a connectivity file of ``store`` that is not the one the build read.

        Raises :class:`~pp_r2r.errors.ConnectivityError` naming the file and both checksums.
        """
        recorded = {
            c.get("scan"): c.get("sha256")
            for c in (self.manifest.get("inputs") or {}).get("connectivity", [])
            if isinstance(c, dict)
        }
        for f in store.files:
            if f.scan in recorded and recorded[f.scan] != f.sha256:
                raise ConnectivityError(
                    f"{store.directory / f.file}: differs from the connectivity file the dataset "
                    f"was built with (SHA-256 {f.sha256[:12]}... against "
                    f"{str(recorded[f.scan])[:12]}...) - pass the --connectivity folder used for "
                    "the build"
                )


def _holds(folder: Path, recorded: list) -> bool:
    """Whether ``folder`` holds every recorded connectivity file, with its SHA-256."""
    from pp_r2r.io.jsonio import sha256_bytes

    for item in recorded:
        candidate = folder / str(item.get("file", "")) if isinstance(item, dict) else None
        if candidate is None or not candidate.is_file():
            return False
        if sha256_bytes(candidate.read_bytes()) != item.get("sha256"):
            return False
    return True


def open_source(source: str | os.PathLike,
                split: str | None = None) -> tuple[Dataset | None, list[SplitFile]]:
    """``(dataset or None, splits)`` of a dataset directory or of one split file.

    A directory gives every split of its manifest, or the one named ``split``; a split file
    gives itself (``split`` is then only its label), with the dataset around it when the
    manifest next to it lists the file.

    Raises
    ------
    InputError
        A missing directory, manifest or file, an unknown split, or an unreadable manifest.
    """
    path = Path(source)
    if path.is_dir():
        ds = Dataset.open(path)
        return ds, ds.splits if split is None else [ds.split(split)]
    if not path.exists():
        raise InputError(f"{path}: no such dataset directory or split file")
    ds = None
    if (path.parent / MANIFEST).is_file():
        around = Dataset(path.parent, read_manifest(path.parent / MANIFEST))
        for s in around.splits:
            if s.path.name == path.name:
                return around, [SplitFile(split or s.name, path, s.record)]
    return ds, [SplitFile(split or split_name(path), path)]


def split_files(dataset: str | os.PathLike, split: str | None = None):
    """``(manifest or None, [(split name, file, split record or None)])`` (see
    :func:`open_source`)."""
    ds, splits = open_source(dataset, split)
    return (None if ds is None else ds.manifest), [(s.name, s.path, s.record) for s in splits]


def load_split(dataset: str | os.PathLike, split: str | None = None) -> Split:
    """The entries of one split (see :func:`open_source`); a dataset directory needs ``split``.

    Raises
    ------
    InputError
        A missing directory, manifest or file, an unknown or unnamed split, or an unreadable file.
    """
    ds, splits = open_source(dataset, split)
    if Path(dataset).is_dir() and split is None:
        names = ", ".join(s.name for s in splits)
        raise InputError(f"{dataset}: name the split to score, one of: {names}")
    s = splits[0]
    return Split(s.name, s.path, read_entries(s.path), None if ds is None else ds.manifest)


def default_connectivity(dataset: str | os.PathLike) -> Path | None:
    """The connectivity folder of the dataset at (or around) ``dataset``, or ``None`` (see
    :meth:`Dataset.connectivity`)."""
    path = Path(dataset)
    directory = path if path.is_dir() else path.parent
    if not (directory / MANIFEST).is_file():
        return None
    try:
        return Dataset(directory, read_manifest(directory / MANIFEST)).connectivity()
    except (InputError, AttributeError, TypeError):
        return None


def check_connectivity(split: Split, store: ConnectivityStore) -> None:
    """:meth:`Dataset.check_connectivity` for the dataset of ``split`` (nothing for a lone
    file)."""
    if split.manifest is not None:
        Dataset(split.path.parent, split.manifest).check_connectivity(store)
