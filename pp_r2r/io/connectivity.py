"""Read the connectivity files of a folder: one navigation graph per scan, read once, with
its provenance (file name, size, SHA-256). The format and the graph are defined in
:mod:`pp_r2r.core.graph`."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from pp_r2r.core.graph import ScanGraph, parse_scan
from pp_r2r.errors import ConnectivityError, InputError
from pp_r2r.io.jsonio import open_regular, read_stored, sha256_bytes
from pp_r2r.io.names import check_id

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

__all__ = ["ConnectivityStore", "ScanFile", "connectivity_path", "load_scan_graph"]


def connectivity_path(directory: str | os.PathLike, scan: str, where: str = "scan") -> Path:
    """Path of the connectivity file of ``scan`` inside ``directory``.

    ``scan`` is checked first to have the shape of a Matterport3D scan id
    (:func:`pp_r2r.io.names.check_id`: :class:`~pp_r2r.io.names.UnsafeName` naming ``where``
    otherwise), so that no scan id leads out of ``directory``.

    >>> connectivity_path("conn", "17DRP5sb8fy").as_posix()
    'conn/17DRP5sb8fy_connectivity.json'
    """
    return Path(directory) / f"{check_id(scan, where)}_connectivity.json"


def load_scan_graph(directory: str | os.PathLike, scan: str) -> nx.Graph:
    """Read ``{scan}_connectivity.json`` from ``directory`` and build its navigation graph."""
    return ConnectivityStore(directory).graph(scan)


@dataclass(frozen=True)
class ScanFile:
    """A connectivity file the build read: recorded in the manifest as provenance."""

    scan: str
    file: str
    num_bytes: int
    sha256: str


class ConnectivityStore:
    """Lazily loads and caches the navigation graph of each scan of a connectivity folder.

    Only the scans that are asked for are read, each once; :attr:`files` lists what was read.
    """

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        if not self.directory.is_dir():
            raise ConnectivityError(
                f"connectivity folder {self.directory} does not exist or is not a folder - "
                "pass --connectivity with the Matterport3D connectivity folder"
            )
        self._scans: dict[str, ScanGraph] = {}
        self._graphs: dict[str, nx.Graph] = {}
        self._files: dict[str, ScanFile] = {}

    def graph(self, scan: str, where: str = "scan") -> nx.Graph:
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
        pipe), without waiting on it.
        """
        if scan not in self._scans:
            path = connectivity_path(self.directory, scan, where)
            if not path.exists():
                raise ConnectivityError(
                    f"scan {scan}: {path} not found - pass --connectivity with the folder that "
                    f"holds {path.name}"
                )
            try:
                with open_regular(path) as (f, _):
                    data = read_stored(f, path)
            except InputError as err:
                raise ConnectivityError(f"scan {scan}: {err}") from err
            self._scans[scan] = parse_scan(data, scan, str(path))
            self._files[scan] = ScanFile(scan, path.name, len(data), sha256_bytes(data))
        return self._scans[scan]

    @property
    def files(self) -> list[ScanFile]:
        """The connectivity files read so far, sorted by scan."""
        return [self._files[s] for s in sorted(self._files)]
