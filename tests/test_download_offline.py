"""pp-r2r download without a network: fail fast, one summary, nothing left; a mirror on disk.

The unreachable hosts are a name that cannot resolve (``.invalid``, RFC 2606) and a port on
127.0.0.1 that refuses connections (a socket bound there without listening). What makes such a
run end in seconds, that each host is asked once and then no more (no try per file, no
retries), is asserted by counting name look-ups and connection attempts, not by timing the run.
"""

from __future__ import annotations

import socket

import pytest

from pp_r2r.download import sources
from test_download import MirrorServer, no_proxy, remedy, run, tree  # noqa: F401 (fixture)

NO_NETWORK = "check the network"


@pytest.fixture
def lookups(monkeypatch):
    """The host names that socket.getaddrinfo is asked for, in order."""
    asked = []
    real = socket.getaddrinfo

    def recording(host, *args, **kwargs):
        asked.append(host)
        return real(host, *args, **kwargs)

    monkeypatch.setattr(socket, "getaddrinfo", recording)
    return asked


@pytest.fixture
def refusing_port():
    """A port on 127.0.0.1 bound without listening: every connection to it is refused."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        yield s.getsockname()[1]


def test_a_name_that_does_not_resolve_fails_fast_with_one_line(tmp_path, lookups):
    to = tmp_path / "data"
    result = run("r2r", "--to", to, "--mirror", "http://pp-r2r-mirror.invalid/vln")
    assert result.exit_code == 1
    assert result.stderr == (
        f"{to}: 0 fetched, 0 skipped (already verified), 4 failed\n"
        f"Error: 4 of 4 files not downloaded into {to}:\n"
        "  cannot reach pp-r2r-mirror.invalid (the name does not resolve): 4 files for R2R/\n"
        + remedy(to, NO_NETWORK) + "\n"
    )
    assert lookups.count("pp-r2r-mirror.invalid") == 1  # not per file, and not retried
    assert list(tmp_path.iterdir()) == []  # not even the target folder


def test_a_refused_connection_fails_fast(tmp_path, refusing_port, monkeypatch):
    attempts = []
    real = socket.create_connection
    monkeypatch.setattr(socket, "create_connection",
                        lambda *a, **k: attempts.append(a[0]) or real(*a, **k))
    to = tmp_path / "data"
    to.mkdir()
    result = run("--to", to, "--mirror", f"http://127.0.0.1:{refusing_port}/x", "-q")
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: 95 of 95 files not downloaded into {to}:\n"
        f"  cannot reach 127.0.0.1:{refusing_port} (the connection is refused): 95 files for "
        "R2R/, connectivity/\n" + remedy(to, NO_NETWORK) + "\n"
    )
    assert attempts == [("127.0.0.1", refusing_port)]
    assert list(to.iterdir()) == []  # the folder that was there stays, and stays empty


def test_default_addresses_offline_one_line_per_host(tmp_path, lookups, monkeypatch):
    """The default run, with the two hosts it uses replaced by names that cannot resolve."""
    monkeypatch.setattr(sources, "CONNECTIVITY_URL",
                        "https://graphs.pp-r2r.invalid/connectivity/{name}")
    for name in sources.R2R_URLS:
        monkeypatch.setitem(sources.R2R_URLS, name, f"https://splits.pp-r2r.invalid/{name}?dl=1")
    to = tmp_path / "data"
    result = run("--to", to, "--timeout", "60", "--retries", "5")
    assert result.exit_code == 1
    assert result.stderr == (
        f"{to}: 0 fetched, 0 skipped (already verified), 95 failed\n"
        f"Error: 95 of 95 files not downloaded into {to}:\n"
        "  cannot reach splits.pp-r2r.invalid (the name does not resolve): 4 files for R2R/\n"
        "  cannot reach graphs.pp-r2r.invalid (the name does not resolve): 91 files for "
        "connectivity/\n" + remedy(to, NO_NETWORK) + "\n"
    )
    assert "--timeout" not in result.stderr  # a larger timeout does not fix a DNS failure
    assert sorted(lookups) == ["graphs.pp-r2r.invalid", "splits.pp-r2r.invalid"]
    assert list(tmp_path.iterdir()) == []


def test_one_host_down_does_not_stop_the_others(real_data, tmp_path, monkeypatch):
    with MirrorServer(real_data) as server:
        monkeypatch.setattr(sources, "CONNECTIVITY_URL",
                            "http://graphs.pp-r2r.invalid/connectivity/{name}")
        for name in sources.R2R_URLS:
            monkeypatch.setitem(sources.R2R_URLS, name, f"{server.url}/R2R/{name}")
        result = run("--to", tmp_path, "-q")
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: 91 of 95 files not downloaded into {tmp_path}:\n"
        "  cannot reach graphs.pp-r2r.invalid (the name does not resolve): 91 files for "
        "connectivity/\n" + remedy(tmp_path, NO_NETWORK) + "\n"
    )
    assert tree(tmp_path) == ["R2R", "R2R/R2R_test.json", "R2R/R2R_train.json",
                              "R2R/R2R_val_seen.json", "R2R/R2R_val_unseen.json"]


# --- a lab copy on disk: --mirror file:///... ---


def test_mirror_folder_on_disk(real_data, tmp_path):
    to = tmp_path / "data"
    result = run("--to", to, "--mirror", real_data.as_uri())
    assert result.exit_code == 0, result.stderr
    assert result.stderr == f"{to}: 95 fetched, 0 skipped (already verified), 0 failed\n"
    files = sorted(str(p.relative_to(to)) for p in to.rglob("*") if p.is_file())
    assert len(files) == 95
    for rel in files:
        assert (to / rel).read_bytes() == (real_data / rel).read_bytes(), rel
    again = run("r2r", "--to", to, "--mirror", real_data.as_uri() + "/")
    assert again.stderr == f"{to}: 0 fetched, 4 skipped (already verified), 0 failed\n"


def test_mirror_folder_missing_a_file(real_data, tmp_path):
    mirror = tmp_path / "copy"
    (mirror / "R2R").mkdir(parents=True)
    for name in ("R2R_train.json", "R2R_val_seen.json", "R2R_val_unseen.json"):
        (mirror / "R2R" / name).write_bytes((real_data / "R2R" / name).read_bytes())
    to = tmp_path / "data"
    result = run("r2r", "--to", to, "--mirror", mirror.as_uri(), "-q")
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: 1 of 4 files not downloaded into {to}:\n"
        f"  R2R/R2R_test.json: {mirror.as_uri()}/R2R/R2R_test.json is not there\n"
        + remedy(to) + "\n"
    )
