"""``pp-r2r train`` on hostile inputs (issue 19): a dataset changed after its build, names that
lead out of it or out of the ``--r2r`` folder.

Each test asserts the one line of the error (exact stderr), the exit status, that the run
directory was not made, and that nothing outside the working folders was read or written
(:func:`hostile.confined`); a named pipe must not hang the command (:func:`hostile.no_hang`).
The dataset is checked before the run starts: the splits a run reads (train, val_seen,
val_unseen) are verified against the manifest then, not hours later at the evaluation.
"""

from __future__ import annotations

import os
import zipfile

import pytest
from click.testing import CliRunner

from hostile import ACCEPTED, DATASET_CASES, House, confined, house_dataset, no_hang, one_line
from pp_r2r.cli import cli
from pp_r2r.errors import InputError
from pp_r2r.io.jsonio import sha256_bytes
from pp_r2r.train.vocab import Vocab

pytest.importorskip("torch")

TINY = ["--hidden", "8", "--embed", "4", "--batch-size", "3", "--pool-batch-size", "3",
        "--max-steps", "6", "--min-count", "1", "--eval-every", "0", "--iters", "1"]


@pytest.fixture
def house(tmp_path) -> House:
    return house_dataset(tmp_path)


def _train(house: House, *args: str):
    r2r = house.root / "work"  # the R2R files the dataset was built from (the dataset is inside)
    argv = ["train", "--data", str(house.ds), "--r2r", str(r2r), "--connectivity",
            str(house.conn), "--out", str(house.out), "-q", *TINY, *args]
    with confined(house.root, house.out, r2r, *house.folders), no_hang():
        return CliRunner().invoke(cli, argv)


@pytest.mark.parametrize("case", sorted(DATASET_CASES))
def test_a_hostile_dataset_is_refused(house, case):
    message = DATASET_CASES[case](house)
    result = _train(house)
    assert (result.exit_code, result.stderr) == (1, f"Error: {message}\n")
    assert not house.out.exists()


@pytest.mark.slow  # seconds: make test-fast leaves it out
def test_no_verify_trains_on_a_changed_file(house):
    DATASET_CASES["changed-byte"](house)
    result = _train(house, "--no-verify")
    assert result.exit_code == 0, result.stderr
    assert (house.out / "results.json").is_file()


def test_a_changed_validation_split_is_refused_before_the_run_starts(house):
    val = house.ds / "R2R_val_seen.json"
    data = val.read_bytes()
    changed = data.replace(b'"go"', b'"gO"', 1)
    assert len(changed) == len(data) and changed != data
    val.write_bytes(changed)
    want = house.read_manifest()["splits"][1]["sha256"]
    result = _train(house)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {val}: not the file the manifest lists (rule 'checksum': {len(data)} bytes, "
        f"SHA-256 {sha256_bytes(changed)}; the manifest's splits record says {len(data)} bytes, "
        f"SHA-256 {want}) - the file changed after the build: check the dataset with pp-r2r "
        f"validate {house.ds}, or pass --no-verify to use it anyway\n")
    assert not house.out.exists()


@pytest.mark.parametrize("name, problem", [
    ("../bait/secret.json", "has a '..' part"),
    ("/etc/passwd", "is an absolute path"),
    ("R2R_train.json\x00", "holds a control character"),
    ("out/pp_r2r/1.0.0/R2R_train.json", "holds a '/' (a plain file name is expected)"),
])
def test_an_r2r_file_name_in_the_manifest_stays_in_the_r2r_folder(house, name, problem):
    m = house.read_manifest()
    m["inputs"]["annotations"][0]["file"] = name
    house.write_manifest(m)
    result = _train(house)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {house.manifest}: inputs.annotations[0]: field 'file': {name!r} {problem}"
        f"{ACCEPTED}\n")
    assert not house.out.exists()


@pytest.mark.slow  # seconds: make test-fast leaves it out
def test_a_link_in_the_r2r_folder_is_followed(house):
    """The --r2r folder is the user's own: a link there is theirs to make (the file's SHA-256
    is checked against the manifest's record all the same)."""
    r2r = house.root / "work" / "R2R_val_seen.json"
    moved = house.root / "elsewhere" / r2r.name
    moved.parent.mkdir()
    r2r.rename(moved)
    r2r.symlink_to(moved)
    with confined(house.root, house.out, house.root / "work", moved.parent, *house.folders):
        result = CliRunner().invoke(cli, [
            "train", "--data", str(house.ds), "--r2r", str(r2r.parent), "--connectivity",
            str(house.conn), "--out", str(house.out), "-q", *TINY])
    assert result.exit_code == 0, result.stderr


# --- checkpoints and feature files the user names (issue 27) ---


def _evil_pickle(path):
    import torch

    class Runs:
        def __reduce__(self):
            return (os.system, ("echo ran",))

    torch.save({"model": Runs(), "agent": {}}, path)


def _bomb(path):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("archive/data.pkl", bytes(64 << 20))


CHECKPOINTS = {
    "code": (_evil_pickle, "it holds objects other than tensors and plain data, which are "
             "never loaded"),
    "random-bytes": (lambda p: p.write_bytes(bytes(range(256)) * 40),
                     "not a checkpoint of pp-r2r train (not the zip archive torch.save writes)"),
    "inflates": (_bomb, "members would inflate to 67108864 bytes, more than the"),
    "fifo": (os.mkfifo, "not a regular file (a named pipe) - the checkpoint must be one"),
    "folder": (lambda p: p.mkdir(), "checkpoint not found"),  # a folder: its checkpoints/last.pt
}


@pytest.mark.parametrize("case", sorted(CHECKPOINTS))
def test_a_hostile_init_checkpoint_is_one_line_and_no_run_is_made(house, case):
    make, words = CHECKPOINTS[case]
    checkpoint = house.root / "work" / "init.pt"
    make(checkpoint)
    result = _train(house, "--init", str(checkpoint))
    assert result.exit_code == 1 and one_line(result.stderr), result.stderr
    assert words in result.stderr and str(checkpoint) in result.stderr
    assert "weights_only" not in result.stderr and "torch" not in result.stderr.replace(
        "torch.save", "")
    assert not house.out.exists()


def test_a_device_as_a_checkpoint_is_refused_unread():
    torch = pytest.importorskip("torch")
    from pp_r2r.errors import TrainError
    from pp_r2r.train.checkpoint import load_checkpoint

    with no_hang(), pytest.raises(TrainError) as err:
        load_checkpoint(torch, "/dev/zero")
    assert str(err.value) == ("/dev/zero: not a regular file (a device) - the checkpoint must be "
                              "one - pass a .pt file or the directory of a run that has "
                              "checkpoints/last.pt")


FEATURES = {
    "fifo": (os.mkfifo, "not a regular file (a named pipe) - the feature file must be one"),
    "binary": (lambda p: p.write_bytes(b"house\tA\t640\t480\t60\t\xff\xfe\x00\x81\n"),
               "line 1: not UTF-8 text (byte 20 of the line) - is it a binary file?"),  # 19 before
    "endless-line": (lambda p: p.write_bytes(b"A" * ((8 << 20) + 10)),
                     f"line 1: longer than {8 << 20} bytes - is it the right file?"),
    "five-fields": (lambda p: p.write_text("house\tA\t640\t480\t60\n"),
                    "line 1: 5 fields, expected 6"),
}


@pytest.mark.parametrize("case", sorted(FEATURES))
def test_a_hostile_feature_file_is_one_line_and_no_run_is_made(house, case):
    make, words = FEATURES[case]
    features = house.root / "work" / "features.tsv"
    make(features)
    result = _train(house, "--features", str(features))
    assert result.exit_code == 1 and one_line(result.stderr), result.stderr
    assert result.stderr.startswith(f"Error: {features}: ") and words in result.stderr
    assert not house.out.exists()


def test_a_device_as_a_feature_file_is_refused_unread(house):
    """``/dev/zero`` would never end: it is refused by what it is (``os.stat``), not read."""
    result = _train(house, "--features", "/dev/zero")
    assert (result.exit_code, result.stderr) == (
        1, "Error: /dev/zero: not a regular file (a device) - the feature file must be one\n")
    assert not house.out.exists()


@pytest.mark.parametrize("make, kind", [(os.mkfifo, "a named pipe"), (os.mkdir, "a folder")])
def test_resume_reads_whatever_is_in_place_of_the_checkpoint(house, make, kind):
    """A pipe or a folder at checkpoints/last.pt is refused in one line, and the run is kept: it
    is not taken for a run without a checkpoint yet, which would be started again."""
    assert _train(house).exit_code == 0
    last = house.out / "checkpoints" / "last.pt"
    last.unlink()
    make(last)
    before = sorted(p.name for p in house.out.iterdir())
    result = _train(house, "--resume", "--iters", "2")
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {last}: not a regular file ({kind}) - the checkpoint must be one - pass a "
        ".pt file or the directory of a run that has checkpoints/last.pt\n")
    assert sorted(p.name for p in house.out.iterdir()) == before


@pytest.mark.parametrize("name, what, iters", [("results.json", "results file", "1"),
                                              ("log.jsonl", "run log", "2")])
def test_resume_refuses_a_pipe_in_place_of_the_runs_record(house, name, what, iters):
    """What a resume reads of the run: the results of a finished run given the same --iters,
    the log of one trained on. A named pipe there is refused unread, in one line, and the run
    keeps its files."""
    assert _train(house).exit_code == 0
    (house.out / name).unlink()
    os.mkfifo(house.out / name)
    before = sorted(p.name for p in house.out.iterdir())
    result = _train(house, "--resume", "--iters", iters)
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {house.out / name}: not a regular file (a named pipe) - the {what} must be "
        "one\n")
    assert sorted(p.name for p in house.out.iterdir()) == before


def test_resume_refuses_a_log_shorter_than_the_checkpoint(house):
    """The log is cut to the checkpoint's iterations; a log with fewer complete lines (the
    last one cut short) cannot give the resumed run its first records."""
    assert _train(house, "--iters", "2").exit_code == 0
    log = house.out / "log.jsonl"
    log.write_bytes(log.read_bytes()[:-1])
    result = _train(house, "--resume", "--iters", "3")
    assert (result.exit_code, result.stderr) == (
        1, f"Error: {log}: 1 complete lines where the checkpoint has 2 iterations - the run "
        "cannot be resumed; start it again with --force\n")


def test_resume_refuses_a_log_line_that_is_not_json_and_leaves_the_log(house):
    assert _train(house, "--iters", "2").exit_code == 0
    log = house.out / "log.jsonl"
    log.write_bytes(b"{\n" + log.read_bytes().split(b"\n", 1)[1])
    before = log.read_bytes()
    result = _train(house, "--resume", "--iters", "3")
    assert result.exit_code == 1 and one_line(result.stderr), result.stderr
    assert result.stderr.startswith(f"Error: {log}: cannot read the run's log: ")
    assert log.read_bytes() == before


def test_a_vocabulary_that_is_a_pipe_is_refused_unread(tmp_path):
    """The vocab.json that an agent is loaded with (pp_r2r.train.loop.load_agent)."""
    os.mkfifo(tmp_path / "vocab.json")
    with no_hang(), pytest.raises(InputError, match=r"vocab.json: not a regular file \(a named "
                                  r"pipe\) - the vocabulary must be one$"):
        Vocab.load(tmp_path / "vocab.json")
