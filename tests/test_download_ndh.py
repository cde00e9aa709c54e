"""pp-r2r download ndh: CVDN's pinned addresses, the two val files verified, train and test only
with --unverified (no SHA-256 is known for them), all into TO/NDH."""

from __future__ import annotations

import hashlib

import pytest

from pp_r2r import download as dl
from pp_r2r.download import fetch
from test_download import no_proxy, remedy, run, server, tree  # noqa: F401 (fixtures)

VAL = ["NDH/val_seen.json", "NDH/val_unseen.json"]
TRAIN = b'[{"inst_idx": 1, "scan": "17DRP5sb8fy", "dialog_history": []}]\n'
TEST = b'[{"inst_idx": 2, "scan": "17DRP5sb8fy", "dialog_history": []}]\n'


def test_the_addresses_of_cvdns_download_script():
    # tasks/NDH/data/download.sh of github.com/mmurray/cvdn at commit 0f0ca33, under the names
    # that CVDN's code reads (tasks/NDH/data/{split}.json).
    assert dl.CVDN_COMMIT == "0f0ca332ceeb01e0b72b42f6a0ffe66dd9db0ae5"
    files = dl.remote_files(["ndh"])
    assert [(f.path, f.url, f.verified) for f in files] == [
        ("NDH/test.json", "https://cvdn.dev/dataset/NDH/test_cleaned/test_cleaned.json", False),
        ("NDH/train.json", "https://cvdn.dev/dataset/NDH/train_val/train.json", False),
        ("NDH/val_seen.json", "https://cvdn.dev/dataset/NDH/train_val/val_seen.json", True),
        ("NDH/val_unseen.json", "https://cvdn.dev/dataset/NDH/train_val/val_unseen.json", True),
    ]
    assert [(f.sha256, f.size) for f in files if f.verified] == [
        ("9fc7963ffcb41a8e592db21eb6201e910096c3d3921bceb670a22f683f31f273", 1222988),
        ("7cf9e3ccc5f45286ce1a333232e384f73fceb7b40da1d6f2b3f6e96c742efc5f", 2582887),
    ]


def test_val_files_fetched_and_the_others_held_back(server, real_data, tmp_path):
    to = tmp_path / "data"
    result = run("ndh", "--to", to, "--mirror", server.url)
    assert result.exit_code == 0, result.stderr
    assert result.stderr == (
        f"{to}: 2 fetched, 0 skipped (already verified), 0 failed, "
        "2 not fetched (no known SHA-256)\n"
        "NDH/test.json, NDH/train.json: not fetched, no SHA-256 is known for them - pass "
        "--unverified to fetch them anyway (they are reported as unverified, with the SHA-256 "
        "received)\n"
    )
    assert sorted(server.requests) == VAL
    assert tree(to) == ["NDH", *VAL]
    for rel in VAL:
        assert (to / rel).read_bytes() == (real_data / rel).read_bytes()
    quiet = run("ndh", "--to", to, "--mirror", server.url, "-q")
    assert quiet.stderr.startswith("NDH/test.json, NDH/train.json: not fetched")  # even with -q


def test_unverified_files_with_the_flag(server, tmp_path):
    server.extra.update({"NDH/train.json": TRAIN, "NDH/test.json": TEST})
    to = tmp_path / "data"
    result = run("ndh", "--to", to, "--mirror", server.url, "--unverified")
    assert result.exit_code == 0, result.stderr
    assert result.stderr == (
        f"{to}: 2 fetched, 0 skipped (already verified), 0 failed, "
        "2 unverified (no known SHA-256)\n"
        f"NDH/test.json: fetched, unverified (no known SHA-256): {len(TEST)} bytes, SHA-256 "
        f"{hashlib.sha256(TEST).hexdigest()}\n"
        f"NDH/train.json: fetched, unverified (no known SHA-256): {len(TRAIN)} bytes, SHA-256 "
        f"{hashlib.sha256(TRAIN).hexdigest()}\n"
    )
    assert (to / "NDH/train.json").read_bytes() == TRAIN
    assert tree(to) == ["NDH", "NDH/test.json", "NDH/train.json", *VAL]
    server.requests.clear()
    again = run("ndh", "--to", to, "--mirror", server.url, "--unverified")
    assert again.stderr.splitlines()[:2] == [
        f"{to}: 0 fetched, 2 skipped (already verified), 0 failed, 2 unverified (no known "
        "SHA-256)",
        f"NDH/test.json: already there, unverified (no known SHA-256): {len(TEST)} bytes, "
        f"SHA-256 {hashlib.sha256(TEST).hexdigest()}",
    ]
    assert server.requests == []  # a copy already there is kept


@pytest.mark.parametrize(
    "mode, line",
    [
        ("html", "sent a web page, not the file"),
        ("endless", "sent more than 1000 bytes, the most kept unverified: cut off"),
        ("huge-length", "announces 10000000000 bytes, more than the 1000 kept unverified"),
    ],
)
def test_unverified_files_are_still_refused_when_not_a_file(server, tmp_path, monkeypatch,
                                                           mode, line):
    monkeypatch.setattr(fetch, "UNVERIFIED_MAX_BYTES", 1000)
    server.extra.update({"NDH/train.json": TRAIN, "NDH/test.json": TEST})
    server.behaviour["NDH/train.json"] = mode
    to = tmp_path / "data"
    result = run("ndh", "--to", to, "--mirror", server.url, "--unverified", "-q")
    assert result.exit_code == 1
    assert result.stderr.splitlines()[:3] == [
        f"NDH/test.json: fetched, unverified (no known SHA-256): {len(TEST)} bytes, SHA-256 "
        f"{hashlib.sha256(TEST).hexdigest()}",
        f"Error: 1 of 4 files not downloaded into {to}:",
        f"  NDH/train.json: {server.url}/NDH/train.json {line}",
    ]
    assert result.stderr.endswith(remedy(to) + "\n")
    assert tree(to) == ["NDH", "NDH/test.json", *VAL]


def test_ndh_from_a_mirror_folder(real_data, tmp_path):
    to = tmp_path / "data"
    result = run("ndh", "--to", to, "--mirror", real_data.as_uri(), "-q")
    assert result.exit_code == 0, result.stderr
    assert tree(to) == ["NDH", *VAL]
