"""``pp-r2r build`` when writing fails or a name cannot be a file name (issue 27).

* An OS error while the dataset is written (no space left, a file-size limit, no permission, a
  read-only file system) is one line naming the path, exit status 1, and nothing is left: the
  error is injected at the write call, and the file-size limit is also met for real
  (``RLIMIT_FSIZE`` in a child process).
* A build killed with SIGKILL leaves its ``.VERSION.pidPID.XXXX.incomplete`` folder; the next build
  in the same folder removes it (its writer is gone), and keeps that of a build still running.
* A name that cannot be a file name is refused: ``--name`` is a usage error (exit status 2), an
  annotation file whose name holds a newline or a byte that is not UTF-8 is exit status 1 with
  the file named, before anything is written.
"""

from __future__ import annotations

import errno
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan
from hostile import no_hang, one_line
from pp_r2r.builder import writer
from pp_r2r.cli import cli


@pytest.fixture
def work(tmp_path) -> Path:
    write_scan(tmp_path / "connectivity", "house", HOUSE, HOUSE_EDGES)
    write_json(tmp_path / "R2R_train.json", [house_entry(1, ["a", "b", "c", "d"]),
                                             house_entry(2, ["e", "f", "g"])])
    return tmp_path


def _argv(work: Path, *extra: str, inputs=None) -> list[str]:
    inputs = [str(work / "R2R_train.json")] if inputs is None else inputs
    return ["build", "--connectivity", str(work / "connectivity"), *inputs, "--radius", "none",
            "--out", str(work / "out"), "-q", "--workers", "1", *extra]


def _build(work: Path, *extra: str, inputs=None):
    with no_hang():
        return CliRunner().invoke(cli, _argv(work, *extra, inputs=inputs))


def _failing_file(code: int):
    class Failing(io.FileIO):
        def write(self, data):
            raise OSError(code, os.strerror(code))  # as a full disk answers: no file named

    return Failing


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EFBIG, errno.EACCES, errno.EROFS])
def test_an_os_error_while_writing_a_split_is_one_line(work, monkeypatch, code):
    monkeypatch.setattr(writer, "open", lambda path, mode, buffering=-1:
                        _failing_file(code)(path, mode), raising=False)
    result = _build(work)
    target = work / "out" / "pp_r2r" / "1.0.0"
    assert (result.exit_code, result.stderr) == (
        1, f"Error: cannot write {target / 'R2R_train.json'}: {os.strerror(code)} - the build "
        "stopped and left nothing behind\n")
    assert not (work / "out").exists()


def test_an_os_error_while_writing_the_manifest_is_one_line(work, monkeypatch):
    real = Path.write_bytes

    def full(self, data):
        if self.name == "manifest.json":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full)
    result = _build(work)
    target = work / "out" / "pp_r2r" / "1.0.0"
    assert (result.exit_code, result.stderr) == (
        1, f"Error: cannot write {target / 'manifest.json'}: No space left on device - the "
        "build stopped and left nothing behind\n")
    assert not (work / "out").exists()


def test_a_file_size_limit_met_for_real_is_one_line(work):
    """``ulimit -f`` in a child process: the kernel refuses the write past it (EFBIG)."""
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_FSIZE, (300, 300)); "
            "from pp_r2r.cli import cli; cli(sys.argv[1:], prog_name='pp-r2r')")
    done = subprocess.run([sys.executable, "-c", code, *_argv(work)], capture_output=True,
                          text=True, timeout=120, cwd=work)
    assert done.returncode == 1, done.stderr
    assert one_line(done.stderr), done.stderr
    assert done.stderr.startswith(f"Error: cannot write {work / 'out' / 'pp_r2r' / '1.0.0'}")
    assert "File too large" in done.stderr
    assert not (work / "out").exists()


def _killed_build(folder: Path) -> Path:
    """A child process that starts writing ``folder/1.0.0`` and is killed with SIGKILL."""
    code = ("import os, signal, sys; from pathlib import Path; "
            "from pp_r2r.builder.writer import output_directory\n"
            "with output_directory(Path(sys.argv[1]) / '1.0.0', force=True) as tmp:\n"
            "    (tmp / 'R2R_train.json').write_bytes(b'[')\n"
            "    os.kill(os.getpid(), signal.SIGKILL)\n")
    child = subprocess.Popen([sys.executable, "-c", code, str(folder)])
    assert child.wait(timeout=60) == -9
    (left,) = [p for p in folder.iterdir() if p.name.endswith(".incomplete")]
    assert left.name.startswith(f".1.0.0.pid{child.pid}.")  # the writer's pid in its name
    return left


def test_a_killed_builds_leftover_is_removed_by_the_next_build(work):
    folder = work / "out" / "pp_r2r"
    left = _killed_build(folder)
    alive = folder / f".1.0.0.pid{os.getppid()}.abc123.incomplete"  # a running build's: kept
    alive.mkdir()
    result = _build(work)
    assert result.exit_code == 0, result.stderr
    assert not left.exists()
    assert alive.is_dir()
    assert sorted(p.name for p in folder.iterdir()) == [alive.name, "1.0.0"]


def test_a_force_rebuild_sweeps_leftovers_too(work):
    assert _build(work).exit_code == 0
    folder = work / "out" / "pp_r2r"
    left = _killed_build(folder)
    result = _build(work, "--force")
    assert result.exit_code == 0, result.stderr
    assert not left.exists()
    assert [p.name for p in folder.iterdir()] == ["1.0.0"]


@pytest.mark.parametrize("name, why", [
    ("../../x", "holds a path separator"),
    ("a\nb", "holds a control character (a newline, a tab, ...)"),
    ("..", "is '.' or '..'"),
    ("a b", "holds another character"),
    ("caf\udce9", "holds a byte that is not UTF-8"),
])
def test_a_name_option_that_cannot_be_a_file_name_is_a_usage_error(work, name, why):
    result = _build(work, "--name", name)
    assert result.exit_code == 2
    assert f"Invalid value for '--name': " in result.stderr
    assert why in result.stderr
    assert not (work / "out").exists()


@pytest.mark.parametrize("name, shown", [
    (b"R2R_train\n.json", "'{}/R2R_train\\n.json'"),
    (b"R2R_tr\xffain.json", "'{}/R2R_tr\\udcffain.json'"),
])
def test_an_input_whose_name_cannot_be_a_file_name_is_refused(work, name, shown):
    path = os.path.join(os.fsencode(work), name)
    with open(path, "wb") as f:
        f.write((work / "R2R_train.json").read_bytes())
    result = _build(work, inputs=[os.fsdecode(path)])
    why = ("holds a control character (a newline, a tab, ...)" if b"\n" in name
           else "holds a byte that is not UTF-8")
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {shown.format(work)}: its file name {why} - the file written from it "
        "keeps its name: rename the file\n")
    assert not (work / "out").exists()


def test_an_os_error_no_command_caught_is_one_line(work, monkeypatch):
    """The last net: any command that meets an OS error while writing prints one line naming
    the path (exit status 1), not a traceback."""
    import pp_r2r.builder

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "elsewhere/out.json")

    monkeypatch.setattr(pp_r2r.builder, "build_dataset", full)
    result = _build(work)
    assert (result.exit_code, result.stderr) == (
        1, "Error: cannot write elsewhere/out.json: No space left on device\n")


def test_a_json_lines_input_with_an_endless_line_is_refused_at_the_bound(work):
    from pp_r2r.io.annotations import ENTRY_LINE_LIMIT

    path = work / "R2R_train.jsonl"
    path.write_bytes(b'{"path_id": 1, "x": "' + b"a" * ENTRY_LINE_LIMIT)
    result = _build(work, inputs=[str(path)])
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {path}: line 1: longer than {ENTRY_LINE_LIMIT} bytes - is it the right "
        "file?\n")
    assert not (work / "out").exists()


def test_a_connectivity_folder_the_manifest_cannot_record_is_a_usage_error(work):
    """The manifest (UTF-8 JSON) records the connectivity folder: a path with a byte that is
    not UTF-8 is refused before anything is read."""
    odd = os.path.join(os.fsencode(work), b"conn\xff")
    os.rename(work / "connectivity", odd)
    argv = _argv(work)
    argv[argv.index("--connectivity") + 1] = os.fsdecode(odd)
    result = CliRunner().invoke(cli, argv)
    assert result.exit_code == 2
    assert ("Invalid value for '--connectivity': " in result.stderr
            and "holds a byte that is not UTF-8" in result.stderr)
    assert not (work / "out").exists()


@pytest.mark.parametrize("version", ["1.0.0\n", "../1.0.0", "1.0"])
def test_a_version_that_is_not_one_is_a_usage_error(work, version):
    result = _build(work, "--version", version)
    assert result.exit_code == 2 and "Invalid value for '--version'" in result.stderr
    assert not (work / "out").exists()
