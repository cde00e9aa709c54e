"""A dataset directory as ``pp-r2r build`` writes it, read in one place for every command.

``OUT/NAME/VERSION/`` holds ``manifest.json``, one split file per input annotation file (under
the input's own name) and the deletable-edge table of each split (:func:`table_file`). Every
command that reads a dataset (``eval``, ``stats``, ``render``, ``train``, the adapters) goes
through :class:`Dataset`: it finds the directory and its manifest, names the splits, reads a
split's entries and its table, and locates the connectivity graphs the build read
(:meth:`Dataset.connectivity`). The manifest is located and read by :func:`pp_r2r.io.manifest.manifest_bytes`
alone, for these commands and for ``validate``, which then checks its content with its own
rules (so that it can report what :class:`Dataset` refuses).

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

from pp_r2r.errors import ChecksumMismatch, ConnectivityError, InputError
from pp_r2r.io.annotations import split_name
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.jsonio import (
    decompressed,
    open_regular,
    parse_entries,
    read_entries,
    read_stored,
    sha256_bytes,
)
from pp_r2r.io.manifest import MANIFEST, read_manifest
from pp_r2r.io.names import check_id, inside, printable

__all__ = [
    "MANIFEST",
    "TABLES",
    "CONNECTIVITY_ENV",
    "Dataset",
    "SplitFile",
    "Split",
    "table_file",
    "open_source",
    "split_files",
    "load_split",
    "default_connectivity",
    "find_connectivity",
    "check_connectivity",
]

TABLES = "deletable_edges"
"""The folder of the deletable-edge tables."""
CONNECTIVITY_ENV = "PP_R2R_CONNECTIVITY"
"""An environment variable naming a connectivity folder to look in first (see
:meth:`Dataset.connectivity`)."""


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
    table: Path | None = None
    """The split's deletable-edge table, for a split of a dataset."""


@dataclass(frozen=True)
class Split:
    """The entries of one split file, with the dataset manifest when there is one."""

    name: str
    path: Path
    entries: list
    manifest: dict | None = None


class Dataset:
    """A finished dataset directory, read through its manifest.

    Use :meth:`open`; ``manifest`` is the parsed ``manifest.json``. Every file name the
    manifest gives is checked before it is used (:func:`pp_r2r.io.names.inside`: no name leads
    out of the directory, through ``..`` or a symbolic link), no file is listed twice, and
    only regular files are read (a folder or a named pipe is refused, without waiting on it).
    With ``verify``, every split file and table is checked, as it is read, to be the one the
    manifest lists: same size (looked at before reading) and SHA-256
    (:class:`ChecksumMismatch` otherwise, naming the file, both checksums and the remedy:
    rule ``checksum``, as ``pp-r2r validate`` names it).
    """

    def __init__(self, directory: Path, manifest: dict, *, verify: bool = False):
        self.directory = directory
        self.manifest = manifest
        self.verify = verify

    @classmethod
    def open(cls, directory: str | os.PathLike, *, verify: bool = False) -> Dataset:
        """The dataset at ``directory`` (``OUT/NAME/VERSION``); see the class for ``verify``.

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
        return cls(directory, read_manifest(directory), verify=verify)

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
        """Every split the manifest lists, in its order, its file names checked.

        Raises :class:`~pp_r2r.io.names.UnsafeName` for a file name that would lead out of
        the directory, and :class:`~pp_r2r.errors.InputError` for a file listed twice (by two
        splits, or as a split and a table) or a split name given twice.
        """
        out = []
        seen: dict[str, str] = {MANIFEST: "the manifest itself"}
        names: dict[str, int] = {}
        for i, s in enumerate(self.manifest["splits"]):
            if not isinstance(s, dict):
                continue
            where = f"{self.manifest_path}: splits[{i}]: field"
            path = inside(self.directory, s.get("file"), f"{where} 'file'")
            table = s.get("deletable_edges")
            if isinstance(table, dict):
                name, field = table.get("file"), f"{where} 'deletable_edges.file'"
            else:
                name, field = table_file(path.name), f"{where} 'file'"
            table = inside(self.directory, name, field, subfolders=True)
            for rel, what, at in ((s["file"], f"splits[{i}].file", f"{where} 'file'"),
                                  (name, f"splits[{i}].deletable_edges.file", field)):
                if rel in seen:
                    raise InputError(f"{at}: {rel!r} is also {seen[rel]} - each file of a "
                                     f"dataset is listed once; check the dataset with pp-r2r "
                                     f"validate {self.directory}")
                seen[rel] = what
            split = str(s.get("name"))
            if split in names:
                raise InputError(f"{where} 'name': {printable(split)} is also the name of "
                                 f"splits[{names[split]}] - check the dataset with pp-r2r "
                                 f"validate {self.directory}")
            names[split] = i
            out.append(SplitFile(split, path, s, table))
        return out

    def split(self, name: str) -> SplitFile:
        """The split named ``name`` (its name or its file name).

        Raises :class:`~pp_r2r.errors.InputError` listing the splits there are.
        """
        for s in self.splits:
            if name in (s.name, s.path.name):
                return s
        names = ", ".join(printable(s.name) for s in self.splits)
        raise InputError(f"{self.manifest_path}: no split named {printable(repr(name))} - the "
                         f"splits are: {names}")

    def _split(self, split: str | SplitFile) -> SplitFile:
        return split if isinstance(split, SplitFile) else self.split(split)

    def read_entries(self, split: str | SplitFile) -> list:
        """The entries of a split file (a JSON array or JSON Lines, maybe gzipped)."""
        split = self._split(split)
        return parse_entries(self.read_bytes(split), split.path)

    def read_bytes(self, split: str | SplitFile) -> bytes:
        """The (decompressed) bytes of a split file, unparsed, verified (see the class)."""
        split = self._split(split)
        return self._read(split.path, split.record, "splits")

    def parse(self, split: str | SplitFile, data: bytes) -> list:
        """The entries in ``data``, the bytes :meth:`read_bytes` gave for ``split``."""
        return parse_entries(data, self._split(split).path)

    def read_table(self, split: str | SplitFile) -> list:
        """The deletable-edge table of a split: one record per input path."""
        split = self._split(split)
        record = split.record.get("deletable_edges") if split.record else None
        return parse_entries(self._read(split.table, record, "deletable_edges"), split.table)

    def _read(self, path: Path, record: dict | None, what: str) -> bytes:
        """The file's (decompressed) bytes; with :attr:`verify`, its stored bytes checked
        against the size and SHA-256 of ``record`` (a manifest record): the size before they
        are read, the SHA-256 of the bytes read."""
        remedy = f"check the dataset with pp-r2r validate {self.directory}"
        with open_regular(path, f" - the manifest lists it as a file; {remedy}") as (f, size):
            if self.verify:
                want, want_size = self._recorded(path, record, what)
                if size != want_size:
                    raise ChecksumMismatch(
                        f"{path}: not the file the manifest lists (rule 'checksum': {size} "
                        f"bytes; the manifest's {what} record says {want_size} bytes, SHA-256 "
                        f"{want}) - the file changed after the build: {remedy}, or pass "
                        "--no-verify to use it anyway")
            raw = read_stored(f, path)
        if self.verify:
            got = sha256_bytes(raw)
            if got != want or len(raw) != want_size:
                raise ChecksumMismatch(
                    f"{path}: not the file the manifest lists (rule 'checksum': {len(raw)} bytes,"
                    f" SHA-256 {got}; the manifest's {what} record says {want_size} bytes, "
                    f"SHA-256 {want}) - the file changed after the build: {remedy}, or pass "
                    "--no-verify to use it anyway"
                )
        return decompressed(raw, path)

    def _recorded(self, path: Path, record: dict | None, what: str) -> tuple[str, int]:
        """``(sha256, num_bytes)`` of a manifest record, or :class:`ChecksumMismatch` where
        the manifest records none to verify ``path`` against."""
        sha = record.get("sha256") if isinstance(record, dict) else None
        size = record.get("num_bytes") if isinstance(record, dict) else None
        if not isinstance(sha, str) or not isinstance(size, int) or isinstance(size, bool):
            raise ChecksumMismatch(
                f"{path}: the manifest records no size and SHA-256 to verify it against (rule "
                f"'checksum': its {what} record) - check the dataset with pp-r2r validate "
                f"{self.directory}, or pass --no-verify to use it anyway")
        return sha, size

    def connectivity(self) -> Path | None:
        """The connectivity folder this dataset was built from, where it can be found.

        The manifest records each connectivity file's SHA-256 (``inputs.connectivity``) and the
        folder the build read them from (``inputs.connectivity_folder``). The first of these
        folders that holds every recorded file with its SHA-256 is the one:

        1. the folder named by the environment variable :data:`CONNECTIVITY_ENV`;
        2. the folder the build read;
        3. the bundled demo sample's.

        ``None`` when none does: pass ``--connectivity``.
        """
        from pp_r2r.io.demo import DEMO_DIR

        inputs = self.manifest.get("inputs") or {}
        recorded = inputs.get("connectivity")
        if not isinstance(recorded, list) or not recorded:
            return None
        candidates = [os.environ.get(CONNECTIVITY_ENV), inputs.get("connectivity_folder"),
                      DEMO_DIR / "connectivity"]
        for folder in candidates:
            if isinstance(folder, (str, Path)) and str(folder) and _holds(Path(folder), recorded):
                return Path(folder)
        return None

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
    """Whether ``folder`` holds every recorded connectivity file, with its SHA-256.

    Only names of the form ``{scan}_connectivity.json``, the scan id checked, are looked for:
    a manifest cannot make this read any other file.
    """
    from pp_r2r.io.jsonio import file_sha256

    for item in recorded:
        if not isinstance(item, dict) or not _connectivity_name(item.get("file")):
            return False
        candidate = folder / item["file"]
        if not candidate.is_file():
            return False
        try:
            if file_sha256(candidate)[1] != item.get("sha256"):
                return False
        except InputError:
            return False
    return True


def _connectivity_name(name: object) -> bool:
    """Whether ``name`` is ``{scan}_connectivity.json`` for a scan id.

    >>> _connectivity_name("17DRP5sb8fy_connectivity.json"), _connectivity_name("../x.json")
    (True, False)
    """
    if not isinstance(name, str) or not name.endswith("_connectivity.json"):
        return False
    try:
        check_id(name.removesuffix("_connectivity.json"), "")
    except InputError:
        return False
    return True


def open_source(source: str | os.PathLike, split: str | None = None, *,
                verify: bool = False) -> tuple[Dataset | None, list[SplitFile]]:
    """``(dataset or None, splits)`` of a dataset directory or of one split file.

    A directory gives every split of its manifest, or the one named ``split``; a split file
    gives itself (``split`` is then only its label), with the dataset around it when the
    manifest next to it lists the file. ``verify`` is :class:`Dataset`'s.

    Raises
    ------
    InputError
        A missing directory, manifest or file, an unknown split, or an unreadable manifest.
    """
    path = Path(source)
    if path.is_dir():
        ds = Dataset.open(path, verify=verify)
        return ds, ds.splits if split is None else [ds.split(split)]
    if not path.exists():
        raise InputError(f"{path}: no such dataset directory or split file")
    ds = None
    if (path.parent / MANIFEST).is_file():
        around = Dataset.open(path.parent, verify=verify)  # a manifest linked out is refused
        for s in around.splits:
            if s.path.name == path.name:
                return around, [SplitFile(split or s.name, path, s.record, s.table)]
    return ds, [SplitFile(split or split_name(path), path)]


def split_files(dataset: str | os.PathLike, split: str | None = None):
    """``(manifest or None, [(split name, file, split record or None)])`` (see
    :func:`open_source`; nothing is read but the manifest)."""
    ds, splits = open_source(dataset, split)
    return (None if ds is None else ds.manifest), [(s.name, s.path, s.record) for s in splits]


def load_split(dataset: str | os.PathLike, split: str | None = None, *,
               verify: bool = True) -> Split:
    """The entries of one split (see :func:`open_source`); a dataset directory needs ``split``.

    A split of a dataset is read through :class:`Dataset`, verified against its manifest
    unless ``verify`` is false.

    Raises
    ------
    InputError
        A missing directory, manifest or file, an unknown or unnamed split, or an unreadable file.
    ChecksumMismatch
        With ``verify``: the file is not the one the manifest lists.
    """
    ds, splits = open_source(dataset, split, verify=verify)
    if Path(dataset).is_dir() and split is None:
        names = ", ".join(s.name for s in splits)
        raise InputError(f"{dataset}: name the split to score, one of: {names}")
    s = splits[0]
    entries = read_entries(s.path) if ds is None else ds.read_entries(s)
    return Split(s.name, s.path, entries, None if ds is None else ds.manifest)


def default_connectivity(dataset: str | os.PathLike) -> Path | None:
    """The connectivity folder of the dataset at (or around) ``dataset``, or ``None`` (see
    :meth:`Dataset.connectivity`)."""
    path = Path(dataset)
    directory = path if path.is_dir() else path.parent
    if not (directory / MANIFEST).is_file():
        return None
    try:
        return Dataset.open(directory).connectivity()  # its checks: no manifest linked out
    except (InputError, AttributeError, TypeError):
        return None


def find_connectivity(dataset: str | os.PathLike,
                      given: str | os.PathLike | None = None) -> Path:
    """The connectivity folder to read the dataset at (or around) ``dataset`` with: ``given``
    when there is one, else the folder :meth:`Dataset.connectivity` finds by checksum.

    Raises
    ------
    InputError
        ``dataset`` does not exist (whether or not ``given`` is).
    ConnectivityError
        Nothing is given and no folder holds the connectivity files the manifest records.
    """
    path = Path(dataset)
    if not path.exists():
        raise InputError(f"{path}: no such dataset directory or split file - pass the "
                         "OUT/NAME/VERSION folder that pp-r2r build wrote, or a split file")
    if given is not None:
        return Path(given)
    if path.is_dir():
        Dataset.open(path)  # the error of a folder that is not a dataset
    found = default_connectivity(path)
    if found is not None:
        return found
    if not ((path if path.is_dir() else path.parent) / MANIFEST).is_file():
        raise ConnectivityError(f"{path}: a split file without a dataset manifest beside it "
                                "records no connectivity graphs - pass --connectivity DIR")
    env = os.environ.get(CONNECTIVITY_ENV)
    raise ConnectivityError(
        f"{path}: the connectivity graphs it was built from were not found (looked by SHA-256 "
        f"in ${CONNECTIVITY_ENV}{f' ({env})' if env else ', not set'}, in the folder the "
        "build recorded in its manifest and in the demo sample) - pass --connectivity DIR, or "
        f"set {CONNECTIVITY_ENV}=DIR"
    )


def check_connectivity(split: Split, store: ConnectivityStore) -> None:
    """:meth:`Dataset.check_connectivity` for the dataset of ``split`` (nothing for a lone
    file)."""
    if split.manifest is not None:
        Dataset(split.path.parent, split.manifest).check_connectivity(store)
