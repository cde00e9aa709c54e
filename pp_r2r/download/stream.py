"""What a download reads of an answer, bounded in size and in time.

* **One content-encoding layer at most**, decoded here, not by the HTTP client: the raw bytes
  are read and inflated a block at a time (:func:`decoded`), so the decoded size is known at
  every step and the caller's cap (the known file's size) stops a small answer that would
  inflate to gigabytes. An answer with two layers (``Content-Encoding: gzip, gzip``) or one
  that is not ``gzip`` or ``deflate`` is refused before its body is read.
* **A deadline per file and a minimum rate** (:class:`Pace`): a file not received within
  ``deadline`` seconds, or received slower than ``min_rate`` bytes a second on average once
  ``grace`` seconds have passed, is given up on. The clock is a parameter, so tests drive it.
  The rate and the deadline are checked as each piece of the body arrives, and no read waits
  past the deadline; a server that answers its status line and headers a byte at a time is
  stopped too: when the deadline passes, :func:`deadline_guard` shuts the connections of the
  fetch down, so the read in progress ends.
"""

from __future__ import annotations

import contextlib
import socket
import threading
import time
import weakref
import zlib
from dataclasses import dataclass, field
from typing import Callable, Iterable, Iterator

__all__ = ["DEADLINE", "MIN_RATE", "GRACE", "Pace", "Watch", "TooSlow", "BadEncoding",
           "encoding_layers", "decoded", "deadline_guard"]

DEADLINE = 900.0
"""Seconds to receive one file, at most (``download --deadline``): R2R's largest split, 18 MB,
takes it only below 20 KB/s."""
MIN_RATE = 1024.0
"""Bytes a second, on average from the file's first request, below which a file is given up on
once :data:`GRACE` seconds have passed (``download --min-rate``)."""
GRACE = 30.0
"""Seconds before the minimum rate is enforced (a slow start, a TLS handshake)."""

_DECODERS = {"gzip": 31, "x-gzip": 31, "deflate": 47}
"""``wbits`` of :func:`zlib.decompressobj` for each content encoding decoded (``deflate``: the
zlib format, as RFC 9110 says, or gzip, which some servers send under that name)."""


class TooSlow(Exception):
    """A file took longer than its deadline, or came slower than the minimum rate."""


class BadEncoding(Exception):
    """A content encoding that is not decoded, more than one layer, or a body that is not
    valid in its encoding (``str``: what, after the URL)."""


@dataclass(frozen=True)
class Pace:
    """The time limits of one file: ``deadline`` seconds in all, ``min_rate`` bytes a second
    on average after ``grace`` seconds (0 turns the rate off); ``clock`` gives seconds."""

    deadline: float = DEADLINE
    min_rate: float = MIN_RATE
    grace: float = GRACE
    clock: Callable[[], float] = field(default=time.monotonic, compare=False)

    def start(self) -> Watch:
        """A :class:`Watch` whose time starts now."""
        return Watch(self, self.clock())


@dataclass
class Watch:
    """The clock of one file's fetch (all its tries), started by :meth:`Pace.start`."""

    pace: Pace
    started: float
    received: int = 0
    """The bytes of the file received so far (by the last :meth:`check`)."""

    def elapsed(self) -> float:
        return self.pace.clock() - self.started

    def read_timeout(self, timeout: float) -> float:
        """How long one read may wait: ``timeout``, or less where the deadline is nearer."""
        return max(0.001, min(timeout, self.pace.deadline - self.elapsed()))

    def expired(self) -> bool:
        return self.elapsed() >= self.pace.deadline

    def check(self, received: int) -> None:
        """Raise :class:`TooSlow` when the deadline passed or, after the grace period, the
        ``received`` bytes came slower than the minimum rate."""
        self.received = received
        elapsed = self.elapsed()
        if elapsed >= self.pace.deadline:
            raise TooSlow(self.deadline_text())
        rate = self.pace.min_rate
        if rate > 0 and elapsed >= self.pace.grace and received < rate * elapsed:
            raise TooSlow(f"sent {received} bytes in {elapsed:.0f} s, slower than the minimum "
                          f"rate of {rate:g} bytes/s (--min-rate): given up")

    def deadline_text(self) -> str:
        return (f"was not received within the deadline of {self.pace.deadline:g} s per file "
                f"(--deadline; {self.received} bytes came): given up")


def encoding_layers(header: str | None) -> list[str]:
    """The content codings of a ``Content-Encoding`` header, in the order applied, ``identity``
    left out.

    >>> encoding_layers("gzip"), encoding_layers("gzip, gzip"), encoding_layers(None)
    (['gzip'], ['gzip', 'gzip'], [])
    """
    if not header:
        return []
    return [c for c in (part.strip().lower() for part in header.split(","))
            if c and c != "identity"]


def check_layers(layers: list[str]) -> None:
    """Refuse more than one layer, or one that is not decoded (:class:`BadEncoding`)."""
    if len(layers) > 1:
        raise BadEncoding(f"sends its file under {len(layers)} content encodings "
                          f"({', '.join(layers)}): at most one is decoded")
    if layers and layers[0] not in _DECODERS:
        raise BadEncoding(f"sends its file encoded as {layers[0]!r}, which is not decoded "
                          "(gzip and deflate are)")


def decoded(raw: Iterable[bytes], layers: list[str], block: int = 1 << 16) -> Iterator[bytes]:
    """The body's bytes with its one content encoding undone, in pieces of at most ``block``
    bytes: however far the data inflate, no piece is larger, so the caller's cap on the total
    stops them. ``raw`` itself when there is no encoding."""
    check_layers(layers)
    if not layers:
        yield from raw
        return
    d = zlib.decompressobj(wbits=_DECODERS[layers[0]])
    try:
        for chunk in raw:
            data = chunk
            while True:  # until this chunk is used up and nothing is pending
                if d.eof:
                    if data or d.unused_data:
                        raise BadEncoding(f"sends bytes after the end of its {layers[0]} data")
                    break
                piece = d.decompress(data, block)
                if piece:
                    yield piece
                data = d.unconsumed_tail
                if not data and not piece:
                    break
        if not d.eof:
            raise BadEncoding(f"sends {layers[0]} data cut short")
    except zlib.error as err:
        raise BadEncoding(f"sends a body that is not valid {layers[0]} ({err})") from None


_STREAMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""The network streams each HTTP client opened (a client is used for one file at a time)."""
_OPENED = ("connection.connect_tcp.complete", "connection.start_tls.complete")


@contextlib.contextmanager
def deadline_guard(watch: Watch, client) -> Iterator[dict]:
    """The request ``extensions`` of one try of a fetch (an httpcore ``trace`` that records
    the connections the client opens), and a timer that shuts every connection the client has
    opened down when the file's deadline passes: a read in progress then ends (the server hung
    up, as the client sees it), even one that keeps getting a byte at a time of headers."""
    streams = _STREAMS.setdefault(client, [])

    def trace(event: str, info: dict) -> None:
        if event in _OPENED and info.get("return_value") is not None:
            streams.append(info["return_value"])

    def cut() -> None:
        for stream in list(streams):
            with contextlib.suppress(OSError, AttributeError, ValueError):
                stream.get_extra_info("socket").shutdown(socket.SHUT_RDWR)

    left = watch.pace.deadline - watch.elapsed()
    timer = threading.Timer(max(0.0, min(left, 10.0**7)), cut)
    timer.daemon = True
    timer.start()
    try:
        yield {"trace": trace}
    finally:
        timer.cancel()
