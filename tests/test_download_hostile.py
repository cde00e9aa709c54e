"""pp-r2r download refuses an answer that is not the file asked for (issue 19's hostile inputs).

A mirror, on a server or on disk, answers what it likes. Each test below makes one file of a
``r2r`` download hostile and asserts the one error line for it (exact stderr), the exit status,
and that nothing outside the working folders was read or written: every file the command opens
(recorded by an audit hook, on the thread that runs the command) lies in the target folder, the
mirror folder, or the installation (Python, the package), and the tree around them is unchanged.
A bait file outside them stands where a hostile answer points.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import urllib.parse
from pathlib import Path

import httpx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hostile import confined
from pp_r2r.download import RemoteFile, fetch_file, make_client
from pp_r2r.download.fetch import _disposition_name
from pp_r2r.io.names import UnsafeName, name_problem
from test_download import no_proxy, remedy, run, server, tree  # noqa: F401 (fixtures)

TARGET = "R2R/R2R_val_seen.json"
SIZE = 292714  # its size in pp_r2r/checksums/R2R.size
OTHERS = ["R2R/R2R_test.json", "R2R/R2R_train.json", "R2R/R2R_val_unseen.json"]


@pytest.fixture
def bait(tmp_path) -> Path:
    """A file outside every working folder that a hostile answer points at."""
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.json").write_text('{"secret": true}')
    return outside / "secret.json"


def failure(to: Path, line: str) -> str:
    return f"Error: 1 of 4 files not downloaded into {to}:\n  {TARGET}: {line}\n{remedy(to)}\n"


def got_the_others(to: Path) -> bool:
    return tree(to) == ["R2R", *OTHERS]


# --- over HTTP ---


@pytest.mark.parametrize(
    "mode, line",
    [
        ("huge-length", f"announces 10000000000 bytes, the file has {SIZE}"),
        ("endless", f"sent more than {SIZE} bytes, the size of the file: cut off"),
        ("short", f"announces 100 bytes, the file has {SIZE}"),
        ("short-unannounced", f"sent 100 bytes, the file has {SIZE}"),
        ("html-type", "answered with a web page (Content-Type: text/html), not the file"),
        ("html", "sent a web page, not the file"),
        ("redirect:ftp://127.0.0.1/R2R_val_seen.json",
         "redirects to ftp://127.0.0.1/R2R_val_seen.json: a redirect from http to ftp is refused"),
        ("redirect:/mirror/R2R/R2R_val_seen.json", "redirects more than 10 times"),
        ("redirect:http://[::1", "redirects to 'http://[::1', which is not an address"),
    ],
)
def test_refused_answers(server, tmp_path, bait, mode, line):
    to = tmp_path / "data"
    server.behaviour[TARGET] = mode
    with confined(tmp_path, to):
        result = run("r2r", "--to", to, "--mirror", server.url, "-q")
    assert (result.exit_code, result.stdout) == (1, "")
    assert result.stderr == failure(to, f"{server.url}/{TARGET} {line}")
    assert got_the_others(to)


def test_a_redirect_to_a_local_file_is_refused_and_the_file_not_read(server, tmp_path, bait):
    to = tmp_path / "data"
    server.behaviour[TARGET] = f"redirect:{bait.as_uri()}"
    with confined(tmp_path, to):
        result = run("r2r", "--to", to, "--mirror", server.url, "-q")
    assert result.exit_code == 1
    assert result.stderr == failure(
        to, f"{server.url}/{TARGET} redirects to {bait.as_uri()}: a redirect from http to file "
        "is refused")
    assert got_the_others(to)


@pytest.mark.parametrize(
    "header, name, why",
    [
        ('attachment; filename="../../outside/evil.json"', "../../outside/evil.json",
         "has a '..' part"),
        ("attachment; filename*=UTF-8''%2Ftmp%2Fevil.json", "/tmp/evil.json",
         "is an absolute path"),
        ('attachment; filename="R2R/evil.json"', "R2R/evil.json",
         "holds a '/' (a plain file name is expected)"),
        ("attachment; filename*=UTF-8''evil%00.json", "evil\x00.json",
         "holds a control character"),
    ],
)
def test_a_name_in_the_answer_that_leaves_the_target_is_refused(server, tmp_path, bait, header,
                                                                name, why):
    to = tmp_path / "data"
    server.behaviour[TARGET] = f"disposition:{header}"
    with confined(tmp_path, to):
        result = run("r2r", "--to", to, "--mirror", server.url, "-q")
    assert result.exit_code == 1
    assert result.stderr == failure(
        to, f"{server.url}/{TARGET}: the file name in its Content-Disposition: {name!r} {why} "
        "- only a plain relative file name inside its folder is accepted")
    assert got_the_others(to)
    assert not (tmp_path / "outside" / "evil.json").exists()


def test_a_plain_name_in_the_answer_is_not_used_as_the_file_name(server, real_data, tmp_path):
    server.behaviour[TARGET] = 'disposition:attachment; filename="index.html"'
    to = tmp_path / "data"
    result = run("r2r", "--to", to, "--mirror", server.url, "-q")
    assert result.exit_code == 0, result.stderr
    assert tree(to) == ["R2R", *sorted([TARGET, *OTHERS])]


# --- from a folder on disk ---


@pytest.fixture
def mirror(real_data, tmp_path) -> Path:
    """A copy of the R2R files in a mirror folder of this test's own."""
    folder = tmp_path / "mirror"
    (folder / "R2R").mkdir(parents=True)
    for rel in [TARGET, *OTHERS]:
        (folder / rel).write_bytes((real_data / rel).read_bytes())
    return folder


def _hostile(mirror: Path, bait: Path, kind: str) -> None:
    target = mirror / TARGET
    target.unlink()
    if kind == "symlink-out":
        target.symlink_to(bait)
    elif kind == "fifo":
        os.mkfifo(target)
    elif kind == "folder":
        target.mkdir()
    elif kind == "larger":
        target.write_bytes(b" " * (SIZE + 1))


@pytest.mark.parametrize(
    "kind, line",
    [
        ("symlink-out", "{mirror}: '{target}' leads out of {mirror} (through a symbolic link to "
                        "{bait}) - only files inside the folder are read"),
        ("fifo", "{url} is not a regular file, not the file"),
        ("folder", "{url} is a folder, not the file"),
        ("larger", f"{{url}} has {SIZE + 1} bytes, the file has {SIZE}"),
    ],
)
def test_refused_files_in_a_mirror_folder(mirror, tmp_path, bait, kind, line):
    _hostile(mirror, bait, kind)
    to = tmp_path / "data"
    with confined(tmp_path, to, mirror):
        result = run("r2r", "--to", to, "--mirror", mirror.as_uri(), "-q")
    assert result.exit_code == 1
    url = f"{mirror.as_uri()}/{TARGET}"
    message = line.format(mirror=mirror, target=TARGET, bait=bait, url=url)
    if kind == "symlink-out":
        message = f"the mirror folder {message}"
    assert result.stderr == failure(to, message)
    assert got_the_others(to)


def test_a_symlink_inside_the_mirror_folder_is_followed(mirror, real_data, tmp_path):
    (mirror / "R2R" / "copies").mkdir()
    (mirror / TARGET).rename(mirror / "R2R" / "copies" / "val_seen.json")
    (mirror / TARGET).symlink_to(mirror / "R2R" / "copies" / "val_seen.json")
    to = tmp_path / "data"
    result = run("r2r", "--to", to, "--mirror", mirror.as_uri(), "-q")
    assert result.exit_code == 0, result.stderr
    assert (to / TARGET).read_bytes() == (real_data / TARGET).read_bytes()
    assert not (to / TARGET).is_symlink()


# --- a property: no name in an answer reaches the file system ---

_NAME_PARTS = st.sampled_from(["..", ".", "/", "\\", "\x00", "\n", "a", "x.json", "C:", "~"])


@pytest.mark.slow  # seconds: make test-fast leaves it out
@settings(max_examples=200, deadline=None)
@given(name=st.lists(_NAME_PARTS, min_size=1, max_size=6).map("".join))
def test_no_name_in_an_answer_reaches_the_file_system(name):
    """Whatever name an answer gives, the only file written is the one the checksum list names,
    and an answer whose name is not a plain file name is refused before anything is written."""
    body = b'{"file": "the one asked for"}'
    remote = RemoteFile("r2r", "R2R/x.json", "http://mirror.test/R2R/x.json",
                        hashlib.sha256(body).hexdigest(), len(body))
    disposition = f"attachment; filename*=UTF-8''{urllib.parse.quote(name, safe='')}"

    def answer(request):
        return httpx.Response(200, headers={"Content-Disposition": disposition}, content=body)

    with tempfile.TemporaryDirectory() as top:
        to = Path(top) / "deep" / "to"
        to.mkdir(parents=True)
        with make_client(5, transport=httpx.MockTransport(answer)) as client:
            try:
                outcome = fetch_file(remote, to, client, backoff=0)
            except UnsafeName:
                outcome = None
        everything = sorted(str(p.relative_to(top)) for p in Path(top).rglob("*"))
    # The name as a client that honours Content-Disposition reads it (email's parser).
    if name_problem(_disposition_name(disposition)) is None:
        assert outcome is not None and outcome.fetched
        assert everything == ["deep", "deep/to", "deep/to/R2R", "deep/to/R2R/x.json"]
    else:
        assert outcome is None
        assert everything == ["deep", "deep/to"]  # not even the R2R/ folder
