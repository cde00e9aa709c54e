"""Fetch one file, refusing any answer that is not the file asked for.

Over HTTP(S) (one :func:`make_client` for a run: timeouts per phase, redirects followed with a
check of each hop, ``Accept-Encoding: identity`` so that ``Content-Length`` is the file's size)
or from a mirror folder on disk. Before a byte is kept, the answer is refused if

* it is an error status, or a redirect to another scheme (only ``http`` -> ``https`` is
  followed: never ``https`` -> ``http``, ``file:``, ``ftp:``...), or more than
  :data:`MAX_REDIRECTS` of them;
* it is a web page (``Content-Type: text/html``, or a body that starts as one);
* it names a file (``Content-Disposition``) that is not a plain file name
  (:func:`pp_r2r.io.names.check_name`): the file is written where the checksum list puts it,
  never under a name from the answer, and an answer that tries another is not trusted;
* it announces another size than the known file's (``Content-Length``, or the size of a file in
  a mirror folder, which must be a regular file inside that folder), or sends more bytes than
  that size: reading stops at the first byte past it (:data:`UNVERIFIED_MAX_BYTES` where no
  size is known);
* its bytes, once all received, have another size or SHA-256 than the known file;
* it is sent under more than one content encoding, or one other than gzip and deflate: the
  body is read raw and decoded here, a block at a time, so the cap above holds for the decoded
  bytes (:mod:`pp_r2r.download.stream`);
* it does not arrive within the deadline per file, or comes slower than the minimum rate
  (:class:`~pp_r2r.download.stream.Pace`): given up on, not retried.

The bytes go to a hidden temporary file in the target folder, ``.NAME.pidPID.XXXX.part`` (``PID``:
the writer's process id), which is renamed into place only once they passed every check; on
any failure (Ctrl-C included) the temporary file is deleted, and so are the folders created for
it if they stayed empty. A ``.part`` file whose writer is gone (a run killed with SIGKILL) is
removed by the next fetch into the same folder.
"""

from __future__ import annotations

import hashlib
import os
import socket
import stat
import tempfile
import time
from dataclasses import dataclass
from email.message import Message
from pathlib import Path
from typing import Callable, Iterable, Iterator

import httpx

from pp_r2r._version import __version__
from pp_r2r.download.place import Folders, fsync_dir
from pp_r2r.download.sources import RemoteFile
from pp_r2r.download.stream import (BadEncoding, Pace, TooSlow, Watch, check_layers, deadline_guard,
                                    decoded, encoding_layers)
from pp_r2r.errors import ChecksumMismatch, DownloadError, OutputError
from pp_r2r.io.files import remove_dead_leftovers, writer_tag
from pp_r2r.io.jsonio import file_sha256
from pp_r2r.io.names import check_name, inside

__all__ = [
    "CONNECT_TIMEOUT",
    "MAX_REDIRECTS",
    "UNVERIFIED_MAX_BYTES",
    "HostUnreachable",
    "Unanswered",
    "TooSlowError",
    "Outcome",
    "redirect_problem",
    "host_key",
    "make_client",
    "fetch_file",
]

CONNECT_TIMEOUT = 10.0
"""Seconds to connect (TCP and TLS) at most, whatever ``timeout`` is: a host that takes longer
counts as unreachable."""
MAX_REDIRECTS = 10
UNVERIFIED_MAX_BYTES = 1 << 28
"""The most bytes kept of a file without a known size (256 MiB; every NDH split is far less)."""

# Statuses worth another try: the server is busy or briefly broken, not the address wrong.
_RETRY_STATUS = frozenset({408, 425, 429, 500, 502, 503, 504})
_CHUNK = 1 << 16
_WEB_PAGE = ("text/html", "application/xhtml+xml")


class HostUnreachable(DownloadError):
    """A host cannot be reached at all: its name does not resolve, it refuses the connection,
    or none is made within :data:`CONNECT_TIMEOUT`. Not retried; ``download_data`` tries no
    other file from that host."""

    def __init__(self, host: str, why: str):
        super().__init__(f"cannot reach {host} ({why})")
        self.host = host
        self.why = why


class Unanswered(DownloadError):
    """Every try timed out, broke off or got a busy answer (408, 429, 5xx)."""


class TooSlowError(DownloadError):
    """A file was not received within its deadline, or came slower than the minimum rate
    (:class:`~pp_r2r.download.stream.Pace`); not tried again."""


class _Retryable(Exception):
    """A failed try that another try may fix; ``str`` says what happened."""


class _Refused(Exception):
    """An answer refused before or while reading it (``str``: why, after the URL)."""


class _NotTheFile(Exception):
    """Bytes whose size or SHA-256 is not the known file's (``str``: how, after the URL)."""


@dataclass(frozen=True)
class Outcome:
    """What :func:`fetch_file` did: ``fetched`` is False if the file was already there (verified,
    or kept unverified where no checksum is known); ``size`` and ``sha256`` are the file's."""

    remote: RemoteFile
    fetched: bool
    size: int
    sha256: str


def redirect_problem(source: str, target: str) -> str | None:
    """Why a redirect from scheme ``source`` to scheme ``target`` is refused, or ``None``.

    Only the same scheme and the upgrade from ``http`` to ``https`` are followed.

    >>> redirect_problem("https", "https") is None, redirect_problem("http", "https") is None
    (True, True)
    >>> redirect_problem("https", "http"), redirect_problem("http", "file")
    ('a redirect from https to http is refused', 'a redirect from http to file is refused')
    """
    if target == source or (source, target) == ("http", "https"):
        return None
    return f"a redirect from {source} to {target or 'no scheme'} is refused"


def host_key(url: str) -> str | None:
    """The host (and port, when given) of an ``http(s)`` address; ``None`` for a ``file:`` one.

    >>> host_key("https://www.dropbox.com/s/x?dl=1"), host_key("http://127.0.0.1:8000/m/")
    ('www.dropbox.com', '127.0.0.1:8000')
    >>> host_key("file:///srv/vln-data/R2R/R2R_train.json") is None
    True
    """
    parsed = httpx.URL(url)
    if parsed.scheme not in ("http", "https"):
        return None
    return f"{parsed.host}:{parsed.port}" if parsed.port else parsed.host


def _show(text: str) -> str:
    return text if len(text) <= 100 else text[:97] + "..."


def _check_hop(response: httpx.Response) -> None:
    """The client's response hook: refuse a redirect to another scheme before it is followed."""
    if not response.has_redirect_location:
        return
    location = response.headers["location"]
    try:
        target = response.request.url.join(location)
    except httpx.InvalidURL:
        raise _Refused(f"redirects to {_show(location)!r}, which is not an address") from None
    problem = redirect_problem(response.request.url.scheme, target.scheme)
    if problem is not None:
        raise _Refused(f"redirects to {_show(location)}: {problem}")


def make_client(timeout: float = 30.0, *,
                transport: httpx.BaseTransport | None = None) -> httpx.Client:
    """The HTTP client of a run: ``timeout`` seconds for each read and write, at most
    :data:`CONNECT_TIMEOUT` to connect, redirects followed with each hop checked
    (:func:`redirect_problem`), and the file's own bytes asked for (no compression).
    ``transport`` replaces the network (``httpx.MockTransport`` in tests)."""
    return httpx.Client(
        transport=transport,
        timeout=httpx.Timeout(timeout, connect=min(timeout, CONNECT_TIMEOUT)),
        follow_redirects=True,
        max_redirects=MAX_REDIRECTS,
        headers={"User-Agent": f"pp-r2r/{__version__}", "Accept-Encoding": "identity"},
        event_hooks={"response": [_check_hop]},
    )


def _disposition_name(value: str) -> str | None:
    message = Message()
    message["content-disposition"] = value
    return message.get_filename()


def _check_answer(response: httpx.Response, remote: RemoteFile) -> None:
    """Refuse an answer by its status line and headers, before its body is read."""
    if response.status_code != 200:
        status = f"{response.status_code} {response.reason_phrase}".strip()
        if response.status_code in _RETRY_STATUS:
            raise _Retryable(f"{remote.url} answered {status}")
        raise _Refused(f"answered {status}")
    kind = response.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind in _WEB_PAGE:
        raise _Refused(f"answered with a web page (Content-Type: {kind}), not the file")
    disposition = response.headers.get("content-disposition")
    name = _disposition_name(disposition) if disposition else None
    if name is not None:
        check_name(name, f"{remote.path}: {remote.url}: the file name in its Content-Disposition")
    encoded = response.headers.get("content-encoding", "identity").lower() != "identity"
    length = response.headers.get("content-length")
    if length is not None and not encoded:
        _check_size(int(length), remote, "announces")


def _check_size(size: int, remote: RemoteFile, verb: str) -> None:
    if remote.size is not None and size != remote.size:
        raise _NotTheFile(f"{verb} {size} bytes, the file has {remote.size}")
    if remote.size is None and size > UNVERIFIED_MAX_BYTES:
        raise _Refused(f"{verb} {size} bytes, more than the {UNVERIFIED_MAX_BYTES} kept "
                       "unverified")


def _is_html(head: bytes) -> bool:
    return head.lstrip()[:15].lower().startswith((b"<!doctype html", b"<html"))


def _receive(chunks: Iterable[bytes], remote: RemoteFile, dest: Path, folders: Folders,
             on_bytes: Callable[[int], None], watch: Watch) -> tuple[Path, int, str]:
    """Stream ``chunks`` into a temporary file next to ``dest``, capped at the known size and
    timed by ``watch``, and return it with its size and SHA-256 once they are the known
    file's."""
    cap, limit = remote.size, "the size of the file"
    if cap is None:
        cap, limit = UNVERIFIED_MAX_BYTES, "the most kept unverified"
    folders.make(dest.parent)
    fd, name = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.{writer_tag()}.",
                                suffix=".part")
    tmp, h, size, head = Path(name), hashlib.sha256(), 0, b""
    try:
        with os.fdopen(fd, "wb") as out:
            for chunk in chunks:
                if len(head) < 64:
                    head += chunk[: 64 - len(head)]
                    if _is_html(head):
                        raise _Refused("sent a web page, not the file")
                size += len(chunk)
                if size > cap:
                    raise _Refused(f"sent more than {cap} bytes, {limit}: cut off")
                h.update(chunk)
                out.write(chunk)
                on_bytes(len(chunk))
                watch.check(size)
            out.flush()
            os.fsync(out.fileno())
        _check_size(size, remote, "sent")
        if remote.sha256 is not None and h.hexdigest() != remote.sha256:
            raise _NotTheFile(f"sent a file with SHA-256 {h.hexdigest()}, expected {remote.sha256}")
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp, size, h.hexdigest()


def _why(err: httpx.ConnectError) -> str:
    cause = err.__cause__ or err.__context__
    while cause is not None and not isinstance(cause, OSError):
        cause = cause.__cause__ or cause.__context__
    if isinstance(cause, socket.gaierror):
        return "the name does not resolve"
    if isinstance(cause, ConnectionRefusedError):
        return "the connection is refused"
    return str(err) or type(err).__name__


def _host_of(err: httpx.RequestError, remote: RemoteFile) -> str:
    try:
        return host_key(str(err.request.url)) or remote.url
    except RuntimeError:  # no request attached
        return host_key(remote.url) or remote.url


def _try_http(client: httpx.Client, remote: RemoteFile, dest: Path, folders: Folders,
              timeout: float, on_bytes: Callable[[int], None],
              watch: Watch) -> tuple[Path, int, str]:
    """One GET: the raw body, its one content encoding decoded here (never by the client), each
    read waiting no longer than ``timeout`` nor past the deadline."""
    wait = watch.read_timeout(timeout)
    try:
        with deadline_guard(watch, client) as guard, client.stream(
                "GET", remote.url, extensions=guard,
                timeout=httpx.Timeout(wait, connect=min(wait, CONNECT_TIMEOUT))) as response:
            _check_answer(response, remote)
            layers = encoding_layers(response.headers.get("content-encoding"))
            check_layers(layers)
            body = decoded(_raw_body(response), layers, _CHUNK)
            return _receive(body, remote, dest, folders, on_bytes, watch)
    except BadEncoding as err:
        raise _Refused(str(err)) from None
    except httpx.TooManyRedirects:
        raise _Refused(f"redirects more than {MAX_REDIRECTS} times") from None
    except (httpx.UnsupportedProtocol, httpx.InvalidURL) as err:
        raise _Refused(f"cannot be fetched: {err}") from None
    except httpx.TimeoutException as err:
        _timed_out(err, remote, timeout, watch)
    except httpx.ConnectError as err:
        raise HostUnreachable(_host_of(err, remote), _why(err)) from None
    except httpx.ProxyError as err:
        raise HostUnreachable(_host_of(err, remote), f"through the proxy: {err}") from None
    except httpx.RequestError as err:
        if watch.expired():  # the guard hung up at the deadline
            raise TooSlow(watch.deadline_text()) from None
        raise _Retryable(f"{remote.url} broke off: {err or type(err).__name__}") from None


def _raw_body(response: httpx.Response) -> Iterator[bytes]:
    """The body's bytes as sent, not decoded, each piece as soon as it arrives (not gathered
    into blocks: a server that sends a byte at a time is timed at each byte). A response
    already held whole (one a mock transport made) has them in its stream still."""
    if response.is_stream_consumed:
        yield from response.stream
    else:
        yield from response.iter_raw()


def _timed_out(err: httpx.TimeoutException, remote: RemoteFile, timeout: float,
               watch: Watch) -> None:
    """Raise what a timeout means: the deadline passed (:class:`TooSlow`), no connection
    (:class:`HostUnreachable`), or no answer within ``timeout`` (another try may get one)."""
    if watch.expired():
        raise TooSlow(watch.deadline_text()) from None
    if isinstance(err, httpx.ConnectTimeout):
        wait = min(timeout, CONNECT_TIMEOUT)
        raise HostUnreachable(_host_of(err, remote), f"no connection within {wait:g} s") from None
    raise _Retryable(f"no answer from {remote.url} within {timeout:g} s") from None


def _read(source) -> Iterator[bytes]:
    try:
        while chunk := source.read(_CHUNK):
            yield chunk
    except OSError as err:
        raise _Refused(f"cannot be read: {err.strerror or err}") from None


def _try_folder(remote: RemoteFile, dest: Path, folders: Folders,
                on_bytes: Callable[[int], None], watch: Watch) -> tuple[Path, int, str]:
    """Copy a file from a mirror folder: a regular file inside it, of the known size."""
    where = f"{remote.path}: the mirror folder {remote.folder}"
    source = inside(remote.folder, remote.path, where, subfolders=True)
    try:  # O_NONBLOCK: a FIFO must not block the open; it is refused below
        fd = os.open(source, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise _Refused("is not there") from None
    except OSError as err:
        raise _Refused(f"cannot be read: {err.strerror or err}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            what = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise _Refused(f"is {what}, not the file")
        _check_size(info.st_size, remote, "has")
    except BaseException:
        os.close(fd)
        raise
    with os.fdopen(fd, "rb") as f:
        return _receive(_read(f), remote, dest, folders, on_bytes, watch)


def _present(remote: RemoteFile, dest: Path) -> Outcome | None:
    """The file already at ``dest`` if it is the known one (or, unverified, if there is one)."""
    try:
        if not dest.is_file():
            return None
        if remote.size is not None and dest.stat().st_size != remote.size:
            return None
        size, sha = file_sha256(dest)
    except OSError as err:
        raise OutputError(f"{remote.path}: cannot read {dest}: {err}") from err
    if remote.sha256 is None or sha == remote.sha256:
        return Outcome(remote, False, size, sha)
    return None


def _once(client, remote, dest, folders, timeout, on_bytes, watch) -> tuple[Path, int, str]:
    """One try, with every refusal turned into the error that names the file and its URL."""
    try:
        if remote.folder is not None:
            return _try_folder(remote, dest, folders, on_bytes, watch)
        return _try_http(client, remote, dest, folders, timeout, on_bytes, watch)
    except _Refused as err:
        raise DownloadError(f"{remote.path}: {remote.url} {err}") from None
    except TooSlow as err:
        raise TooSlowError(f"{remote.path}: {remote.url} {err}") from None
    except _NotTheFile as err:
        raise ChecksumMismatch(f"{remote.path}: {remote.url} {err}") from None
    except OSError as err:
        raise OutputError(f"{remote.path}: cannot write into {dest.parent}: {err}") from err


def fetch_file(
    remote: RemoteFile,
    directory: str | os.PathLike,
    client: httpx.Client | None = None,
    *,
    timeout: float = 30.0,
    retries: int = 3,
    backoff: float = 1.0,
    on_bytes: Callable[[int], None] = lambda n: None,
    pace: Pace | None = None,
) -> Outcome:
    """Make ``directory / remote.path`` the verified file, fetching it unless it already is.

    Parameters
    ----------
    remote : RemoteFile
    directory : path
        The target folder (``remote.path`` is relative to it).
    client : httpx.Client, optional
        A client from :func:`make_client` (whose hook checks each redirect); one is made for
        this file if not given.
    timeout : float
        Seconds to wait for each read (the client's; also used in messages).
    retries : int
        Further tries after a read timeout, a dropped connection or a 408/429/5xx answer.
    backoff : float
        Seconds before the first retry, doubled before each next one (0: no wait).
    on_bytes : callable
        Called with the number of bytes of each chunk received (negative: the bytes of a failed
        try, taken back before the next).
    pace : Pace, optional
        The deadline of the file (all its tries together) and the minimum rate
        (:class:`~pp_r2r.download.stream.Pace`; its defaults when not given).

    Returns
    -------
    Outcome

    Raises
    ------
    HostUnreachable
        The host cannot be reached (not retried).
    Unanswered
        Every try timed out, broke off or got a busy answer.
    DownloadError
        An error status, a refused answer (see the module's docstring), a file not received
        within the deadline or slower than the minimum rate.
    ChecksumMismatch
        The bytes are not the known-good file (size or SHA-256); nothing is kept.
    pp_r2r.io.names.UnsafeName
        A name in the answer, or a path in the mirror folder, that leads elsewhere.
    OutputError
        The file cannot be written.
    """
    dest = Path(directory, *remote.path.split("/"))
    remove_dead_leftovers(dest.parent, ".part")  # what a killed run left here
    present = _present(remote, dest)
    if present is not None:
        return present
    if client is None:
        with make_client(timeout) as own:
            return fetch_file(remote, directory, own, timeout=timeout, retries=retries,
                              backoff=backoff, on_bytes=on_bytes, pace=pace)
    folders = Folders()
    try:
        tmp, size, sha = _retrying(client, remote, dest, folders, (timeout, retries, backoff),
                                   on_bytes, (pace or Pace()).start())
        try:
            os.replace(tmp, dest)
        except OSError as err:
            tmp.unlink(missing_ok=True)
            raise OutputError(f"{remote.path}: cannot write {dest}: {err}") from err
        fsync_dir(dest.parent)
    finally:
        folders.tidy()
    return Outcome(remote, True, size, sha)


def _retrying(client, remote, dest, folders, tries: tuple, on_bytes, watch: Watch):
    timeout, retries, backoff = tries
    attempts = retries + 1
    for attempt in range(attempts):
        received = 0

        def count(n: int) -> None:
            nonlocal received
            received += n
            on_bytes(n)

        try:
            return _once(client, remote, dest, folders, timeout, count, watch)
        except _Retryable as err:
            last = err
            on_bytes(-received)
            if attempt + 1 < attempts and backoff > 0:
                time.sleep(backoff * 2**attempt)
    tries = f"{attempts} tries" if attempts > 1 else "1 try"
    raise Unanswered(f"{remote.path}: {last} ({tries})")
