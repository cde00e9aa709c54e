"""``download`` against answers that inflate, stall or crawl, and after a run killed mid-file
(issue 27). A local HTTP server on 127.0.0.1, started and stopped by each test, answers one
file as the test says; no other address is contacted.

Nothing here depends on timing: a stall is met by a server that never sends (the deadline is
then the only way out), a crawl by a clock the test drives (:class:`pp_r2r.download.Pace`), and
the assertions are on the error and on what is left on disk, not on how long it took.
"""

from __future__ import annotations

import contextlib
import gzip
import hashlib
import http.server
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from pp_r2r.cli import cli
from pp_r2r.download import Pace, RemoteFile, fetch_file, make_client
from pp_r2r.download.stream import decoded
from pp_r2r.errors import DownloadError
from test_download import no_proxy  # noqa: F401 (an autouse fixture: no proxy for 127.0.0.1)

BODY = b'[{"path_id": 1, "scan": "house"}]\n' * 400  # 13,600 bytes


class Server:
    """Answers every GET with ``answer(handler)``; ``hold`` keeps a stalling answer waiting
    until the server stops; ``requests`` counts the GETs."""

    def __init__(self, answer):
        self.hold = threading.Event()
        self.requests = 0
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_GET(self):
                server.requests += 1
                try:
                    answer(self, server)
                except (BrokenPipeError, ConnectionResetError):
                    pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/R2R/R2R_x.json"
        self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.05,),
                                       daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.hold.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join()


def _sends(body: bytes, encoding: str | None = None, length: bool = True):
    def answer(h, server):
        h.send_response(200)
        if encoding:
            h.send_header("Content-Encoding", encoding)
        if length:
            h.send_header("Content-Length", str(len(body)))
        h.end_headers()
        h.wfile.write(body)

    return answer


def _fetch(server: Server, to: Path, body: bytes = BODY, **kw):
    remote = RemoteFile("r2r", "R2R/R2R_x.json", server.url, hashlib.sha256(body).hexdigest(),
                        len(body))
    with make_client(5) as client:
        return fetch_file(remote, to, client, backoff=0, retries=kw.pop("retries", 2), **kw)


def _left(to: Path) -> list[str]:
    return sorted(str(p.relative_to(to)) for p in to.rglob("*"))


# --- content encodings ---


def test_one_gzip_layer_is_decoded(tmp_path):
    with Server(_sends(gzip.compress(BODY), "gzip")) as s:
        outcome = _fetch(s, tmp_path)
    assert outcome.fetched and (tmp_path / "R2R" / "R2R_x.json").read_bytes() == BODY


@pytest.mark.parametrize("encoding", ["gzip, gzip", "gzip,deflate", "br", "compress"])
def test_two_layers_or_an_unknown_one_are_refused(tmp_path, encoding):
    body = gzip.compress(gzip.compress(BODY))
    with Server(_sends(body, encoding)) as s:
        with pytest.raises(DownloadError, match="content encoding|is not decoded") as err:
            _fetch(s, tmp_path)
        assert s.requests == 1  # refused, not retried
    assert "\n" not in str(err.value) and s.url in str(err.value)
    assert _left(tmp_path) == []


def test_an_answer_that_inflates_past_the_file_is_cut_off(tmp_path):
    """65 KB of gzip that would inflate to 64 MiB: stopped one block past the known size."""
    bomb = gzip.compress(bytes(64 << 20), compresslevel=9)
    assert len(bomb) < 100_000
    with Server(_sends(bomb, "gzip")) as s:
        with pytest.raises(DownloadError, match=f"sent more than {len(BODY)} bytes"):
            _fetch(s, tmp_path)
    assert _left(tmp_path) == []


def test_decoding_hands_out_bounded_pieces():
    """However far a body inflates, no piece :func:`decoded` yields is larger than a block."""
    bomb = gzip.compress(bytes(8 << 20))
    sizes = [len(p) for p in decoded([bomb], ["gzip"], block=1 << 16)]
    assert sum(sizes) == 8 << 20 and max(sizes) == 1 << 16


def test_bytes_after_the_gzip_data_are_refused(tmp_path):
    with Server(_sends(gzip.compress(BODY) + b"trailing", "gzip")) as s:
        with pytest.raises(DownloadError, match="after the end of its gzip data"):
            _fetch(s, tmp_path)


# --- the deadline and the minimum rate ---


def _headers_then_nothing(h, server):
    h.send_response(200)
    h.send_header("Content-Length", str(len(BODY)))
    h.end_headers()
    h.wfile.flush()
    server.hold.wait()


def _nothing_at_all(h, server):
    server.hold.wait()


@pytest.mark.parametrize("answer", [_headers_then_nothing, _nothing_at_all])
def test_a_server_that_never_sends_meets_the_deadline(tmp_path, answer):
    """``--timeout`` is per read; the deadline bounds the file: no read waits past it, and the
    file is given up on without another try."""
    with Server(answer) as s:
        with pytest.raises(DownloadError) as err:
            _fetch(s, tmp_path, pace=Pace(deadline=0.5), retries=3)
        assert s.requests == 1
    assert str(err.value) == (f"R2R/R2R_x.json: {s.url} was not received within the deadline "
                              "of 0.5 s per file (--deadline; 0 bytes came): given up")
    assert _left(tmp_path) == []


class Clock:
    """A clock that moves ``step`` seconds each time it is read."""

    def __init__(self, step: float):
        self.now, self.step = 0.0, step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def test_a_file_slower_than_the_minimum_rate_is_given_up(tmp_path):
    with Server(_sends(BODY)) as s:
        with pytest.raises(DownloadError, match=r"slower than the minimum rate of 1024 "
                                                r"bytes/s \(--min-rate\): given up"):
            _fetch(s, tmp_path, pace=Pace(deadline=10**9, min_rate=1024, grace=30,
                                          clock=Clock(60.0)))
    assert _left(tmp_path) == []


def test_within_the_grace_period_a_slow_start_is_allowed(tmp_path):
    with Server(_sends(BODY)) as s:
        outcome = _fetch(s, tmp_path, pace=Pace(deadline=10**9, min_rate=10**9, grace=10**6,
                                                clock=Clock(1.0)))
    assert outcome.fetched


def test_a_file_past_its_deadline_between_chunks_is_given_up(tmp_path):
    with Server(_sends(BODY)) as s:
        with pytest.raises(DownloadError, match=r"deadline of 100 s per file \(--deadline; "
                                                rf"{len(BODY)} bytes came\)"):
            _fetch(s, tmp_path, pace=Pace(deadline=100, min_rate=0, clock=Clock(60.0)))


def test_the_help_states_the_deadline_and_the_minimum_rate():
    out = CliRunner().invoke(cli, ["download", "--help"], terminal_width=200).output
    deadline = out[out.index("--deadline"):out.index("--min-rate")]
    rate = out[out.index("--min-rate"):out.index("--retries")]
    assert "[default: 900.0" in " ".join(deadline.split())
    assert "[default: 1024.0" in " ".join(rate.split()) and "30 seconds" in " ".join(rate.split())


# --- leftovers of a run killed with SIGKILL ---


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_dead_runs_part_files_are_removed_by_the_next_fetch(tmp_path):
    folder = tmp_path / "R2R"
    folder.mkdir()
    dead = folder / f".R2R_val_seen.json.pid{_dead_pid()}.a1b2c3.part"
    alive = folder / f".R2R_x.json.pid{os.getppid()}.d4e5f6.part"  # a run still going: kept
    nameless = folder / ".R2R_x.json.q9w8e7.part"  # no writer recorded: kept
    for p in (dead, alive, nameless):
        p.write_bytes(b"half")
    with Server(_sends(BODY)) as s:
        assert _fetch(s, tmp_path).fetched
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [alive.name, nameless.name, "R2R_x.json"])


def test_a_run_killed_mid_file_leaves_nothing_after_the_next(tmp_path):
    """A child fetches from a server that sends half the file and waits; it is killed with
    SIGKILL once its ``.part`` file is there; the next fetch into the folder removes it."""
    half = BODY[: len(BODY) // 2]

    def stalls(h, server):
        h.send_response(200)
        h.send_header("Content-Length", str(len(BODY)))
        h.end_headers()
        h.wfile.write(half)
        h.wfile.flush()
        server.hold.wait()

    code = ("import sys, hashlib; from pp_r2r.download import RemoteFile, fetch_file\n"
            "body_sha, size, url, to = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]\n"
            "fetch_file(RemoteFile('r2r', 'R2R/R2R_x.json', url, body_sha, size), to, "
            "timeout=600, retries=0)\n")
    with Server(stalls) as s:
        child = subprocess.Popen([sys.executable, "-c", code, hashlib.sha256(BODY).hexdigest(),
                                  str(len(BODY)), s.url, str(tmp_path)],
                                 env={**os.environ, "NO_PROXY": "127.0.0.1"})
        try:
            parts = []
            while not parts:  # the .part file appears while the child waits on the server
                assert child.poll() is None, "the child ended before writing its .part file"
                time.sleep(0.05)
                parts = list((tmp_path / "R2R").glob(".R2R_x.json.*.part")) \
                    if (tmp_path / "R2R").is_dir() else []
            assert parts and parts[0].name.startswith(f".R2R_x.json.pid{child.pid}.")
        finally:
            child.send_signal(signal.SIGKILL)
            child.wait()
    assert parts[0].exists()  # what SIGKILL leaves
    with Server(_sends(BODY)) as s:
        assert _fetch(s, tmp_path).fetched
    assert _left(tmp_path) == ["R2R", "R2R/R2R_x.json"]


def test_a_server_that_drips_bytes_is_timed_at_each_one(tmp_path):
    """A byte, then another, then nothing for a long while: the rate is checked as each piece
    arrives, not once a block has gathered (which a drip never fills)."""

    def drips(h, server):
        h.send_response(200)
        h.send_header("Content-Length", str(len(BODY)))
        h.end_headers()
        for byte in BODY[:3]:
            h.wfile.write(bytes([byte]))
            h.wfile.flush()
        server.hold.wait()

    with Server(drips) as s:
        with pytest.raises(DownloadError, match=r"sent [1-3] bytes in [0-9]+ s, slower than "
                                                r"the minimum rate of 1024 bytes/s"):
            _fetch(s, tmp_path, pace=Pace(deadline=10**9, min_rate=1024, grace=30,
                                          clock=Clock(60.0)))
        assert s.requests == 1
    assert _left(tmp_path) == []


class Hung(BaseException):
    """Raised by :func:`_hung_after`: not an ``OSError``, so that no handler of the download
    takes it for a connection that broke off."""


@contextlib.contextmanager
def _hung_after(seconds: int):
    def expire(signum, frame):
        raise Hung(f"still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def test_a_server_that_drips_its_headers_meets_the_deadline(tmp_path):
    """Each read gets a byte of headers well within ``--timeout``, so no read times out; the
    deadline still ends the fetch (the connection is shut down when it passes)."""

    def drips_headers(h, server):
        h.wfile.write(b"HTTP/1.1 200 OK\r\nX-Pad: ")
        h.wfile.flush()
        while not server.hold.wait(0.05):
            h.wfile.write(b"x")
            h.wfile.flush()

    with Server(drips_headers) as s:
        with _hung_after(60), pytest.raises(DownloadError) as err:
            _fetch(s, tmp_path, pace=Pace(deadline=0.5, min_rate=0), retries=3)
        assert s.requests == 1
    assert str(err.value) == (f"R2R/R2R_x.json: {s.url} was not received within the deadline "
                              "of 0.5 s per file (--deadline; 0 bytes came): given up")
    assert _left(tmp_path) == []


def test_the_run_says_what_to_do_about_a_slow_file(tmp_path, monkeypatch):
    """``download_data``'s message for a file given up on points at --deadline and --min-rate,
    not at a moved address."""
    from pp_r2r import download as dl
    from pp_r2r.download.fetch import TooSlowError

    remote = RemoteFile("r2r", "R2R/R2R_x.json", "http://127.0.0.1:9/x", None, None)
    report = dl.DownloadReport(tmp_path)
    report.failed.append((remote, TooSlowError("R2R/R2R_x.json: ... given up")))
    message = report.failure_message()
    assert "pass a larger --deadline or a smaller --min-rate" in message
    assert "the address may have moved" not in message


def test_the_command_line_defaults_are_the_downloaders():
    from pp_r2r.cli.download import download_command
    from pp_r2r.download import DEADLINE, GRACE, MIN_RATE

    params = {p.name: p for p in download_command.params}
    assert (params["deadline"].default, params["min_rate"].default) == (DEADLINE, MIN_RATE)
    assert f"once {GRACE:g} seconds have passed" in params["min_rate"].help
