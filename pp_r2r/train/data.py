"""Where a run's splits come from, and the instruction-level items it trains on (no torch).

A run needs three things: the connectivity graphs, the R2R splits (per-free episodes) and the
PP-R2R dataset built from those same splits (per-based episodes). With none of them given it
uses the bundled demo sample, whose PP-R2R the caller's ``build`` function
(:func:`pp_r2r.builder.build_dataset`, passed in by the command line: no command imports another)
builds into the run directory; otherwise all three are named (``--connectivity``, ``--r2r``,
``--data``), and each R2R file must be the one the dataset's manifest records (same SHA-256),
so that the per-free and per-based numbers are about the same episodes.

An **item** is one instruction of one episode (:class:`pp_r2r.proper.items.Item`); a split
file's items are :func:`read_items`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

from pp_r2r.errors import InputError, TrainError
from pp_r2r.io.dataset import Dataset, SplitFile
from pp_r2r.io.demo import demo_inputs
from pp_r2r.io.jsonio import file_sha256, read_entries
from pp_r2r.io.names import check_name
from pp_r2r.proper.items import Item, make_items

__all__ = [
    "EVAL_SPLITS",
    "Sources",
    "resolve_sources",
    "read_items",
]

EVAL_SPLITS = ("val_seen", "val_unseen")


@dataclass(frozen=True)
class Sources:
    """The inputs of a run."""

    connectivity: Path
    dataset: Path
    """The PP-R2R dataset directory (the one with ``manifest.json``)."""
    r2r: Mapping[str, Path]
    """R2R split name -> file."""
    reader: Dataset = field(repr=False, compare=False)
    """The dataset, read through :class:`~pp_r2r.io.dataset.Dataset` (its split files
    verified against the manifest unless the run was started with ``verify=False``)."""
    demo: bool = False

    @property
    def manifest(self) -> dict:
        """The dataset's parsed ``manifest.json``."""
        return self.reader.manifest

    @property
    def radius_per_scan(self) -> dict | None:
        """``r`` of every scan, as the build recorded it; ``None`` for a ``--radius none``
        build (the manifest's ``radius_per_scan`` is null: no radius rule on any scan)."""
        r = self.manifest.get("radius_per_scan", {})
        return None if r is None else dict(r)

    @property
    def gt_policy(self) -> str:
        """The ground-truth policy the dataset was built with (manifest ``config.gt_policy``;
        ``rejoin`` for a dataset built before policies existed)."""
        config = self.manifest.get("config")
        policy = config.get("gt_policy") if isinstance(config, dict) else None
        return policy if isinstance(policy, str) else "rejoin"

    @property
    def deletions(self) -> int:
        """``K``, the deleted edges per episode of the dataset (manifest ``config.deletions``;
        1 when absent)."""
        config = self.manifest.get("config")
        k = config.get("deletions") if isinstance(config, dict) else None
        return k if isinstance(k, int) else 1

    def _split(self, split: str) -> SplitFile | None:
        return next((s for s in self.reader.splits if s.name == split), None)

    def pp_r2r_file(self, split: str) -> Path | None:
        """The dataset's file of ``split`` (its name checked to stay inside the dataset), or
        ``None`` if it has none."""
        s = self._split(split)
        return None if s is None else s.path

    def entries(self, split: str, setting: str = "per-based") -> list:
        """The entries of ``split``: the dataset's (``per-based``: verified, see
        :attr:`reader`; ``[]`` if it has none) or the R2R file's (``per-free``, the file
        :func:`resolve_sources` checked against the manifest)."""
        if setting == "per-free":
            return read_entries(self.r2r[split])
        s = self._split(split)
        return [] if s is None else self.reader.read_entries(s)

    def to_json(self) -> dict:
        return {"connectivity": str(self.connectivity), "dataset": str(self.dataset),
                "r2r": {k: str(v) for k, v in sorted(self.r2r.items())}, "demo": self.demo,
                "dataset_config": self.manifest.get("config")}




def _open(dataset: Path, verify: bool) -> Dataset:
    """The dataset, its split names checked and, with ``verify``, the files of the splits a run
    reads (train and :data:`EVAL_SPLITS`) checked against the manifest now, before training
    (:class:`~pp_r2r.errors.ChecksumMismatch` otherwise)."""
    reader = Dataset.open(dataset, verify=verify)
    for s in reader.splits:
        if verify and s.name in ("train", *EVAL_SPLITS):
            reader.read_bytes(s)
    return reader


def resolve_sources(
    data: str | os.PathLike | None = None,
    r2r: str | os.PathLike | None = None,
    connectivity: str | os.PathLike | None = None,
    *,
    work_dir: str | os.PathLike | None = None,
    gt_policy: str | None = None,
    build: Callable | None = None,
    verify: bool = True,
) -> Sources:
    """The run's inputs: the named ones, or the demo sample when none is named.

    Parameters
    ----------
    data : path, optional
        A PP-R2R dataset directory (``OUT/NAME/VERSION``).
    r2r : path, optional
        The folder with the R2R files the dataset was built from (``R2R_train.json`` ...).
    connectivity : path, optional
        The connectivity folder.
    work_dir : path, optional
        Where the demo's PP-R2R is built (``work_dir/pp_r2r_demo/1.0.0``); needed for the demo.
    gt_policy : str, optional
        The ground-truth policy the demo's PP-R2R is built with (``rejoin`` if not given);
        unused with a named dataset, which has its own (:attr:`Sources.gt_policy`).
    build : callable, optional
        :func:`pp_r2r.builder.build_dataset` (or a function of its signature), which builds the
        demo's PP-R2R; needed for the demo only.
    verify : bool
        Read the dataset's split files only when they are the ones its manifest lists (size
        and SHA-256, :class:`~pp_r2r.io.dataset.Dataset`; ``ChecksumMismatch`` otherwise, when
        they are read); ``False`` reads them anyway. The R2R files are always checked against
        the SHA-256 the manifest records.

    Raises
    ------
    TrainError
        Only some of the three are given, or the demo has nowhere to be built or nothing to
        build it with.
    InputError
        A missing dataset, R2R file or train split, or an R2R file that is not the one the
        manifest records; a file name in the manifest that would lead out of its folder
        (:class:`~pp_r2r.io.names.UnsafeName`).
    """
    if data is not None:  # the connectivity the dataset was built from, found by checksum
        from pp_r2r.io.dataset import find_connectivity

        connectivity = find_connectivity(data, connectivity)
    given = [n for n, v in (("--data", data), ("--r2r", r2r), ("--connectivity", connectivity))
             if v is not None]
    if not given:
        if work_dir is None or build is None:
            raise TrainError("no --data, --r2r, --connectivity: the demo sample needs a work_dir "
                             "to build its PP-R2R into and a build function to build it with")
        conn, files = demo_inputs()
        target = Path(work_dir) / "pp_r2r_demo" / "1.0.0"
        policy = gt_policy or "rejoin"
        built = None
        if (target / "manifest.json").is_file():
            built = Sources(Path(conn), target, {}, Dataset.open(target), demo=True)
        if built is None or built.gt_policy != policy or built.deletions != 1:
            build(conn, files, work_dir, name="pp_r2r_demo", force=True, gt_policy=policy)
        return Sources(Path(conn), target, {f.split: Path(f.path) for f in files},
                       _open(target, verify), demo=True)
    if len(given) != 3:
        missing = [n for n in ("--data", "--r2r", "--connectivity") if n not in given]
        raise TrainError(
            f"{', '.join(given)} given without {', '.join(missing)} - name all three, or none "
            "for the bundled demo sample"
        )
    dataset, folder = Path(data), Path(r2r)
    reader = _open(dataset, verify)
    files: dict[str, Path] = {}
    for i, item in enumerate(reader.manifest.get("inputs", {}).get("annotations", [])):
        split, name = item.get("split"), item.get("file")
        # a plain name in the user's own --r2r folder (a link there is theirs to make, as in
        # the connectivity folder); its SHA-256 is checked below
        path = folder / check_name(name, f"{reader.manifest_path}: inputs.annotations[{i}]: "
                                   "field 'file'")
        if not path.is_file():
            raise InputError(
                f"{path}: R2R file of split {split} not found - pass --r2r with the folder the "
                f"dataset {dataset} was built from"
            )
        digest = file_sha256(path)[1]
        if digest != item.get("sha256"):
            raise InputError(
                f"{path}: differs from the file dataset {dataset} was built from (SHA-256 "
                f"{digest[:12]}... against {str(item.get('sha256'))[:12]}...) - pass --r2r "
                "with the folder of the R2R files the dataset was built from"
            )
        files[split] = path
    if "train" not in files:
        raise InputError(f"{dataset}: the dataset has no train split to train on")
    return Sources(Path(connectivity), dataset, files, reader)


def read_items(path: str | os.PathLike) -> list[Item]:
    """The items of a split file."""
    return make_items(read_entries(path), str(path))
