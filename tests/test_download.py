"""pp-r2r download, against a local HTTP server on 127.0.0.1 serving copies of ../shared/data.

No test contacts any other address: every download goes through ``--mirror`` (``mirror=``)
pointing at the server that the ``server`` fixture starts and stops, at a folder on disk
(``file:///``), or at a name that cannot resolve (``.invalid``, RFC 2606) or a port that
refuses connections (tests/test_download_offline.py). The other modules of the download tests
import :class:`MirrorServer`, :func:`run` and the fixtures from here.
"""

from __future__ import annotations

import hashlib
import http.server
import threading
from pathlib import Path

import pytest
from click.testing import CliRunner

from pp_r2r import download as dl
from pp_r2r.cli import cli
from pp_r2r.errors import ChecksumMismatch, DownloadError, OutputError
from pp_r2r.io.names import UnsafeName

ALL_FILES = 95  # 90 connectivity files + scans.txt + 4 R2R splits
CHECKSUMS = Path(dl.__file__).parent.parent / "checksums"


def remedy(to, *leads: str) -> str:
    """The last line of every failure message."""
    leads = leads or ("the address may have moved or serve another file",)
    return (
        f"What to do: {'; '.join(leads)}; or pass --mirror with a copy in the same layout "
        "(a URL, or file:///PATH for a folder); or place the files by hand under "
        f"{to} as listed (names, sizes and SHA-256 in {CHECKSUMS}) and run again."
    )


class MirrorServer:
    """A ThreadingHTTPServer on 127.0.0.1 serving ``root`` under ``/mirror/``.

    ``behaviour`` maps a relative path (``R2R/R2R_test.json``) to how it misbehaves:
    ``404``, ``503-once``, ``corrupt`` (one byte changed), ``html`` (a web page instead, of
    unannounced length),
    ``html-type`` (the file, labelled ``Content-Type: text/html``), ``stall`` (no answer at
    all), ``stall-body`` (headers and half the body, then nothing), ``huge-length`` (announces
    10 GB, then sends zeros), ``endless`` (zeros without a ``Content-Length``, until the client
    hangs up), ``short`` (the first 100 bytes, announced as such), ``short-unannounced`` (the
    same without ``Content-Length``), ``redirect:LOCATION`` (a 302 there) and
    ``disposition:VALUE`` (the file, with that ``Content-Disposition``). ``extra`` maps paths
    to bytes served as if in ``root``. ``requests`` lists the relative paths asked for.
    """

    def __init__(self, root: Path):
        self.root = root
        self.behaviour: dict[str, str] = {}
        self.extra: dict[str, bytes] = {}
        self.requests: list[str] = []
        self.release = threading.Event()
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_GET(self):
                rel = self.path.removeprefix("/mirror/")
                server.requests.append(rel)
                try:
                    server.answer(self, rel, server.behaviour.get(rel, ""))
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client hung up, as it should on a refused answer

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/mirror"
        self.thread = threading.Thread(
            target=self.httpd.serve_forever, args=(0.05,), daemon=True
        )

    def body(self, rel: str) -> bytes | None:
        if rel in self.extra:
            return self.extra[rel]
        file = self.root / rel
        return file.read_bytes() if file.is_file() else None

    def answer(self, h, rel: str, mode: str) -> None:
        mode, _, arg = mode.partition(":")
        body = self.body(rel)
        if mode == "stall":
            self.release.wait()
            return
        if mode == "redirect":
            h.send_response(302)
            h.send_header("Location", arg)
            h.send_header("Content-Length", "0")
            h.end_headers()
            return
        if mode == "404" or not h.path.startswith("/mirror/") or body is None:
            h.send_error(404)
            return
        if mode == "503-once":
            del self.behaviour[rel]
            h.send_error(503)
            return
        if mode in ("huge-length", "endless"):
            self.stream_zeros(h, announce=mode == "huge-length")
            return
        if mode == "corrupt":
            mid = len(body) // 2
            body = body[:mid] + bytes([body[mid] ^ 1]) + body[mid + 1 :]
        elif mode == "html":
            body = b"<!DOCTYPE html><html><body>Moved</body></html>"
        elif mode.startswith("short"):
            body = body[:100]
        h.send_response(200)
        if mode not in ("short-unannounced", "html"):
            h.send_header("Content-Length", str(len(body)))
        if mode == "html-type":
            h.send_header("Content-Type", "text/html; charset=utf-8")
        if mode == "disposition":
            h.send_header("Content-Disposition", arg)
        h.end_headers()
        if mode == "stall-body":
            h.wfile.write(body[: len(body) // 2])
            h.wfile.flush()
            self.release.wait()
            return
        h.wfile.write(body)

    def stream_zeros(self, h, announce: bool) -> None:
        h.send_response(200)
        if announce:
            h.send_header("Content-Length", str(10**10))
        h.end_headers()
        chunk = bytes(1 << 16)
        while not self.release.is_set():
            h.wfile.write(chunk)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.release.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join()


@pytest.fixture(autouse=True)
def no_proxy(monkeypatch):
    """Requests to 127.0.0.1 must not go through a proxy from the environment."""
    for var in ("HTTP_PROXY", "HTTPS_PROXY", "ALL_PROXY"):
        monkeypatch.delenv(var, raising=False)
        monkeypatch.delenv(var.lower(), raising=False)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1")


@pytest.fixture
def server(real_data):
    with MirrorServer(real_data) as s:
        yield s


def run(*args):
    return CliRunner().invoke(cli, ["download", *map(str, args)])


def all_paths(datasets=dl.DEFAULT_DATASETS) -> list[str]:
    return sorted(f.path for f in dl.remote_files(datasets))


def tree(directory: Path) -> list[str]:
    """Everything under ``directory`` (files, folders, hidden ones), relative, sorted."""
    return sorted(str(p.relative_to(directory)) for p in directory.rglob("*"))


def leftovers(directory: Path) -> list[str]:
    """Hidden temporary files left anywhere under ``directory``."""
    return sorted(str(p.relative_to(directory)) for p in directory.rglob(".*"))


def sha(name: str) -> str:
    return next(f.sha256 for f in dl.remote_files(["connectivity", "r2r", "ndh"]) if f.path == name)


# --- what ships with the package ---


@pytest.mark.parametrize("dataset", sorted(dl.DATASETS))
def test_shipped_checksums_and_sizes_are_those_of_the_known_good_files(real_data, dataset):
    listing = dl.DATASETS[dataset].listing
    sums = dl.load_checksums(dataset)
    assert sums == dl.parse_checksums((real_data / f"{listing}.sha256").read_text())
    folder = real_data / dl.DATASETS[dataset].folder
    assert dl.load_sizes(dataset) == {name: (folder / name).stat().st_size for name in sums}
    for name in sums:  # the shipped lists are those of the files themselves
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == sums[name], name


def test_remote_files_default_addresses():
    files = dl.remote_files()
    assert len(files) == ALL_FILES
    assert all(f.verified and f.size > 0 and f.folder is None for f in files)
    conn = [f for f in files if f.dataset == "connectivity"]
    assert len(conn) == 91
    assert all(
        f.url == "https://raw.githubusercontent.com/peteanderson80/Matterport3DSimulator/"
        "589d091b111333f9e9f9d6cfd021b2eb68435925/" + f.path
        for f in conn
    )
    # The addresses of tasks/R2R/data/download.sh in Matterport3DSimulator, with Dropbox's ?dl=1.
    r2r = {f.path: f.url for f in files if f.dataset == "r2r"}
    assert r2r == {
        f"R2R/{name}": f"https://www.dropbox.com/s/{key}/{name}?dl=1"
        for key, name in [
            ("hh5qec8o5urcztn", "R2R_train.json"),
            ("8ye4gqce7v8yzdm", "R2R_val_seen.json"),
            ("p6hlckr70a07wka", "R2R_val_unseen.json"),
            ("w4pnbwqamwzdwd1", "R2R_test.json"),
        ]
    }


def test_parse_checksums_rejects_a_bad_line_and_a_name_that_leaves_its_folder():
    with pytest.raises(ValueError, match=r"^x.sha256: line 2: not a 'SHA256  NAME' line"):
        dl.parse_checksums("0" * 64 + "  a.json\nnot a checksum\n", "x.sha256")
    with pytest.raises(ValueError, match=r"^x.size: line 1: not a 'BYTES  NAME' line"):
        dl.parse_sizes("12 kB  a.json\n", "x.size")
    with pytest.raises(UnsafeName, match=r"^x.sha256: line 1: '../a.json' has a '..' part"):
        dl.parse_checksums("0" * 64 + "  ../a.json\n", "x.sha256")


@pytest.mark.parametrize(
    "value, message",
    [
        ("ftp://127.0.0.1/x", "'ftp://127.0.0.1/x' is not an http://, https:// or file:/// URL"),
        ("lab.example.org/x", "'lab.example.org/x' is not an http://, https:// or file:/// URL"),
        ("http:///x", "'http:///x' is not an http://, https:// or file:/// URL"),
        ("file://server/srv/x",
         "'file://server/srv/x' is not a folder on this machine: write file:///ABSOLUTE/PATH"),
        ("file:data", "'file:data' is not a folder on this machine: write file:///ABSOLUTE/PATH"),
    ],
)
def test_parse_mirror_refuses(value, message):
    with pytest.raises(ValueError) as info:
        dl.parse_mirror(value)
    assert str(info.value) == message


# --- the acceptance cases, through the CLI ---


def test_full_download(server, real_data, tmp_path):
    to = tmp_path / "data"
    result = run("--to", to, "--mirror", server.url)
    assert result.exit_code == 0, result.stderr
    assert result.stdout == f"{to}\n"
    assert result.stderr == f"{to}: 95 fetched, 0 skipped (already verified), 0 failed\n"
    assert sorted(server.requests) == all_paths()
    # The layout of ../shared/data, byte for byte: what `build --connectivity DIR/...` reads.
    got = sorted(str(p.relative_to(to)) for p in to.rglob("*") if p.is_file())
    assert got == all_paths()
    for rel in got:
        assert (to / rel).read_bytes() == (real_data / rel).read_bytes(), rel
    assert leftovers(to) == []


def test_resumed_download_fetches_only_what_is_missing_or_bad(server, real_data, tmp_path):
    to = tmp_path / "data"
    missing = [
        "R2R/R2R_train.json",
        "connectivity/scans.txt",
        "connectivity/zsNo4HB9uLZ_connectivity.json",
    ]
    server.behaviour.update(dict.fromkeys(missing, "404"))
    first = run("r2r", "connectivity", "--to", to, "--mirror", server.url)
    assert first.exit_code == 1
    assert first.stderr == (
        f"{to}: 92 fetched, 0 skipped (already verified), 3 failed\n"
        f"Error: 3 of 95 files not downloaded into {to}:\n"
        + "".join(f"  {rel}: {server.url}/{rel} answered 404 Not Found\n" for rel in missing)
        + remedy(to) + "\n"
    )
    assert not any((to / rel).exists() for rel in missing)
    damaged = to / "R2R/R2R_val_seen.json"
    damaged.write_bytes(damaged.read_bytes()[:100])  # e.g. a copy cut short by hand

    server.behaviour.clear()
    server.requests.clear()
    second = run("--to", to, "--mirror", server.url)
    assert second.exit_code == 0, second.stderr
    assert second.stderr == f"{to}: 4 fetched, 91 skipped (already verified), 0 failed\n"
    assert sorted(server.requests) == sorted(missing + ["R2R/R2R_val_seen.json"])
    assert damaged.read_bytes() == (real_data / "R2R/R2R_val_seen.json").read_bytes()

    server.requests.clear()
    third = run("--to", to, "--mirror", server.url)
    assert third.stderr == f"{to}: 0 fetched, 95 skipped (already verified), 0 failed\n"
    assert server.requests == []


def test_corrupted_file_is_a_checksum_error_and_not_kept(server, real_data, tmp_path):
    to = tmp_path / "data"
    server.behaviour["R2R/R2R_val_seen.json"] = "corrupt"
    result = run("r2r", "--to", to, "--mirror", server.url)
    assert result.exit_code == 1
    dest = to / "R2R" / "R2R_val_seen.json"
    body = bytearray((real_data / "R2R/R2R_val_seen.json").read_bytes())
    body[len(body) // 2] ^= 1
    got = hashlib.sha256(body).hexdigest()
    want = sha("R2R/R2R_val_seen.json")
    assert result.stderr == (
        f"{to}: 3 fetched, 0 skipped (already verified), 1 failed\n"
        f"Error: 1 of 4 files not downloaded into {to}:\n"
        f"  R2R/R2R_val_seen.json: {server.url}/R2R/R2R_val_seen.json sent a file with "
        f"SHA-256 {got}, expected {want}\n" + remedy(to) + "\n"
    )
    assert not dest.exists()
    assert tree(to) == ["R2R", "R2R/R2R_test.json", "R2R/R2R_train.json",
                        "R2R/R2R_val_unseen.json"]


def test_404_names_the_url_and_what_to_do(server, tmp_path):
    to = tmp_path / "data"
    server.behaviour["R2R/R2R_test.json"] = "404"
    result = run("r2r", "--to", to, "--mirror", server.url + "/", "--quiet")
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: 1 of 4 files not downloaded into {to}:\n"
        f"  R2R/R2R_test.json: {server.url}/R2R/R2R_test.json answered 404 Not Found\n"
        + remedy(to) + "\n"
    )
    assert server.requests.count("R2R/R2R_test.json") == 1  # a 404 is not retried
    assert result.stdout == ""


@pytest.mark.parametrize("mode", ["stall", "stall-body"])
def test_stalling_server_times_out_with_a_clear_message(server, tmp_path, mode):
    to = tmp_path / "data"
    server.behaviour["R2R/R2R_test.json"] = mode
    result = run("r2r", "--to", to, "--mirror", server.url, "--timeout", "0.3", "--retries", "0")
    assert result.exit_code == 1
    assert result.stderr == (
        f"{to}: 3 fetched, 0 skipped (already verified), 1 failed\n"
        f"Error: 1 of 4 files not downloaded into {to}:\n"
        f"  R2R/R2R_test.json: no answer from {server.url}/R2R/R2R_test.json within 0.3 s "
        "(1 try)\n" + remedy(to, "try again later or pass a larger --timeout") + "\n"
    )
    assert not (to / "R2R" / "R2R_test.json").exists()
    assert leftovers(to) == []  # the half-received file is not kept under any name


def test_a_redirect_within_the_scheme_is_followed(server, real_data, tmp_path):
    """A mirror may move its files (Dropbox's addresses redirect too): the hop is checked and
    followed, and the file lands where the checksum list puts it, not at the new name."""
    server.behaviour["R2R/R2R_val_seen.json"] = "redirect:/mirror/moved/val_seen.json"
    server.extra["moved/val_seen.json"] = (real_data / "R2R/R2R_val_seen.json").read_bytes()
    result = run("r2r", "--to", tmp_path, "--mirror", server.url, "-q")
    assert result.exit_code == 0, result.stderr
    assert "moved/val_seen.json" in server.requests
    assert tree(tmp_path) == ["R2R", "R2R/R2R_test.json", "R2R/R2R_train.json",
                              "R2R/R2R_val_seen.json", "R2R/R2R_val_unseen.json"]


def test_progress_bar_on_a_terminal_only(server, tmp_path, monkeypatch):
    monkeypatch.setattr("pp_r2r.cli.download._is_terminal", lambda: True)
    shown = run("r2r", "--to", tmp_path / "a", "--mirror", server.url)
    assert shown.exit_code == 0, shown.stderr
    bar, summary = shown.stderr.rsplit("\r", 1)[0], shown.stderr.splitlines()[-1]
    assert bar.startswith("\rdownloading 4 files:   0%|          | 0.00/5.55M [")  # bytes, total
    assert summary.endswith(f"{tmp_path / 'a'}: 4 fetched, 0 skipped (already verified), 0 failed")
    quiet = run("r2r", "--to", tmp_path / "b", "--mirror", server.url, "-q")
    assert (quiet.exit_code, quiet.stderr) == (0, "")


# --- library behaviour ---


class Recorder(dl.Progress):
    """Records what download_data reports; raises KeyboardInterrupt after ``stop`` bytes."""

    def __init__(self, stop: int | None = None):
        self.started, self.updates, self.finished, self.stop = None, [], False, stop

    def start(self, files, total_bytes):
        self.started = (files, total_bytes)

    def update(self, nbytes):
        self.updates.append(nbytes)
        if self.stop is not None and sum(self.updates) > self.stop:
            raise KeyboardInterrupt

    def finish(self):
        self.finished = True


# The stalled answers of these tests end by the read timeout; the files that do come arrive
# from 127.0.0.1 with far less than this between reads, however busy the machine.
STALL_TIMEOUT = 2.0


def test_progress_counts_every_byte_once(server, real_data, tmp_path):
    server.behaviour["R2R/R2R_val_unseen.json"] = "stall-body"  # half of it, then a retry
    server.behaviour["R2R/R2R_test.json"] = "404"
    sizes = dl.load_sizes("r2r")
    progress = Recorder()
    with pytest.raises(DownloadError):
        dl.download_data(tmp_path, ["r2r"], mirror=server.url, timeout=STALL_TIMEOUT, retries=1,
                         backoff=0, progress=progress)
    assert progress.started == (4, sum(sizes.values()))
    assert sum(progress.updates) == sum(sizes.values())  # failed files count their size too
    assert min(progress.updates) < 0  # the half of the failed try, taken back
    assert progress.finished


def test_interrupted_download_resumes_and_leaves_nothing_behind(server, real_data, tmp_path):
    to = tmp_path / "data"
    first = dl.load_sizes("r2r")["R2R_test.json"]
    with pytest.raises(KeyboardInterrupt):  # in the middle of the second file
        dl.download_data(to, ["r2r"], mirror=server.url, progress=Recorder(first + 70000))
    assert tree(to) == ["R2R", "R2R/R2R_test.json"]  # no partial file under any name
    with pytest.raises(KeyboardInterrupt):  # in the middle of the first file: nothing at all
        dl.download_data(tmp_path / "other", ["connectivity"], mirror=server.url,
                         progress=Recorder(1000))
    assert not (tmp_path / "other").exists()
    server.requests.clear()
    report = dl.download_data(to, mirror=server.url)
    assert (len(report.fetched), len(report.skipped), report.failed) == (94, 1, [])
    assert sorted(server.requests) == sorted(f.path for f in report.fetched)
    assert leftovers(to) == []


def test_transient_errors_are_retried(server, tmp_path):
    server.behaviour["R2R/R2R_val_unseen.json"] = "503-once"
    server.behaviour["R2R/R2R_test.json"] = "stall"
    with pytest.raises(DownloadError) as info:
        dl.download_data(tmp_path, ["r2r"], mirror=server.url, timeout=STALL_TIMEOUT, retries=1,
                         backoff=0)
    report = info.value.report
    assert [f.path for f in report.fetched] == [
        "R2R/R2R_train.json", "R2R/R2R_val_seen.json", "R2R/R2R_val_unseen.json",
    ]
    assert server.requests.count("R2R/R2R_val_unseen.json") == 2
    assert server.requests.count("R2R/R2R_test.json") == 2
    [(remote, err)] = report.failed
    assert remote.path == "R2R/R2R_test.json"
    assert type(err) is dl.Unanswered
    assert str(err).endswith(f"within {STALL_TIMEOUT:g} s (2 tries)")


def test_corrupt_file_is_a_checksum_mismatch(server, tmp_path):
    server.behaviour["R2R/R2R_train.json"] = "corrupt"
    with pytest.raises(DownloadError) as info:
        dl.download_data(tmp_path, ["r2r"], mirror=server.url, backoff=0)
    [(remote, err)] = info.value.report.failed
    assert type(err) is ChecksumMismatch
    assert not (tmp_path / "R2R" / "R2R_train.json").exists()


def test_file_placed_by_hand_is_verified_and_skipped(server, real_data, tmp_path):
    (tmp_path / "R2R").mkdir()
    for name in ("R2R_train.json", "R2R_test.json"):
        (tmp_path / "R2R" / name).write_bytes((real_data / "R2R" / name).read_bytes())
    report = dl.download_data(tmp_path, ["r2r"], mirror=server.url)
    assert [f.path for f in report.skipped] == ["R2R/R2R_test.json", "R2R/R2R_train.json"]
    assert sorted(server.requests) == ["R2R/R2R_val_seen.json", "R2R/R2R_val_unseen.json"]


def test_fetch_file_alone(server, real_data, tmp_path):
    [remote] = [f for f in dl.remote_files(["r2r"], mirror=server.url)
                if f.path == "R2R/R2R_val_seen.json"]
    outcome = dl.fetch_file(remote, tmp_path)
    assert (outcome.fetched, outcome.size, outcome.sha256) == (True, remote.size, remote.sha256)
    assert dl.fetch_file(remote, tmp_path).fetched is False


# --- usage errors ---


@pytest.mark.parametrize(
    "args, message",
    [
        (["--mirror", "ftp://127.0.0.1/x"],
         "Invalid value for '--mirror': 'ftp://127.0.0.1/x' is not an http://, https:// or "
         "file:/// URL"),
        (["--mirror", "file:///nonexistent/vln-data"],
         "Invalid value for '--mirror': 'file:///nonexistent/vln-data': there is no folder "
         "/nonexistent/vln-data"),
        (["--timeout", "0"], "Invalid value for '--timeout': 0.0 is not in the range x>0."),
        (["scans"], "Invalid value for '[connectivity] [r2r] [ndh]': 'scans' is not one of "
                    "'connectivity', 'r2r', 'ndh'."),
    ],
)
def test_usage_errors_exit_2(args, message, tmp_path):
    result = run("--to", tmp_path, *args)
    assert result.exit_code == 2
    assert result.stderr.endswith(f"Error: {message}\n")
    assert list(tmp_path.iterdir()) == []


def test_target_that_cannot_be_a_folder(tmp_path):
    (tmp_path / "data").write_text("a file")
    with pytest.raises(OutputError, match=rf"^cannot create {tmp_path / 'data'}: it is a file"):
        dl.download_data(tmp_path / "data", mirror="http://127.0.0.1:9/unused")


def test_missing_mirror_folder_from_python(tmp_path):
    with pytest.raises(DownloadError) as info:
        dl.download_data(tmp_path / "to", mirror=(tmp_path / "none").as_uri())
    assert str(info.value) == (
        f"the mirror folder {tmp_path / 'none'} is not there (--mirror "
        f"{(tmp_path / 'none').as_uri()}) - pass file:///PATH of a folder holding "
        "connectivity/, R2R/ or NDH/"
    )
    assert list(tmp_path.iterdir()) == []
