"""pp-r2r download, against a local HTTP server on 127.0.0.1 serving copies of ../shared/data.

No test contacts any other address: every download goes through ``--mirror`` (``mirror=``)
pointing at the server that the ``server`` fixture starts and stops.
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

ALL_FILES = 95  # 90 connectivity files + scans.txt + 4 R2R splits
REMEDY = (
    "pass --mirror URL (a base URL serving connectivity/{scan}_connectivity.json and "
    "R2R/R2R_{split}.json), or place the file by hand at %s (SHA-256 %s) and run again"
)


class MirrorServer:
    """A ThreadingHTTPServer on 127.0.0.1 serving ``root`` under ``/mirror/``.

    ``behaviour`` maps a relative path (``R2R/R2R_test.json``) to how it misbehaves:
    ``404``, ``503-once``, ``corrupt`` (one byte changed), ``html`` (a web page instead),
    ``stall`` (no answer at all) or ``stall-body`` (headers and half the body, then nothing).
    ``requests`` lists the relative paths asked for, in order.
    """

    def __init__(self, root: Path):
        self.root = root
        self.behaviour: dict[str, str] = {}
        self.requests: list[str] = []
        self.release = threading.Event()
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_GET(self):
                rel = self.path.removeprefix("/mirror/")
                server.requests.append(rel)
                mode = server.behaviour.get(rel)
                file = server.root / rel
                if mode == "stall":
                    server.release.wait()
                    return
                if mode == "404" or not self.path.startswith("/mirror/") or not file.is_file():
                    self.send_error(404)
                    return
                if mode == "503-once":
                    del server.behaviour[rel]
                    self.send_error(503)
                    return
                body = file.read_bytes()
                if mode == "corrupt":
                    mid = len(body) // 2
                    body = body[:mid] + bytes([body[mid] ^ 1]) + body[mid + 1 :]
                elif mode == "html":
                    body = b"<!DOCTYPE html><html><body>Moved</body></html>"
                self.send_response(200)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                if mode == "stall-body":
                    self.wfile.write(body[: len(body) // 2])
                    self.wfile.flush()
                    server.release.wait()
                    return
                self.wfile.write(body)

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/mirror"
        self.thread = threading.Thread(
            target=self.httpd.serve_forever, args=(0.05,), daemon=True
        )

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


def all_paths() -> list[str]:
    return sorted(f.path for f in dl.remote_files())


def leftovers(directory: Path) -> list[str]:
    """Hidden temporary files left anywhere under ``directory``."""
    return sorted(str(p.relative_to(directory)) for p in directory.rglob(".*"))


def sha(name: str) -> str:
    return next(f.sha256 for f in dl.remote_files() if f.path == name)


# --- what ships with the package ---


def test_shipped_checksums_are_those_of_the_known_good_files(real_data):
    for dataset, (_, listing) in dl.DATASETS.items():
        assert dl.load_checksums(dataset) == dl.parse_checksums(
            (real_data / listing).read_text()
        ), listing


def test_remote_files_default_addresses():
    files = dl.remote_files()
    assert len(files) == ALL_FILES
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


def test_parse_checksums_rejects_a_bad_line():
    with pytest.raises(ValueError, match=r"^x.sha256: line 2: not a 'SHA256  NAME' line"):
        dl.parse_checksums("0" * 64 + "  a.json\nnot a checksum\n", "x.sha256")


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
    assert first.stderr.startswith(
        f"{to}: 92 fetched, 0 skipped (already verified), 3 failed\n"
        f"Error: 3 of 95 files not downloaded into {to}:\n"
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
        f"SHA-256 {got}, expected {want}; not kept - the address may have moved or serve "
        f"another version: " + REMEDY % (dest, want) + "\n"
    )
    assert not dest.exists()
    assert sorted(p.name for p in (to / "R2R").iterdir()) == [
        "R2R_test.json", "R2R_train.json", "R2R_val_unseen.json",
    ]
    assert not (to / "connectivity").exists()


def test_404_names_the_url_the_mirror_option_and_the_place_by_hand(server, tmp_path):
    to = tmp_path / "data"
    server.behaviour["R2R/R2R_test.json"] = "404"
    result = run("r2r", "--to", to, "--mirror", server.url + "/", "--quiet")
    assert result.exit_code == 1
    dest = to / "R2R" / "R2R_test.json"
    assert result.stderr == (
        f"Error: 1 of 4 files not downloaded into {to}:\n"
        f"  R2R/R2R_test.json: {server.url}/R2R/R2R_test.json answered 404 Not Found - "
        f"the address may have moved: " + REMEDY % (dest, sha("R2R/R2R_test.json")) + "\n"
    )
    assert server.requests.count("R2R/R2R_test.json") == 1  # a 404 is not retried
    assert result.stdout == ""


@pytest.mark.parametrize("mode", ["stall", "stall-body"])
def test_stalling_server_times_out_with_a_clear_message(server, tmp_path, mode):
    to = tmp_path / "data"
    server.behaviour["R2R/R2R_test.json"] = mode
    result = run("r2r", "--to", to, "--mirror", server.url, "--timeout", "0.3", "--retries", "0")
    assert result.exit_code == 1
    dest = to / "R2R" / "R2R_test.json"
    assert result.stderr == (
        f"{to}: 3 fetched, 0 skipped (already verified), 1 failed\n"
        f"Error: 1 of 4 files not downloaded into {to}:\n"
        f"  R2R/R2R_test.json: no answer from {server.url}/R2R/R2R_test.json within 0.3 s "
        "(1 try) - check the network or pass a larger --timeout; if the address is down or "
        "has moved, " + REMEDY % (dest, sha("R2R/R2R_test.json")) + "\n"
    )
    assert not dest.exists()
    assert leftovers(to) == []  # the half-received file is not kept under any name


# --- library behaviour ---


def test_interrupted_download_resumes(server, real_data, tmp_path):
    to = tmp_path / "data"

    def interrupt_after_ten(files, label):
        for n, f in enumerate(files):
            if n == 10:
                raise KeyboardInterrupt
            yield f

    with pytest.raises(KeyboardInterrupt):
        dl.download_data(to, mirror=server.url, progress=interrupt_after_ten)
    assert len(server.requests) == 10
    server.requests.clear()
    labels = []
    report = dl.download_data(
        to, mirror=server.url, progress=lambda it, label: labels.append(label) or it
    )
    assert labels == ["downloading"]
    assert (len(report.fetched), len(report.skipped), report.failed) == (85, 10, [])
    assert sorted(server.requests) == sorted(f.path for f in report.fetched)
    assert leftovers(to) == []


def test_transient_errors_are_retried(server, tmp_path):
    server.behaviour["R2R/R2R_val_unseen.json"] = "503-once"
    server.behaviour["R2R/R2R_test.json"] = "stall"
    with pytest.raises(DownloadError) as info:
        dl.download_data(tmp_path, ["r2r"], mirror=server.url, timeout=0.3, retries=1, backoff=0)
    report = info.value.report
    assert [f.path for f in report.fetched] == [
        "R2R/R2R_train.json", "R2R/R2R_val_seen.json", "R2R/R2R_val_unseen.json",
    ]
    assert server.requests.count("R2R/R2R_val_unseen.json") == 2
    assert server.requests.count("R2R/R2R_test.json") == 2
    [(remote, err)] = report.failed
    assert remote.path == "R2R/R2R_test.json"
    assert type(err) is DownloadError
    assert "within 0.3 s (2 tries)" in str(err)


def test_web_page_instead_of_the_file_is_named(server, tmp_path):
    server.behaviour["R2R/R2R_train.json"] = "html"
    with pytest.raises(DownloadError) as info:
        dl.download_data(tmp_path, ["r2r"], mirror=server.url, backoff=0)
    [(remote, err)] = info.value.report.failed
    assert isinstance(err, ChecksumMismatch)
    assert "(it looks like an HTML page, not the file)" in str(err)
    assert not (tmp_path / "R2R" / "R2R_train.json").exists()


def test_file_placed_by_hand_is_verified_and_skipped(server, real_data, tmp_path):
    (tmp_path / "R2R").mkdir()
    for name in ("R2R_train.json", "R2R_test.json"):
        (tmp_path / "R2R" / name).write_bytes((real_data / "R2R" / name).read_bytes())
    report = dl.download_data(tmp_path, ["r2r"], mirror=server.url)
    assert [f.path for f in report.skipped] == ["R2R/R2R_test.json", "R2R/R2R_train.json"]
    assert sorted(server.requests) == ["R2R/R2R_val_seen.json", "R2R/R2R_val_unseen.json"]


# --- usage errors ---


@pytest.mark.parametrize(
    "args, message",
    [
        (["--mirror", "ftp://127.0.0.1/x"],
         "Invalid value for '--mirror': 'ftp://127.0.0.1/x' is not an http:// or https:// URL"),
        (["--timeout", "0"], "Invalid value for '--timeout': 0.0 is not in the range x>0."),
        (["scans"], "Invalid value for '[connectivity] [r2r]': 'scans' is not one of "
                    "'connectivity', 'r2r'."),
    ],
)
def test_usage_errors_exit_2(args, message, tmp_path):
    result = run("--to", tmp_path, *args)
    assert result.exit_code == 2
    assert result.stderr.endswith(f"Error: {message}\n")
    assert list(tmp_path.iterdir()) == []


def test_target_that_cannot_be_a_folder(tmp_path):
    (tmp_path / "data").write_text("a file")
    with pytest.raises(OutputError, match=rf"^cannot create {tmp_path / 'data'}: "):
        dl.download_data(tmp_path / "data", mirror="http://127.0.0.1:9/unused")
