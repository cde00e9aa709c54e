"""One ``pp-r2r download`` run: every file of the datasets asked for, a report, one summary."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Sequence

from pp_r2r.download.fetch import (HostUnreachable, Outcome, TooSlowError, Unanswered, fetch_file,
                                   host_key)
from pp_r2r.download.stream import Pace
from pp_r2r.download.fetch import make_client
from pp_r2r.download.sources import DEFAULT_DATASETS, Mirror, RemoteFile, parse_mirror
from pp_r2r.download.sources import remote_files
from pp_r2r.errors import DownloadError, OutputError, PPR2RError

__all__ = ["Progress", "DownloadReport", "download_data"]


class Progress:
    """What :func:`download_data` reports as it goes; this one shows nothing (the CLI's draws a
    bar on a terminal). ``update`` may get a negative number: the bytes of a failed try."""

    def start(self, files: int, total_bytes: int) -> None:
        """Before the first file: how many files, and the bytes of those with a known size."""

    def update(self, nbytes: int) -> None:
        """Bytes received, or accounted for (a file skipped or failed counts its size)."""

    def finish(self) -> None:
        """After the last file, or when the run stops."""


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


@dataclass
class DownloadReport:
    """What one :func:`download_data` run did, file by file."""

    directory: Path
    fetched: list[RemoteFile] = field(default_factory=list)
    """Fetched and verified."""
    skipped: list[RemoteFile] = field(default_factory=list)
    """Already there and verified."""
    failed: list[tuple[RemoteFile, PPR2RError]] = field(default_factory=list)
    unverified: list[Outcome] = field(default_factory=list)
    """Fetched, or kept, without a known SHA-256 (only with ``unverified=True``)."""
    held_back: list[RemoteFile] = field(default_factory=list)
    """Not fetched: no SHA-256 is known for them and ``unverified`` was not asked for."""

    def summary(self) -> str:
        """One line, e.g. ``data: 94 fetched, 1 skipped (already verified), 0 failed``."""
        line = (
            f"{self.directory}: {len(self.fetched)} fetched, "
            f"{len(self.skipped)} skipped (already verified), {len(self.failed)} failed"
        )
        if self.unverified:
            line += f", {len(self.unverified)} unverified (no known SHA-256)"
        if self.held_back:
            line += f", {len(self.held_back)} not fetched (no known SHA-256)"
        return line

    def notes(self) -> list[str]:
        """A line per file kept unverified (its size and SHA-256), and one for those held back."""
        lines = [
            f"{o.remote.path}: {'fetched' if o.fetched else 'already there'}, unverified "
            f"(no known SHA-256): {o.size} bytes, SHA-256 {o.sha256}"
            for o in self.unverified
        ]
        if self.held_back:
            names = ", ".join(f.path for f in self.held_back)
            lines.append(
                f"{names}: not fetched, no SHA-256 is known for "
                f"{'it' if len(self.held_back) == 1 else 'them'} - pass --unverified to fetch "
                "them anyway (they are reported as unverified, with the SHA-256 received)"
            )
        return lines

    def failure_message(self) -> str:
        """The failures: one line per unreachable host and per other failed file, then what to
        do (the message of the :class:`DownloadError` that :func:`download_data` raises)."""
        done = len(self.fetched) + len(self.skipped) + len(self.unverified)
        lines = [
            f"{len(self.failed)} of {len(self.failed) + done} files not downloaded into "
            f"{self.directory}:"
        ]
        entries: list[str | list] = []  # a line, or [HostUnreachable, files...]
        groups: dict[int, list] = {}
        for remote, err in self.failed:
            if not isinstance(err, HostUnreachable):
                entries.append(f"  {err}")
                continue
            if id(err) not in groups:
                groups[id(err)] = [err]
                entries.append(groups[id(err)])
            groups[id(err)].append(remote)
        for entry in entries:
            if isinstance(entry, str):
                lines.append(entry)
                continue
            err, files = entry[0], entry[1:]
            folders = ", ".join(dict.fromkeys(f.path.rpartition("/")[0] + "/" for f in files))
            lines.append(f"  {err}: {_plural(len(files), 'file')} for {folders}")
        return "\n".join([*lines, self._remedy()])

    def _remedy(self) -> str:
        errors = [err for _, err in self.failed]
        leads = []
        if any(isinstance(e, HostUnreachable) for e in errors):
            leads.append("check the network")
        if any(isinstance(e, Unanswered) for e in errors):
            leads.append("try again later or pass a larger --timeout")
        if any(isinstance(e, TooSlowError) for e in errors):
            leads.append("try again later, or pass a larger --deadline or a smaller --min-rate")
        if any(not isinstance(e, (HostUnreachable, Unanswered, TooSlowError)) for e in errors):
            leads.append("the address may have moved or serve another file")
        checksums = resources.files("pp_r2r").joinpath("checksums")
        return (
            f"What to do: {'; '.join(leads)}; or pass --mirror with a copy in the same layout "
            "(a URL, or file:///PATH for a folder); or place the files by hand under "
            f"{self.directory} as listed (names, sizes and SHA-256 in {checksums}) and run again."
        )

    def add(self, outcome: Outcome) -> None:
        if not outcome.remote.verified:
            self.unverified.append(outcome)
        else:
            (self.fetched if outcome.fetched else self.skipped).append(outcome.remote)


def _check_places(directory: Path, mirror: Mirror | None) -> None:
    if directory.exists() and not directory.is_dir():
        raise OutputError(f"cannot create {directory}: it is a file - pass another folder")
    if mirror is not None and mirror.folder is not None and not mirror.folder.is_dir():
        raise DownloadError(
            f"the mirror folder {mirror.folder} is not there (--mirror {mirror.url}) - pass "
            "file:///PATH of a folder holding connectivity/, R2R/ or NDH/"
        )


def download_data(
    directory: str | os.PathLike = "data",
    datasets: Sequence[str] = DEFAULT_DATASETS,
    *,
    mirror: str | None = None,
    timeout: float = 30.0,
    retries: int = 3,
    backoff: float = 1.0,
    unverified: bool = False,
    progress: Progress | None = None,
    pace: Pace | None = None,
) -> DownloadReport:
    """Fetch the connectivity graphs, R2R and/or NDH splits into ``directory``, verified.

    Every file is tried, even after another one failed, except that once a host cannot be
    reached (its name does not resolve, it refuses connections) no other file is asked of it:
    without a network the run ends in seconds with one line per host. Files already present
    and verified are skipped, so running again after an interruption or a failure fetches only
    what is missing or bad. Files are written atomically and kept only if their size and
    SHA-256 are the known-good ones; nothing is left of a file that failed, nor any folder
    made for it.

    Parameters
    ----------
    directory : path
        Target folder; receives ``connectivity/``, ``R2R/``, ``NDH/`` (the layout ``build``
        reads).
    datasets : sequence of {"connectivity", "r2r", "ndh"}
        What to fetch (default the connectivity graphs and R2R).
    mirror : str, optional
        Base URL (``http``, ``https``, or ``file:///`` for a folder) holding the same layout
        (``MIRROR/connectivity/...``, ``MIRROR/R2R/...``), used instead of the original
        addresses.
    timeout : float
        Seconds to wait for each read before a try counts as failed (connecting: at most
        :data:`~pp_r2r.download.fetch.CONNECT_TIMEOUT`).
    retries : int
        Further tries per file after a read timeout, a dropped connection or a 408/429/5xx.
    backoff : float
        Seconds before the first retry, doubled before each next one (0: no wait).
    unverified : bool
        Also fetch the files whose SHA-256 is not known (NDH train and test); they are reported
        in ``report.unverified``. Otherwise they are listed in ``report.held_back``.
    progress : Progress, optional
        Told of the files and bytes as they go (the CLI passes a bar).
    pace : Pace, optional
        The deadline per file and the minimum rate (:class:`~pp_r2r.download.stream.Pace`:
        by default 900 s and 1024 bytes/s after 30 s); a file that misses them fails.

    Returns
    -------
    DownloadReport
        The files fetched, skipped, unverified and held back (none failed).

    Raises
    ------
    DownloadError
        Some files failed (its ``report`` lists them with their errors); the message has one
        line per unreachable host and per other failed file, then what to do. Also: a
        ``file:`` mirror folder that is not there.
    OutputError
        ``directory`` is a file, or a file cannot be written there (the run stops).
    ValueError
        An unknown dataset name, or a mirror that is not an http(s) or file URL.
    """
    parsed = parse_mirror(mirror) if mirror is not None else None
    files = remote_files(datasets, mirror=parsed)
    report = DownloadReport(Path(directory))
    _check_places(report.directory, parsed)
    wanted = [f for f in files if f.verified or unverified]
    report.held_back = [f for f in files if not (f.verified or unverified)]
    progress = progress or Progress()
    progress.start(len(wanted), sum(f.size or 0 for f in wanted))
    try:
        with make_client(timeout) as client:
            _fetch_all(client, wanted, report, progress, (timeout, retries, backoff), pace)
    finally:
        progress.finish()
    if report.failed:
        raise DownloadError(report.failure_message(), report)
    return report


def _fetch_all(client, files, report, progress, tries: tuple, pace: Pace | None) -> None:
    timeout, retries, backoff = tries
    down: dict[str | None, HostUnreachable] = {}
    for remote in files:
        host = host_key(remote.url)
        counted = 0

        def count(n: int) -> None:
            nonlocal counted
            counted += n
            progress.update(n)

        try:
            if host in down:
                raise down[host]
            report.add(fetch_file(remote, report.directory, client, timeout=timeout,
                                  retries=retries, backoff=backoff, on_bytes=count,
                                  pace=pace))
        except HostUnreachable as err:
            down.setdefault(host, err)
            report.failed.append((remote, down[host]))
        except OutputError:
            raise
        except PPR2RError as err:
            report.failed.append((remote, err))
        finally:
            progress.update((remote.size or counted) - counted)
