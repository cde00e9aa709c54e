"""Issue 17, a new user's first hour: what each command says when the user's inputs are not
what they think, where the connectivity graphs are found, Ctrl-C, colour, the build's bar and
the one overwrite rule (the Quick start itself: tests/test_doc_examples.py)."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import orjson
import pytest
from click.testing import CliRunner

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan
from pp_r2r.cli import cli
from pp_r2r.cli import _common

ROOT = Path(__file__).resolve().parent.parent
PP_R2R = Path(sys.executable).parent / "pp-r2r"


def run(*args, **kw):
    return CliRunner().invoke(cli, [str(a) for a in args], **kw)


@pytest.fixture
def built(house_inputs, tmp_path):
    """A house dataset built with the command line: ``(dataset, connectivity folder)``."""
    conn, files = house_inputs
    r = run("build", "--connectivity", conn, *files, "--out", tmp_path / "out", "-q",
            "--radius", "none")
    assert r.exit_code == 0, r.output
    return tmp_path / "out" / "pp_r2r" / "1.0.0", conn


# --- point 2: a missing dataset says so, exit 1 in every command ----------------------------

MISSING = "/nonexistent/x"
NOT_THERE = (f"Error: {MISSING}: no such dataset directory or split file - pass the "
             "OUT/NAME/VERSION folder that pp-r2r build wrote, or a split file\n")
NOT_FOUND = (f"Error: {MISSING}: dataset directory not found - pass the OUT/NAME/VERSION "
             "folder that pp-r2r build wrote\n")


@pytest.mark.parametrize("args, stderr", [
    (("eval", "--dataset", MISSING, "--split", "val_seen", "--stop"), NOT_THERE),
    (("eval", "--dataset", MISSING, "--split", "val_seen", "--stop", "--connectivity", "/c"),
     NOT_THERE),
    (("render", MISSING, "--id", "1"), NOT_THERE),
    (("stats", MISSING), NOT_FOUND),
    (("validate", MISSING), NOT_FOUND),
    (("export", MISSING, "--to", "r2r-uno", "--out", "/nonexistent/o"), NOT_FOUND),
    (("train", "--data", MISSING, "--r2r", "/nonexistent/r", "--out", "/nonexistent/run"),
     NOT_THERE),
])
def test_a_missing_dataset_says_so_and_exits_1(args, stderr):
    r = run(*args)
    assert (r.exit_code, r.stderr) == (1, stderr)


# --- point 3: the connectivity the build read is found again --------------------------------

def test_build_records_the_connectivity_folder(built):
    dataset, conn = built
    manifest = orjson.loads((dataset / "manifest.json").read_bytes())
    assert manifest["inputs"]["connectivity_folder"] == os.path.abspath(conn)


@pytest.mark.parametrize("command", ["eval", "render", "stats", "validate"])
def test_commands_find_the_connectivity_without_the_option(built, tmp_path, command):
    dataset, _ = built
    args = {
        "eval": ("eval", "--dataset", dataset, "--split", "val_seen", "--oracle", "-q"),
        "render": ("render", dataset, "--id", "7", "-o", tmp_path / "f.svg", "-q"),
        "stats": ("stats", dataset, "--table", "1"),
        "validate": ("validate", dataset),
    }[command]
    r = run(*args)
    assert r.exit_code == 0, r.output
    if command == "validate":
        assert r.stdout.endswith("graph checks on 1 scan\n")
    if command == "stats":
        assert r.stderr == ""  # no "R2R distance unknown": the graphs were found


def test_the_environment_variable_is_looked_in_and_verified(built, tmp_path, monkeypatch):
    dataset, conn = built
    moved = conn.rename(tmp_path / "elsewhere")
    r = run("eval", "--dataset", dataset, "--split", "val_seen", "--stop", "-q")
    assert r.exit_code == 1
    assert r.stderr == (
        f"Error: {dataset}: the connectivity graphs it was built from were not found (looked "
        "by SHA-256 in $PP_R2R_CONNECTIVITY, not set, in the folder the build recorded in its "
        "manifest and in the demo sample) - pass --connectivity DIR, or set "
        "PP_R2R_CONNECTIVITY=DIR\n")
    monkeypatch.setenv("PP_R2R_CONNECTIVITY", str(moved))
    assert run("eval", "--dataset", dataset, "--split", "val_seen", "--stop", "-q").exit_code == 0
    # a folder whose files differ is not the one
    other = tmp_path / "other"
    write_scan(other, "house", {**HOUSE, "t": (5, 0)}, HOUSE_EDGES)
    monkeypatch.setenv("PP_R2R_CONNECTIVITY", str(other))
    r = run("eval", "--dataset", dataset, "--split", "val_seen", "--stop", "-q")
    assert r.exit_code == 1 and f"in $PP_R2R_CONNECTIVITY ({other})," in r.stderr


def test_train_finds_the_connectivity_of_its_dataset(built, house_inputs):
    from pp_r2r.train.data import resolve_sources

    dataset, conn = built
    sources = resolve_sources(data=dataset, r2r=house_inputs[1][0].parent)
    assert sources.connectivity == Path(os.path.abspath(conn))


# --- point 6: inputs that are not what the user thinks --------------------------------------

def build_cli(conn, tmp_path, *files, **kw):
    return run("build", "--connectivity", conn, *files, "--out", tmp_path / "out", "--force",
               "--radius", "none", **kw)


def test_an_input_named_as_a_release_file_but_edited_is_warned(house_inputs, tmp_path):
    conn, files = house_inputs
    r = build_cli(conn, tmp_path, files[1])
    assert r.exit_code == 0
    digest = __import__("hashlib").sha256(files[1].read_bytes()).hexdigest()
    assert r.stderr.splitlines() == [
        "val_seen: 1 of 1 paths perturbable, 2 episodes; R2R_val_seen.json: not a known R2R or "
        "NDH release",
        f"Warning: val_seen: {files[1]} is not the R2R release's R2R_val_seen.json (SHA-256 "
        f"{digest[:12]}..., not b9fa5a68e28e...): an edited copy or another version - the "
        "dataset built from it is not the published PP-R2R",
    ]
    manifest = orjson.loads((tmp_path / "out/pp_r2r/1.0.0/manifest.json").read_bytes())
    assert manifest["inputs"]["annotations"][0]["release"] is None


def test_another_file_is_said_to_be_no_known_release(house_inputs, tmp_path):
    conn, _ = house_inputs
    mine = write_json(tmp_path / "mine_val_seen.json", [house_entry(7, ["f", "b", "c"])])
    r = build_cli(conn, tmp_path, mine)
    assert (r.exit_code, r.stderr) == (0, "val_seen: 1 of 1 paths perturbable, 2 episodes; "
                                          "mine_val_seen.json: not a known R2R or NDH release\n")


@pytest.mark.parametrize("extra", [(), ("--path-field", "planner_path")])
def test_a_missing_input_is_named_whatever_the_options(house_inputs, tmp_path, extra):
    """Not "--path-field is for NDH input": the format is guessed from the files that are
    there, so the one that is not is named first."""
    conn, files = house_inputs
    gone = tmp_path / "NDH" / "val_unseen.json"
    r = build_cli(conn, tmp_path, files[1], gone, *extra)
    assert (r.exit_code, r.stderr) == (1, f"Error: {gone}: annotation file not found\n")
    assert not (tmp_path / "out" / "pp_r2r").exists()


@pytest.mark.parametrize("extra", [(), ("--radius", "none")])
def test_stats_of_an_annotation_file_asks_for_the_connectivity(house_inputs, extra):
    """Not "not a dataset directory", nor, with a build option, "a dataset directory keeps
    the radius": the file is said to be an annotation file, and what it needs."""
    _, files = house_inputs
    r = run("stats", files[1], *extra)
    assert r.exit_code == 2
    assert r.stderr.splitlines()[-1] == (
        f"Error: {files[1]}: an annotation file, not a dataset directory - annotation files "
        "are built first and need --connectivity DIR (the folder of {scan}_connectivity.json):"
        f" pp-r2r stats --connectivity DIR {files[1]}")


def test_an_empty_array_is_an_error(house_inputs, tmp_path):
    conn, _ = house_inputs
    empty = write_json(tmp_path / "R2R_val_seen.json", [])
    r = build_cli(conn, tmp_path, empty)
    assert (r.exit_code, r.stderr) == (1, f"Error: {empty}: no entries (an empty array) - "
                                          "nothing to build; pass a split's annotation file\n")
    assert not (tmp_path / "out" / "pp_r2r").exists()


def test_entries_without_instructions_build_with_a_warning(house_inputs, tmp_path):
    conn, _ = house_inputs
    bare = [{k: v for k, v in house_entry(7, ["f", "b", "c"]).items() if k != "instructions"}]
    f = write_json(tmp_path / "paths_val_seen.json", bare)
    r = build_cli(conn, tmp_path, f)
    assert r.exit_code == 0
    assert r.stderr.splitlines()[1] == (
        f"Warning: val_seen: no entry of {f} has an instruction field ('instructions', "
        "'instruction', 'dialog_history'): its 2 episodes cannot be scored by pp-r2r eval or "
        "trained on - is it an R2R-family annotation file?")
    r = run("eval", "--dataset", tmp_path / "out/pp_r2r/1.0.0", "--split", "val_seen",
            "--oracle", "-q")
    assert r.exit_code == 1 and "no instruction to score (no field 'instructions', " \
        "'instruction' or 'dialog_history')" in r.stderr


@pytest.mark.parametrize("field, value", [("instruction", "go to the kitchen"),
                                          ("dialog_history", [{"message": "where to?"}])])
def test_rxr_and_ndh_instruction_fields_are_built_and_scored(house_inputs, tmp_path, field,
                                                             value):
    conn, _ = house_inputs
    entry = {k: v for k, v in house_entry(7, ["f", "b", "c"]).items() if k != "instructions"}
    f = write_json(tmp_path / "other_val_seen.json", [dict(entry, **{field: value})])
    r = build_cli(conn, tmp_path, f)
    assert r.exit_code == 0 and "Warning" not in r.stderr
    manifest = orjson.loads((tmp_path / "out/pp_r2r/1.0.0/manifest.json").read_bytes())
    assert manifest["splits"][0]["num_instructions"] == 2
    r = run("eval", "--dataset", tmp_path / "out/pp_r2r/1.0.0", "--split", "val_seen",
            "--oracle", "--format", "json", "-q")
    assert r.exit_code == 0, r.output
    assert orjson.loads(r.stdout)["num_episodes"] == 2
    assert run("validate", tmp_path / "out/pp_r2r/1.0.0").exit_code == 0


def test_a_vln_ce_file_is_named(house_inputs, tmp_path):
    conn, _ = house_inputs
    f = write_json(tmp_path / "R2R_VLNCE_v1-3_val_seen.json",
                   {"episodes": [{"episode_id": 1, "reference_path": [[0, 0, 0]]}]})
    r = build_cli(conn, tmp_path, f)
    assert (r.exit_code, r.stderr) == (1, (
        f"Error: {f}: top level is a dict, expected an array of entries - it looks like a "
        'VLN-CE file ({"episodes": [...]}, continuous environments, positions in metres): '
        "pp-r2r reads the discrete R2R-family files, an array of entries with scan, path "
        "(viewpoint ids) and path_id, such as R2R_val_seen.json of the R2R release (pp-r2r "
        "download)\n"))


@pytest.mark.realdata
def test_an_edited_r2r_release_file_is_warned_and_the_release_named(real_data, tmp_path):
    """The issue's case: R2R_val_seen.json with 10 entries dropped and 50 distances changed."""
    entries = orjson.loads((real_data / "R2R" / "R2R_val_seen.json").read_bytes())
    edited = entries[10:]
    for e in edited[:50]:
        e["distance"] += 0.5
    f = write_json(tmp_path / "edited" / "R2R_val_seen.json", edited)
    conn = real_data / "connectivity"
    r = build_cli(conn, tmp_path, f)
    assert r.exit_code == 0, r.output
    warning = [line for line in r.stderr.splitlines() if line.startswith("Warning:")]
    assert len(warning) == 1 and warning[0].startswith(
        f"Warning: val_seen: {f} is not the R2R release's R2R_val_seen.json (SHA-256 ")
    r = build_cli(conn, tmp_path, real_data / "R2R" / "R2R_val_seen.json")
    assert r.exit_code == 0 and "Warning" not in r.stderr
    assert r.stderr.endswith("; R2R_val_seen.json: the R2R release\n")
    manifest = orjson.loads((tmp_path / "out/pp_r2r/1.0.0/manifest.json").read_bytes())
    assert manifest["inputs"]["annotations"][0]["release"] == "R2R/R2R_val_seen.json"


# --- point 8: the bar, colour, Ctrl-C --------------------------------------------------------

class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_the_build_bar_counts_paths_with_a_total(house_inputs, tmp_path, monkeypatch):
    from conftest import sources
    from pp_r2r.builder import build_dataset

    conn, files = house_inputs
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    build_dataset(conn, sources(files), tmp_path / "out",
                  progress=lambda it, label: _common.progress(it, label, True))
    # 4 input paths, counted in paths (the bar is cleared at the end: leave=False)
    assert terminal.getvalue().startswith("\rperturbing:   0%|          | 0/4 [00:00<?, ?path/s]")


def test_colour_only_on_a_terminal_and_never_with_no_color(monkeypatch):
    monkeypatch.delenv("NO_COLOR", raising=False)
    assert _common.use_colour(_Terminal()) and not _common.use_colour(io.StringIO())
    monkeypatch.setenv("NO_COLOR", "1")
    assert not _common.use_colour(_Terminal())
    monkeypatch.delenv("NO_COLOR")
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    _common.warn("careful")
    assert terminal.getvalue() == "\x1b[33m\x1b[1mWarning:\x1b[0m careful\n"


def test_ctrl_c_in_a_command_is_one_line_and_130(house_inputs, tmp_path, monkeypatch):
    import pp_r2r.builder

    def interrupted(*args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(pp_r2r.builder, "build_dataset", interrupted)
    conn, files = house_inputs
    r = run("build", "--connectivity", conn, *files, "--out", tmp_path / "out")
    assert (r.exit_code, r.stderr) == (130, "\nInterrupted (Ctrl-C).\n")


def _interrupt(args, after: float, cwd, started) -> subprocess.CompletedProcess:
    """Run ``pp-r2r ARGS`` in a process group of its own and send the group SIGINT ``after``
    seconds after path ``started`` appears, as a terminal's Ctrl-C does (the pool's workers get
    it too)."""
    p = subprocess.Popen([str(PP_R2R), *map(str, args)], cwd=cwd, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 60
    while not started.exists() and time.monotonic() < deadline:
        time.sleep(0.005)
    time.sleep(after)
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=60)
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


@pytest.mark.slow  # make test-fast leaves it out (a process started and interrupted)
def test_ctrl_c_while_starting_is_one_line_and_130(tmp_path):
    """The SIGINT lands while the program is still importing: the program says on a socket
    (pp_r2r._startup.STARTUP_FD) when its handler is in place and waits; the signal is sent
    then, whatever the machine's load."""
    import socket

    from pp_r2r._startup import STARTUP_FD

    ours, theirs = socket.socketpair()
    env = {**os.environ, STARTUP_FD: str(theirs.fileno())}
    p = subprocess.Popen([str(PP_R2R), "build", "--out", str(tmp_path / "out")], cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                         pass_fds=[theirs.fileno()], start_new_session=True)
    theirs.close()
    ours.settimeout(60)
    assert ours.recv(1) == b"r"
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=60)
    ours.close()
    assert (p.returncode, err.decode(), out) == (130, "\nInterrupted (Ctrl-C).\n", b"")
    assert not (tmp_path / "out").exists()


@pytest.mark.realdata
def test_ctrl_c_during_a_build_with_workers_is_one_line_and_130(real_data, tmp_path):
    r2r = real_data / "R2R"
    # --deletions 3: a build of many seconds even on an idle machine, so that the Ctrl-C half a
    # second after the dataset's temporary folder appears lands while the workers run, however
    # slow the machine (the build stops there: the rest of it costs nothing)
    r = _interrupt(["build", "--connectivity", real_data / "connectivity", *sorted(r2r.glob(
        "R2R_*.json")), "--workers", "2", "--deletions", "3", "--out", tmp_path / "out"], 0.5,
        tmp_path, started=tmp_path / "out" / "pp_r2r")
    assert (r.returncode, r.stderr.decode()) == (130, "\nInterrupted (Ctrl-C).\n")
    left = tmp_path / "out" / "pp_r2r"
    assert not left.exists() or list(left.iterdir()) == []  # no dataset, no temporary folder


# --- point 9: one overwrite rule ------------------------------------------------------------

def test_outputs_that_exist_are_replaced_only_with_force(built, tmp_path):
    dataset, _ = built
    taken = tmp_path / "taken.json"
    for args in (("stats", dataset, "--out", taken),
                 ("eval", "--dataset", dataset, "--split", "val_seen", "--oracle", "-q",
                  "--per-episode", taken),
                 ("render", dataset, "--id", "7", "-o", tmp_path / "taken.svg", "-q")):
        (tmp_path / "taken.svg").write_text("mine")
        taken.write_text("mine")
        r = run(*args)
        path = args[args.index("-o") + 1] if "-o" in args else taken
        assert (r.exit_code, r.stderr) == (
            1, f"Error: {path} already exists - pass --force to replace it\n"), args
        assert Path(path).read_text() == "mine"
        assert run(*args, "--force").exit_code == 0
        assert Path(path).read_text() != "mine"


# --- points 1, 5 and 9: the words of --help and of the hints --------------------------------

COMMANDS = ["build", "download", "eval", "export", "render", "stats", "train", "train-report",
            "validate"]


def test_top_level_help_gives_each_first_sentence_whole():
    text = " ".join(run("--help").stdout.split())
    for name in COMMANDS:
        first = cli.commands[name].help.split("\n\n")[0]
        sentence = " ".join(first.split()).split(". ")[0].rstrip(".") + "."
        assert f"{name} {sentence}" in text
    assert "..." not in text.split("Commands:")[1]


@pytest.mark.parametrize("name", COMMANDS)
def test_help_examples_name_what_make_data_writes(name):
    text = run(name, "--help").stdout
    assert "out/pp_r2r/1.0.0" not in text
    if name != "download":  # its example fetches into data/ and builds from there
        assert " data/connectivity" not in text
    assert "pp-r2r[" not in text and "machines" not in text


def test_build_radius_help_says_which_value_is_the_paper():
    text = " ".join(run("build", "--help").stdout.split())
    assert ("none reproduces the paper's Tables 1-2; mean, the default, is the paper's stated "
            "definition (Section C.2).") in text
