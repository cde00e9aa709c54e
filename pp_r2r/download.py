"""Fetch the Matterport3D connectivity graphs and the R2R splits, verified by SHA-256.

Every file is checked against the SHA-256 lists shipped in ``pp_r2r/checksums/`` (the values of
the known-good files). A file already present and verified is skipped; a new one is streamed to a
hidden temporary name in its target folder, fsync'd, hashed, and renamed into place only when its
SHA-256 is the expected one, so a file that fails its checksum is never kept under its final name.

The folder written has the layout that ``pp-r2r build`` reads::

    DIR/connectivity/{scan}_connectivity.json, DIR/connectivity/scans.txt
    DIR/R2R/R2R_{train,val_seen,val_unseen,test}.json
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import time
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Callable, Iterable, Sequence, TypeVar

import httpx

from pp_r2r._version import __version__
from pp_r2r.errors import ChecksumMismatch, DownloadError, OutputError, PPR2RError

__all__ = [
    "SIMULATOR_COMMIT",
    "CONNECTIVITY_URL",
    "R2R_URLS",
    "DATASETS",
    "RemoteFile",
    "DownloadReport",
    "parse_checksums",
    "load_checksums",
    "remote_files",
    "file_sha256",
    "fetch_file",
    "download_data",
]

T = TypeVar("T")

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

#: Dataset name -> (folder under the target directory, checksum list in ``pp_r2r/checksums``).
DATASETS = {
    "connectivity": ("connectivity", "connectivity.sha256"),
    "r2r": ("R2R", "R2R.sha256"),
}

# Statuses worth another try: the server is busy or briefly broken, not the address wrong.
_RETRY_STATUS = frozenset({408, 425, 429, 500, 502, 503, 504})
_CHUNK = 1 << 16
_LAYOUT = "connectivity/{scan}_connectivity.json and R2R/R2R_{split}.json"


@dataclass(frozen=True)
class RemoteFile:
    """One file to fetch: where it goes (``path``, relative, POSIX), its address and SHA-256."""

    dataset: str
    path: str
    url: str
    sha256: str


@dataclass
class DownloadReport:
    """What one :func:`download_data` run did, file by file."""

    directory: Path
    fetched: list[RemoteFile] = field(default_factory=list)
    skipped: list[RemoteFile] = field(default_factory=list)
    failed: list[tuple[RemoteFile, PPR2RError]] = field(default_factory=list)

    def summary(self) -> str:
        """One line, e.g. ``data: 94 fetched, 1 skipped (already verified), 0 failed``."""
        return (
            f"{self.directory}: {len(self.fetched)} fetched, "
            f"{len(self.skipped)} skipped (already verified), {len(self.failed)} failed"
        )


class _Retryable(Exception):
    """A failed try that another try may fix; ``str`` says what happened."""


def _identity(iterable: Iterable[T], label: str) -> Iterable[T]:
    return iterable


def parse_checksums(text: str, source: str = "<checksums>") -> dict[str, str]:
    """File name -> SHA-256 from ``sha256sum`` output (``HEX  NAME`` or ``HEX *NAME`` lines).

    Raises
    ------
    ValueError
        A line that is not of that form, naming ``source`` and the line number.

    Examples
    --------
    >>> parse_checksums("ab" * 32 + "  scans.txt\\n")
    {'scans.txt': 'abababababababababababababababababababababababababababababababab'}
    """
    sums = {}
    for n, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        m = re.fullmatch(r"([0-9a-fA-F]{64}) [ *](\S.*)", line)
        if m is None:
            raise ValueError(f"{source}: line {n}: not a 'SHA256  NAME' line: {line!r}")
        sums[m.group(2)] = m.group(1).lower()
    return sums


def load_checksums(dataset: str) -> dict[str, str]:
    """The shipped SHA-256 list of ``dataset`` (``"connectivity"`` or ``"r2r"``): name -> hex.

    >>> len(load_checksums("connectivity")), sorted(load_checksums("r2r"))[0]
    (91, 'R2R_test.json')
    """
    _, listing = DATASETS[dataset]
    resource = resources.files("pp_r2r").joinpath("checksums", listing)
    return parse_checksums(resource.read_text(encoding="utf-8"), f"pp_r2r/checksums/{listing}")


def remote_files(
    datasets: Sequence[str] = ("connectivity", "r2r"), *, mirror: str | None = None
) -> list[RemoteFile]:
    """The files of ``datasets``, in path order, at the original addresses or under ``mirror``.

    Parameters
    ----------
    datasets : sequence of {"connectivity", "r2r"}
    mirror : str, optional
        A base URL serving the same relative layout as the target folder
        (``MIRROR/connectivity/...``, ``MIRROR/R2R/...``), used instead of the original addresses.

    Raises
    ------
    ValueError
        An unknown dataset name.

    Examples
    --------
    >>> [f.url for f in remote_files(["r2r"], mirror="http://127.0.0.1:8000/pp/")][:1]
    ['http://127.0.0.1:8000/pp/R2R/R2R_test.json']
    >>> first = remote_files(["connectivity"])[0]
    >>> first.path, first.url == CONNECTIVITY_URL.format(name="17DRP5sb8fy_connectivity.json")
    ('connectivity/17DRP5sb8fy_connectivity.json', True)
    """
    files = []
    for dataset in dict.fromkeys(datasets):
        if dataset not in DATASETS:
            raise ValueError(f"unknown dataset {dataset!r}: expected one of {sorted(DATASETS)}")
        folder, _ = DATASETS[dataset]
        for name, sha in load_checksums(dataset).items():
            path = f"{folder}/{name}"
            if mirror is not None:
                url = f"{mirror.rstrip('/')}/{path}"
            elif dataset == "connectivity":
                url = CONNECTIVITY_URL.format(name=name)
            else:
                url = R2R_URLS[name]
            files.append(RemoteFile(dataset, path, url, sha))
    return sorted(files, key=lambda f: f.path)


def file_sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of the file at ``path``, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(_CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


def _remedy(remote: RemoteFile, dest: Path) -> str:
    return (
        f"pass --mirror URL (a base URL serving {_LAYOUT}), "
        f"or place the file by hand at {dest} (SHA-256 {remote.sha256}) and run again"
    )


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # not possible everywhere (Windows); the rename is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _try_once(client: httpx.Client, remote: RemoteFile, dest: Path, timeout: float) -> Path:
    """One GET into a temporary file next to ``dest``; returns it only if its SHA-256 is right."""
    try:
        with client.stream("GET", remote.url) as response:
            if response.status_code != 200:
                status = f"{response.status_code} {response.reason_phrase}".strip()
                if response.status_code in _RETRY_STATUS:
                    raise _Retryable(f"{remote.url} answered {status}")
                raise DownloadError(
                    f"{remote.path}: {remote.url} answered {status} - "
                    f"the address may have moved: {_remedy(remote, dest)}"
                )
            fd, tmp_name = tempfile.mkstemp(
                dir=dest.parent, prefix=f".{dest.name}.", suffix=".part"
            )
            tmp = Path(tmp_name)
            try:
                h = hashlib.sha256()
                head = b""
                with os.fdopen(fd, "wb") as out:
                    for chunk in response.iter_bytes(_CHUNK):
                        if not head:
                            head = chunk[:64]
                        h.update(chunk)
                        out.write(chunk)
                    out.flush()
                    os.fsync(out.fileno())
                got = h.hexdigest()
                if got != remote.sha256:
                    looks = " (it looks like an HTML page, not the file)" if _is_html(head) else ""
                    raise ChecksumMismatch(
                        f"{remote.path}: {remote.url} sent a file with SHA-256 {got}{looks}, "
                        f"expected {remote.sha256}; not kept - the address may have moved or "
                        f"serve another version: {_remedy(remote, dest)}"
                    )
            except BaseException:
                tmp.unlink(missing_ok=True)
                raise
            return tmp
    except (httpx.TooManyRedirects, httpx.UnsupportedProtocol, httpx.InvalidURL) as err:
        raise DownloadError(
            f"{remote.path}: cannot fetch {remote.url}: {err} - {_remedy(remote, dest)}"
        ) from err
    except httpx.TimeoutException as err:
        raise _Retryable(f"no answer from {remote.url} within {timeout:g} s") from err
    except httpx.RequestError as err:
        raise _Retryable(f"cannot fetch {remote.url}: {err or type(err).__name__}") from err


def _is_html(head: bytes) -> bool:
    return head.lstrip()[:15].lower().startswith((b"<!doctype html", b"<html"))


def fetch_file(
    remote: RemoteFile,
    directory: str | os.PathLike,
    client: httpx.Client,
    *,
    timeout: float = 30.0,
    retries: int = 3,
    backoff: float = 1.0,
) -> bool:
    """Make ``directory / remote.path`` the verified file, fetching it unless it already is.

    Parameters
    ----------
    remote : RemoteFile
    directory : path
        The target folder (``remote.path`` is relative to it).
    client : httpx.Client
        The client to fetch with; its timeout should be ``timeout``.
    timeout : float
        Seconds the client waits; only used in messages.
    retries : int
        Further tries after a timeout, a dropped connection or a 408/429/5xx answer.
    backoff : float
        Seconds before the first retry, doubled before each next one (0: no wait).

    Returns
    -------
    bool
        True if the file was fetched, False if it was already present and verified.

    Raises
    ------
    DownloadError
        An error status (404: the address has moved), or every try timed out or failed.
    ChecksumMismatch
        The bytes received are not the known-good file; nothing is kept.
    OutputError
        The file cannot be written.
    """
    dest = Path(directory, *remote.path.split("/"))
    try:
        if dest.is_file() and file_sha256(dest) == remote.sha256:
            return False
        dest.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"{remote.path}: cannot use {dest}: {err}") from err
    attempts = retries + 1
    for attempt in range(attempts):
        try:
            tmp = _try_once(client, remote, dest, timeout)
            break
        except _Retryable as err:
            last = err
            if attempt + 1 < attempts and backoff > 0:
                time.sleep(backoff * 2**attempt)
        except OSError as err:
            raise OutputError(f"{remote.path}: cannot write into {dest.parent}: {err}") from err
    else:
        tries = f"{attempts} tries" if attempts > 1 else "1 try"
        raise DownloadError(
            f"{remote.path}: {last} ({tries}) - check the network or pass a larger --timeout; "
            f"if the address is down or has moved, {_remedy(remote, dest)}"
        ) from last.__cause__
    try:
        os.replace(tmp, dest)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"{remote.path}: cannot write {dest}: {err}") from err
    _fsync_dir(dest.parent)
    return True


def download_data(
    directory: str | os.PathLike = "data",
    datasets: Sequence[str] = ("connectivity", "r2r"),
    *,
    mirror: str | None = None,
    timeout: float = 30.0,
    retries: int = 3,
    backoff: float = 1.0,
    progress: Callable[[Iterable[T], str], Iterable[T]] = _identity,
) -> DownloadReport:
    """Fetch the connectivity graphs and/or R2R splits into ``directory``, verified by SHA-256.

    Every file is tried, even after another one failed; files already present and verified are
    skipped, so running again after an interruption or a failure fetches only what is missing or
    bad. Files are written atomically and kept only if their SHA-256 is the known-good one.

    Parameters
    ----------
    directory : path
        Target folder; receives ``connectivity/`` and ``R2R/`` (the layout ``build`` reads).
    datasets : sequence of {"connectivity", "r2r"}
        What to fetch (default both).
    mirror : str, optional
        Base URL serving the same layout (``MIRROR/connectivity/...``, ``MIRROR/R2R/...``),
        used instead of the original addresses.
    timeout : float
        Seconds to wait to connect and for each read before a try counts as failed.
    retries : int
        Further tries per file after a timeout, a dropped connection or a 408/429/5xx answer.
    backoff : float
        Seconds before the first retry, doubled before each next one (0: no wait).
    progress : callable
        ``progress(iterable, label)`` wraps the loop over files (the CLI passes a progress bar).

    Returns
    -------
    DownloadReport
        The files fetched and skipped (none failed).

    Raises
    ------
    DownloadError
        Some files failed (its ``report`` lists them with their errors: :class:`DownloadError`
        for an error status or timeout, :class:`ChecksumMismatch` for wrong bytes). Its message
        names each file, its URL and what to do.
    OutputError
        ``directory`` cannot be created.
    ValueError
        An unknown dataset name.
    """
    files = remote_files(datasets, mirror=mirror)
    report = DownloadReport(Path(directory))
    try:
        report.directory.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create {directory}: {err} - pass another folder") from err
    headers = {"User-Agent": f"pp-r2r/{__version__}"}
    with httpx.Client(timeout=timeout, follow_redirects=True, headers=headers) as client:
        for remote in progress(files, "downloading"):
            try:
                fetched = fetch_file(
                    remote, directory, client, timeout=timeout, retries=retries, backoff=backoff
                )
            except PPR2RError as err:
                report.failed.append((remote, err))
            else:
                (report.fetched if fetched else report.skipped).append(remote)
    if report.failed:
        lines = "\n".join(f"  {err}" for _, err in report.failed)
        raise DownloadError(
            f"{len(report.failed)} of {len(files)} files not downloaded into {directory}:\n{lines}",
            report,
        )
    return report
