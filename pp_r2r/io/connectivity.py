"""Read the connectivity files of a folder: one navigation graph per scan, read once, with
its provenance (file name, size, SHA-256). The format and the graph are defined in
:mod:`pp_r2r.core.graph`.

:mod:`pp_r2r.adapters` reads graphs through this module inside the agent codebases, so it runs
on Python 3.6 and needs nothing beyond the standard library and networkx (the file is read
here with ``os``, not through the command line's JSON helpers).
"""

import hashlib
import os
import stat
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Dict, FrozenSet, List, NamedTuple, Union

from pp_r2r.core.graph import ScanGraph, parse_scan
from pp_r2r.errors import ConnectivityError
from pp_r2r.io.names import check_id
from pp_r2r.io.shipped import shipped_checksums

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

PathLike = Union[str, "os.PathLike"]

__all__ = ["ConnectivityStore", "ScanFile", "connectivity_path", "load_scan_graph",
           "released_connectivity"]


@lru_cache(maxsize=None)
def released_connectivity() -> FrozenSet[str]:
    """The SHA-256 of every file of the Matterport3D simulator's connectivity release (the list
    ``pp-r2r download`` checks it against, ``pp_r2r/checksums/connectivity.sha256``)."""
    return frozenset(digest for name, digest in shipped_checksums("connectivity").items()
                     if name.endswith("_connectivity.json"))


def connectivity_path(directory: PathLike, scan: str, where: str = "scan") -> Path:
    """Path of the connectivity file of ``scan`` inside ``directory``.

    ``scan`` is checked first to have the shape of a Matterport3D scan id
    (:func:`pp_r2r.io.names.check_id`: :class:`~pp_r2r.io.names.UnsafeName` naming ``where``
    otherwise), so that no scan id leads out of ``directory``.

    >>> connectivity_path("conn", "17DRP5sb8fy").as_posix()
    'conn/17DRP5sb8fy_connectivity.json'
    """
    return Path(directory) / f"{check_id(scan, where)}_connectivity.json"


def load_scan_graph(directory: PathLike, scan: str) -> "nx.Graph":
    """Read ``{scan}_connectivity.json`` from ``directory`` and build its navigation graph."""
    return ConnectivityStore(directory).graph(scan)


class ScanFile(NamedTuple):
    """A connectivity file the build read: recorded in the manifest as provenance."""

    scan: str
    file: str
    num_bytes: int
    sha256: str


class ConnectivityStore:
    """Lazily loads and caches the navigation graph of each scan of a connectivity folder.

    Only the scans that are asked for are read, each once; :attr:`files` lists what was read.
    """

    def __init__(self, directory: PathLike):
        self.directory = Path(directory)
        if not self.directory.is_dir():
            raise ConnectivityError(
                f"connectivity folder {self.directory} does not exist or is not a folder - "
                "pass --connectivity with the Matterport3D connectivity folder"
            )
        self._scans: Dict[str, ScanGraph] = {}
        self._graphs: "Dict[str, nx.Graph]" = {}
        self._files: Dict[str, ScanFile] = {}

    def graph(self, scan: str, where: str = "scan") -> "nx.Graph":
        """The navigation graph of ``scan`` as a :class:`networkx.Graph` (read on first use;
        ``where`` as :meth:`scan`'s)."""
        if scan not in self._graphs:
            self._graphs[scan] = self.scan(scan, where).to_networkx()
        return self._graphs[scan]

    def scan(self, scan: str, where: str = "scan") -> ScanGraph:
        """The navigation graph of ``scan`` as a :class:`ScanGraph` (read on first use).

        A ``scan`` that is not shaped like a scan id is refused before anything is read
        (:class:`~pp_r2r.io.names.UnsafeName`; ``where`` names the file, entry and field it
        came from); so is a connectivity file that is not a regular file (a folder, a named
        pipe), without waiting on it. A file whose SHA-256 is one of the simulator's release
        (:func:`released_connectivity`) is read without the checks of each value, which it is
        known to pass (see :func:`~pp_r2r.core.graph.parse_scan`); any other is checked.
        """
        if scan not in self._scans:
            path = connectivity_path(self.directory, scan, where)
            if not path.exists():
                raise ConnectivityError(
                    f"scan {scan}: {path} not found - pass --connectivity with the folder that "
                    f"holds {path.name}"
                )
            data = _read_regular(path, scan)
            sha256 = hashlib.sha256(data).hexdigest()
            self._scans[scan] = parse_scan(data, scan, str(path),
                                           released=sha256 in released_connectivity())
            self._files[scan] = ScanFile(scan, path.name, len(data), sha256)
        return self._scans[scan]

    @property
    def files(self) -> List[ScanFile]:
        """The connectivity files read so far, sorted by scan."""
        return [self._files[s] for s in sorted(self._files)]


_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe"),
          (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a device"), (stat.S_ISBLK, "a device"))


def _read_regular(path: Path, scan: str) -> bytes:
    """The bytes of ``path``, once the opened file is known to be a regular file.

    It is opened without blocking and looked at with ``fstat`` (nothing can be swapped in
    between): a named pipe with no writer does not hang the reader, and a folder, a pipe or a
    device is refused by name, as is a file that cannot be read.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(str(path), flags)
    except OSError as err:
        raise ConnectivityError(f"scan {scan}: {path}: cannot read: {err.strerror or err}") \
            from err
    with os.fdopen(fd, "rb") as f:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = next((k for test, k in _KINDS if test(mode)), "not a file")
            raise ConnectivityError(f"scan {scan}: {path}: not a regular file ({kind})")
        try:
            return f.read()
        except OSError as err:
            raise ConnectivityError(f"scan {scan}: {path}: cannot read: {err.strerror or err}") \
                from err
