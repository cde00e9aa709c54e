"""What ``pp-r2r download`` fetches: the pinned addresses, the shipped checksums and sizes, mirrors.

Each dataset is a folder of the target directory and a pair of lists in ``pp_r2r/checksums/``:
``{LIST}.sha256`` (``sha256sum`` output, so ``sha256sum -c`` checks a copy from inside its
folder) and ``{LIST}.size`` (``BYTES  NAME`` lines), the SHA-256 and size of each known-good
file. A file that a dataset lists at an address but whose checksum nobody publishes (CVDN's NDH
train and test splits) is a :class:`RemoteFile` without ``sha256`` and ``size``: it is fetched
only when asked for explicitly, and reported as unverified.

A mirror replaces every address by ``MIRROR/{folder}/{name}``: an ``http://`` or ``https://``
base URL, or a folder on disk as a ``file:///`` URL.
"""

from __future__ import annotations

import re
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Sequence

from pp_r2r.io.shipped import parse_checksums, parse_sizes, shipped_checksums, shipped_sizes

__all__ = [
    "SIMULATOR_COMMIT",
    "CONNECTIVITY_URL",
    "R2R_URLS",
    "CVDN_COMMIT",
    "NDH_URLS",
    "DATASETS",
    "DEFAULT_DATASETS",
    "Dataset",
    "RemoteFile",
    "Mirror",
    "parse_mirror",
    "parse_checksums",
    "parse_sizes",
    "load_checksums",
    "load_sizes",
    "remote_files",
]

#: The Matterport3DSimulator commit whose ``connectivity/`` folder is fetched.
SIMULATOR_COMMIT = "589d091b111333f9e9f9d6cfd021b2eb68435925"

#: Raw-file address of one connectivity file (``{name}`` is the file name) at that commit.
CONNECTIVITY_URL = (
    "https://raw.githubusercontent.com/peteanderson80/Matterport3DSimulator/"
    f"{SIMULATOR_COMMIT}/connectivity/{{name}}"
)

#: The addresses of the R2R splits in the simulator's ``tasks/R2R/data/download.sh``; Dropbox
#: serves the file itself (not an HTML preview) with ``?dl=1``.
R2R_URLS = {
    "R2R_train.json": "https://www.dropbox.com/s/hh5qec8o5urcztn/R2R_train.json?dl=1",
    "R2R_val_seen.json": "https://www.dropbox.com/s/8ye4gqce7v8yzdm/R2R_val_seen.json?dl=1",
    "R2R_val_unseen.json": "https://www.dropbox.com/s/p6hlckr70a07wka/R2R_val_unseen.json?dl=1",
    "R2R_test.json": "https://www.dropbox.com/s/w4pnbwqamwzdwd1/R2R_test.json?dl=1",
}

#: The commit of github.com/mmurray/cvdn whose ``tasks/NDH/data/download.sh`` lists
#: :data:`NDH_URLS`.
CVDN_COMMIT = "0f0ca332ceeb01e0b72b42f6a0ffe66dd9db0ae5"

#: CVDN's addresses of the NDH splits (``tasks/NDH/data/download.sh``), under the names CVDN's
#: code reads (``tasks/NDH/data/{split}.json``; the test split is served as test_cleaned.json).
#: Only the two val files have a known SHA-256 (``pp_r2r/checksums/NDH.sha256``).
NDH_URLS = {
    "train.json": "https://cvdn.dev/dataset/NDH/train_val/train.json",
    "val_seen.json": "https://cvdn.dev/dataset/NDH/train_val/val_seen.json",
    "val_unseen.json": "https://cvdn.dev/dataset/NDH/train_val/val_unseen.json",
    "test.json": "https://cvdn.dev/dataset/NDH/test_cleaned/test_cleaned.json",
}


@dataclass(frozen=True)
class Dataset:
    """One set of files: its folder under the target, its checksum lists, its addresses."""

    name: str
    folder: str
    listing: str
    """Stem of the lists in ``pp_r2r/checksums`` (``{listing}.sha256``, ``{listing}.size``)."""
    addresses: dict[str, str] | None = None
    """Name -> address; ``None``: every listed file at :data:`CONNECTIVITY_URL`."""

    def url(self, name: str) -> str:
        if self.addresses is None:
            return CONNECTIVITY_URL.format(name=name)
        return self.addresses[name]


DATASETS = {
    "connectivity": Dataset("connectivity", "connectivity", "connectivity"),
    "r2r": Dataset("r2r", "R2R", "R2R", R2R_URLS),
    "ndh": Dataset("ndh", "NDH", "NDH", NDH_URLS),
}
"""The datasets ``download`` knows, by the name the command line uses."""

DEFAULT_DATASETS = ("connectivity", "r2r")
"""What ``pp-r2r download`` fetches with no argument: what ``pp-r2r build`` needs for R2R."""


@dataclass(frozen=True)
class RemoteFile:
    """One file to fetch: where it goes (``path``, relative, POSIX), its address, and the SHA-256
    and size of the known-good file (both ``None`` where no checksum is known)."""

    dataset: str
    path: str
    url: str
    sha256: str | None
    size: int | None = None
    folder: Path | None = None
    """The mirror folder on disk the file is read from (``--mirror file:///...``), else None."""

    @property
    def verified(self) -> bool:
        """Whether a known SHA-256 checks this file."""
        return self.sha256 is not None


@dataclass(frozen=True)
class Mirror:
    """A base URL (``http``, ``https``) or a folder on disk (``file``), parsed."""

    url: str
    """The base, without a trailing ``/``."""
    folder: Path | None = None
    """The folder, for a ``file:`` mirror."""

    def locate(self, path: str) -> str:
        return f"{self.url}/{path}"


def parse_mirror(value: str) -> Mirror:
    """The :class:`Mirror` that ``--mirror value`` names.

    Raises
    ------
    ValueError
        Not an ``http://`` or ``https://`` URL with a host, nor a ``file:`` URL of an absolute
        folder on this machine.

    Examples
    --------
    >>> parse_mirror("https://lab.example.org/vln-data/")
    Mirror(url='https://lab.example.org/vln-data', folder=None)
    >>> parse_mirror("file:///srv/vln%20data").folder
    PosixPath('/srv/vln data')
    >>> parse_mirror("ftp://lab.example.org/x")
    Traceback (most recent call last):
    ...
    ValueError: 'ftp://lab.example.org/x' is not an http://, https:// or file:/// URL
    """
    parts = urllib.parse.urlsplit(value)
    scheme = parts.scheme.lower()
    if scheme in ("http", "https") and parts.hostname and not re.search(r"\s", value):
        return Mirror(value.rstrip("/"))
    if scheme == "file":
        path = urllib.request.url2pathname(parts.path)
        if parts.netloc not in ("", "localhost") or not Path(path).is_absolute():
            raise ValueError(
                f"{value!r} is not a folder on this machine: write file:///ABSOLUTE/PATH"
            )
        folder = Path(path)
        return Mirror(folder.as_uri().rstrip("/"), folder)
    raise ValueError(f"{value!r} is not an http://, https:// or file:/// URL")


def load_checksums(dataset: str) -> dict[str, str]:
    """The shipped SHA-256 list of ``dataset`` (a key of :data:`DATASETS`): name -> hex.

    >>> len(load_checksums("connectivity")), sorted(load_checksums("r2r"))[0]
    (91, 'R2R_test.json')
    """
    return shipped_checksums(DATASETS[dataset].listing)


def load_sizes(dataset: str) -> dict[str, int]:
    """The shipped sizes of ``dataset``'s files: name -> bytes.

    >>> load_sizes("ndh")
    {'val_seen.json': 1222988, 'val_unseen.json': 2582887}
    """
    return shipped_sizes(DATASETS[dataset].listing)


def remote_files(
    datasets: Sequence[str] = DEFAULT_DATASETS, *, mirror: str | Mirror | None = None
) -> list[RemoteFile]:
    """The files of ``datasets``, in path order, at the original addresses or under ``mirror``.

    Parameters
    ----------
    datasets : sequence of {"connectivity", "r2r", "ndh"}
    mirror : str or Mirror, optional
        A base URL (or ``file:///`` folder) holding the same relative layout as the target
        folder (``MIRROR/connectivity/...``, ``MIRROR/R2R/...``, ``MIRROR/NDH/...``), used
        instead of the original addresses.

    Raises
    ------
    ValueError
        An unknown dataset name, or a mirror that :func:`parse_mirror` refuses.

    Examples
    --------
    >>> [f.url for f in remote_files(["r2r"], mirror="http://127.0.0.1:8000/pp/")][:1]
    ['http://127.0.0.1:8000/pp/R2R/R2R_test.json']
    >>> first = remote_files(["connectivity"])[0]
    >>> first.path, first.size, first.url == CONNECTIVITY_URL.format(name=first.path[13:])
    ('connectivity/17DRP5sb8fy_connectivity.json', 39217, True)
    >>> [(f.path, f.verified) for f in remote_files(["ndh"])]  # doctest: +NORMALIZE_WHITESPACE
    [('NDH/test.json', False), ('NDH/train.json', False), ('NDH/val_seen.json', True),
     ('NDH/val_unseen.json', True)]
    """
    if isinstance(mirror, str):
        mirror = parse_mirror(mirror)
    files = []
    for name in dict.fromkeys(datasets):
        if name not in DATASETS:
            raise ValueError(f"unknown dataset {name!r}: expected one of {sorted(DATASETS)}")
        dataset = DATASETS[name]
        sums, sizes = load_checksums(name), load_sizes(name)
        for file in sorted(set(sums) | set(dataset.addresses or ())):
            path = str(PurePosixPath(dataset.folder, file))
            url = mirror.locate(path) if mirror else dataset.url(file)
            folder = mirror.folder if mirror else None
            files.append(RemoteFile(name, path, url, sums.get(file), sizes.get(file), folder))
    return sorted(files, key=lambda f: f.path)
