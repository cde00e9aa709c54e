"""``pp_r2r.io.files``, the one way a command opens a file the user names (issue 27): what is
not a regular file is refused by what it is and never opened, a file past its size bound is
refused from its size, a line past its bound is refused without being held, and text that is
not UTF-8 is one line naming the file and the line.
"""

from __future__ import annotations

import gzip
import os
import sys
import threading

import pytest

from hostile import no_hang
from pp_r2r.errors import InputError
from pp_r2r.io import files
from pp_r2r.io.files import (check_regular, gunzip_bounded, leftover_pid, open_user_file,
                             read_user_bytes, remove_dead_leftovers, text_lines)

_opened: list = []


def _audit(event, args):
    if event == "open" and _opened and threading.get_ident() == _opened[0]:
        _opened.append(os.fsdecode(args[0]) if isinstance(args[0], (str, bytes)) else args[0])


sys.addaudithook(_audit)


def _opens(call) -> list:
    """What ``call()`` opened (audit events of this thread), and its error."""
    _opened[:] = [threading.get_ident()]
    try:
        call()
    except InputError as err:
        return [_opened[1:], str(err)]
    finally:
        seen = _opened[1:]
        _opened.clear()
    return [seen, None]


@pytest.mark.parametrize("make, kind", [
    (os.mkfifo, "a named pipe"),
    (os.mkdir, "a folder"),
])
def test_what_is_not_a_regular_file_is_refused_unopened(tmp_path, make, kind):
    path = tmp_path / "input.json"
    make(path)
    with no_hang():
        opened, error = _opens(lambda: read_user_bytes(path, "annotation file"))
    assert opened == []  # looked at with os.stat only
    assert error == f"{path}: not a regular file ({kind}) - the annotation file must be one"


def test_a_device_is_refused_unopened():
    with no_hang():
        opened, error = _opens(lambda: read_user_bytes("/dev/zero", "feature file"))
    assert opened == []
    assert error == "/dev/zero: not a regular file (a device) - the feature file must be one"


def test_a_link_to_a_pipe_is_a_pipe(tmp_path):
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "link.json").symlink_to(tmp_path / "fifo")
    with no_hang(), pytest.raises(InputError, match="a named pipe"):
        read_user_bytes(tmp_path / "link.json")


def test_a_pipe_swapped_in_after_the_check_is_refused_without_waiting(tmp_path, monkeypatch):
    """The open is non-blocking and what was opened is looked at again."""
    path = tmp_path / "x.json"
    os.mkfifo(path)
    monkeypatch.setattr(files, "check_regular", lambda *a, **k: None)
    with no_hang(), pytest.raises(InputError, match=r"not a regular file \(a named pipe\)"):
        with open_user_file(path, "file"):
            pass


def test_a_file_past_its_bound_is_refused_from_its_size(tmp_path):
    path = tmp_path / "big.json"
    path.write_bytes(b"x" * 101)
    assert read_user_bytes(path, limit=101) == b"x" * 101
    with pytest.raises(InputError) as err:
        read_user_bytes(path, "config", limit=100)
    assert str(err.value) == (f"{path}: 101 bytes, more than the 100 bytes a config may have - "
                              "is it the right file?")


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(InputError) as err:
        check_regular(tmp_path / "none.tsv", "feature file")
    assert str(err.value) == f"{tmp_path / 'none.tsv'}: feature file not found"


def test_a_name_with_a_newline_stays_one_line(tmp_path):
    with pytest.raises(InputError) as err:
        check_regular(tmp_path / "a\nb.json", "file")
    assert "\n" not in str(err.value) and "a\\nb.json" in str(err.value)


def _lines(tmp_path, data: bytes, limit: int):
    path = tmp_path / "t.tsv"
    path.write_bytes(data)
    with open_user_file(path) as (f, _):
        return list(text_lines(f, path, limit))


def test_lines_are_read_within_their_bound(tmp_path):
    assert _lines(tmp_path, b"ab\nc\r\n\nef", 2) == [(1, "ab"), (2, "c"), (3, ""), (4, "ef")]
    with pytest.raises(InputError, match=r"t.tsv: line 2: longer than 2 bytes"):
        _lines(tmp_path, b"ab\nabc\n", 2)
    with pytest.raises(InputError, match=r"line 1: longer than 4 bytes"):
        _lines(tmp_path, b"\0" * 100, 4)  # no newline at all: stopped at the bound


def test_text_that_is_not_utf8_is_one_line_naming_the_file_and_the_line(tmp_path):
    with pytest.raises(InputError) as err:
        _lines(tmp_path, b"fine\nab\xff\n", 100)
    assert str(err.value) == (f"{tmp_path / 't.tsv'}: line 2: not UTF-8 text (byte 3 of the "
                              "line) - is it a binary file?")


def test_gzip_is_inflated_within_its_bound():
    assert gunzip_bounded(gzip.compress(b"ab") + gzip.compress(b"cd"), "x.gz", 4) == b"abcd"
    with pytest.raises(InputError, match="inflates to more than the 1000 bytes"):
        gunzip_bounded(gzip.compress(bytes(10**7)), "x.gz", 1000)
    with pytest.raises(InputError, match="cut short"):
        gunzip_bounded(gzip.compress(b"abc" * 100)[:-12], "x.gz", 1000)


def test_leftovers_of_a_dead_writer_are_removed_and_no_others(tmp_path):
    import subprocess

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    dead = tmp_path / f".R2R_train.json.pid{child.pid}.ab_12.part"
    mine = tmp_path / f".R2R_train.json.pid{os.getpid()}.cd_34.part"
    alive = tmp_path / f".1.0.0.pid{os.getppid()}.ef_56.incomplete"
    nameless = tmp_path / ".R2R_train.json.gh78.part"
    other = tmp_path / "R2R_train.json"
    for p in (dead, mine, nameless, other):
        p.write_bytes(b"x")
    alive.mkdir()
    (tmp_path / f".1.0.0.pid{child.pid}.ij_90.incomplete").mkdir()
    assert leftover_pid(dead.name, ".part") == child.pid
    assert remove_dead_leftovers(tmp_path, ".part") == [str(dead)]
    assert remove_dead_leftovers(tmp_path, ".incomplete") == [
        str(tmp_path / f".1.0.0.pid{child.pid}.ij_90.incomplete")]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        p.name for p in (mine, alive, nameless, other))
