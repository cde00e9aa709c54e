"""Every command example of README.md and docs/ runs as written, or says why it cannot.

The examples are read from the Markdown at run time: each fenced block labelled ``sh``,
``bash``, ``shell`` or ``console`` in README.md, docs/*.md and docs/agents/*.md. A block that
cannot run here carries ``<!-- not run: REASON -->`` on the line just before its fence (a GPU,
the network, an agent codebase's checkout); every other block is run, so that no example can
drift without a test failing. A command written in a block without such a label fails
:func:`test_every_command_block_is_labelled_and_run_or_marked` (label it).

How a block runs: its commands go, in order, to one ``bash`` (so that ``source`` holds for the
lines after it), each line joined with its ``\\`` continuations; each command must exit 0.
In a ``console`` block the lines that start with ``$ `` are commands and the lines under one,
up to the next, are what it prints (stdout and stderr as a terminal shows them): they must be
the output, line for line, where ``...`` inside a line stands for any text and a line that is
only ``...`` for any number of lines. A command whose shown output ends with an ``Error:``
line must exit non-zero instead.

Where: the blocks of one Markdown file run in order in one folder, as a reader follows one
page, so that an example that overwrites another's output, or needs ``--name`` or ``--force``
after it, fails. The folders sit beside ``shared/``, a link to the real data's parent, as a
clone of pp-r2r sits beside it (the README's ``../shared/data``); ``data`` in the folder is a
link to the same data, as ``pp-r2r download --to data`` would fetch it; ``out/`` holds what
``make data`` writes (built once per session, hard-linked into each folder: the build replaces
files by renaming, so no example writes through to another's). README.md runs in a ``git
clone`` of this repository whose ``.venv`` is the one running the tests: ``make data`` runs as
written except that ``.venv/.installed`` is not remade (``make -o .venv/.installed``: no
second virtual environment and download of every dependency), and ``PATH`` there is only
``/usr/bin:/bin``, so that ``source .venv/bin/activate`` is what puts ``pp-r2r`` on it. Every
other page has ``.venv``'s ``pp-r2r`` first on ``PATH``.

What a reader brings that no command writes, the test provides in each folder (:data:`BROUGHT`):
an agent's predictions (``preds.json``: the original R2R path for every PP-R2R val_unseen
instruction; ``ndh_preds.json``: the original ``planner_path`` for every PP-NDH val_unseen
entry) and other datasets' files in their field layouts, made from the R2R splits
(``rxr_val_unseen_guide.jsonl.gz`` as RxR's guides, ``REVERIE_val_seen.json`` with REVERIE's
string ``id``).
"""

from __future__ import annotations

import gzip
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import orjson
import pytest

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
SHELL = ("sh", "bash", "shell", "console")
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.S | re.M)
NOT_RUN = re.compile(r"<!-- not run: (.*?) -->")
SEP = "@@pp-r2r-doc-example@@"


def doc_files() -> list[Path]:
    """README.md, docs/*.md and docs/agents/*.md, as they are in the checkout now."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
            *sorted((ROOT / "docs" / "agents").glob("*.md"))]


@dataclass(frozen=True)
class Command:
    """One command line of an example (continuations joined) and, in a ``console`` block,
    the lines shown under it (``None``: not shown)."""

    text: str
    shown: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Block:
    """A fenced block of a Markdown file: where it starts, its label, its text, and the
    reason of the ``<!-- not run: ... -->`` line before it (``None``: none)."""

    doc: str
    line: int
    lang: str
    text: str
    not_run: str | None

    @property
    def where(self) -> str:
        return f"{self.doc}:{self.line}"

    def commands(self) -> list[Command]:
        return console_commands(self.text) if self.lang == "console" else shell_commands(
            self.text)


def blocks(text: str, doc: str) -> list[Block]:
    """The fenced blocks of ``text``.

    >>> [(b.line, b.lang, b.not_run) for b in blocks(
    ...     "a\\n<!-- not run: a GPU -->\\n```sh\\nx\\n```\\n```\\ny\\n```\\n", "d")]
    [(3, 'sh', 'a GPU'), (6, '', None)]
    """
    found = []
    for m in FENCE.finditer(text):
        before = text[: m.start()].rstrip("\n").rpartition("\n")[2]
        mark = NOT_RUN.fullmatch(before.strip())
        found.append(Block(doc, text.count("\n", 0, m.start()) + 1, m.group(1).strip(),
                           m.group(2), mark.group(1).strip() if mark else None))
    return found


def _logical_lines(lines: list[str]) -> list[str]:
    """``lines`` with each ``\\`` continuation joined to its line."""
    out: list[str] = []
    join = False
    for line in lines:
        if join:
            out[-1] += "\n" + line
        else:
            out.append(line)
        join = line.rstrip().endswith("\\")
    return out


def shell_commands(text: str) -> list[Command]:
    """The commands of an ``sh`` block: its lines that are not blank or a comment.

    >>> [c.text for c in shell_commands("# a\\npp-r2r x \\\\\\n  --y\\n\\nls  # z\\n")]
    ['pp-r2r x \\\\\\n  --y', 'ls  # z']
    """
    return [Command(line) for line in _logical_lines(text.splitlines())
            if line.strip() and not line.lstrip().startswith("#")]


def console_commands(text: str) -> list[Command]:
    """The ``$ `` commands of a ``console`` block, each with the lines under it.

    >>> console_commands("$ echo a \\\\\\n  b\\na b\\n\\n$ true\\n")
    [Command(text='echo a \\\\\\n  b', shown=('a b',)), Command(text='true', shown=())]
    """
    commands: list[Command] = []
    lines = _logical_lines(text.splitlines())
    for line in lines:
        if line.startswith("$ "):
            commands.append(Command(line[2:], ()))
        elif commands:
            commands[-1] = Command(commands[-1].text, commands[-1].shown + (line,))
    return [Command(c.text, _strip_blank(c.shown)) for c in commands]


def _strip_blank(lines: tuple[str, ...]) -> tuple[str, ...]:
    while lines and not lines[-1].strip():
        lines = lines[:-1]
    return lines


def shown_pattern(shown: tuple[str, ...]) -> re.Pattern:
    """The output that ``shown`` stands for: each line as written, ``...`` in a line any
    text, a line ``...`` any lines.

    >>> bool(shown_pattern(("a ... c", "...", "z")).fullmatch("a b c\\nx\\ny\\nz\\n"))
    True
    >>> bool(shown_pattern(("a",)).fullmatch("a\\nb\\n"))
    False
    """
    parts = ["(?:[^\n]*\n)*?" if line.strip() == "..." else
             re.escape(line).replace(re.escape("..."), "[^\n]*") + "\n" for line in shown]
    return re.compile("".join(parts))


def command_lines(text: str) -> list[str]:
    """Lines of a block that read as a command of this package: ``pp-r2r ...``, ``$ ...``,
    ``make ...`` (the check that such a block is labelled, so that it is run or marked)."""
    return [line for line in text.splitlines()
            if re.match(r"\s*(\$ |pp-r2r\s|make\s|\.venv/bin/)", line)]


ALL_BLOCKS = [b for f in doc_files() for b in blocks(f.read_text(), str(f.relative_to(ROOT)))]
RUN_DOCS = sorted({b.doc for b in ALL_BLOCKS if b.lang in SHELL and b.not_run is None})


def test_every_command_block_is_labelled_and_run_or_marked():
    """Each block with a command is labelled as shell (so this test runs it), and each
    ``not run`` marker gives a reason and stands before a shell block."""
    problems = []
    for b in ALL_BLOCKS:
        if b.lang not in SHELL and b.lang not in ("python", "json") and command_lines(b.text):
            problems.append(f"{b.where}: a command in a block labelled {b.lang or 'nothing'}: "
                            "label it sh (run here) or mark it <!-- not run: REASON -->")
        if b.not_run is not None and (not b.not_run or b.lang not in SHELL):
            problems.append(f"{b.where}: a not-run marker needs a reason and a shell block")
    assert not problems, "\n".join(problems)
    assert "README.md" in RUN_DOCS


# --- running them ---------------------------------------------------------------------------

def _link_tree(src: Path, dst: Path) -> None:
    shutil.copytree(src, dst, copy_function=os.link, symlinks=True)


def _r2r_predictions(split_file: Path) -> list[dict]:
    """The original R2R path as the prediction of every instruction of a PP-R2R split."""
    return [{"instr_id": f"{e['path_id']}_{k}",
             "trajectory": [[v, 0.0, 0.0] for v in e["original_path"]]}
            for e in orjson.loads(split_file.read_bytes()) for k in range(len(e["instructions"]))]


def _ndh_predictions(split_file: Path) -> list[dict]:
    """The original ``planner_path`` as the prediction of every entry of a PP-NDH split."""
    return [{"inst_idx": e["inst_idx"],
             "trajectory": [[v, 0.0, 0.0] for v in e["original_planner_path"]]}
            for e in orjson.loads(split_file.read_bytes())]


def _rxr_guides(r2r_file: Path) -> bytes:
    from test_formats import rxr_lines

    lines = rxr_lines(orjson.loads(r2r_file.read_bytes()))
    return gzip.compress(b"".join(orjson.dumps(x) + b"\n" for x in lines), mtime=0)


def _reverie(r2r_file: Path) -> bytes:
    entries = orjson.loads(r2r_file.read_bytes())
    return orjson.dumps([dict(e, id=f"{e['path_id']}_{40 + k % 7}", objId=40 + k % 7)
                         for k, e in enumerate(entries)])


def _run(args: list[str], cwd: Path, **kw) -> None:
    done = subprocess.run(args, cwd=cwd, capture_output=True, text=True, **kw)
    assert done.returncode == 0, f"{args}: {done.stderr[-2000:]}"


@pytest.fixture(scope="session")
def made(tmp_path_factory) -> Path:
    """A session folder with ``out/`` as ``make data`` writes it and the files of
    :data:`BROUGHT` in ``brought/``."""
    from conftest import REAL_DATA

    if not (REAL_DATA / "connectivity").is_dir():
        pytest.skip(f"real data not found at {REAL_DATA}")
    top = tmp_path_factory.mktemp("doc-examples-made")
    _run(["make", "-s", "-o", ".venv/.installed", "data", f"DATA={REAL_DATA}",
          f"OUT={top / 'out'}"], ROOT)
    ndh = top / "ndh"
    _run([str(BIN / "pp-r2r"), "build", "--connectivity", str(REAL_DATA / "connectivity"),
          str(REAL_DATA / "NDH" / "val_unseen.json"), "--path-field", "planner_path",
          "--radius", "none", "--name", "pp_ndh", "--out", str(ndh), "-q"], top)
    brought = top / "brought"
    brought.mkdir()
    r2r = REAL_DATA / "R2R"
    files = {
        "preds.json": orjson.dumps(_r2r_predictions(
            top / "out/pp_r2r_radius-none/1.0.0/R2R_val_unseen.json")),
        "ndh_preds.json": orjson.dumps(_ndh_predictions(ndh / "pp_ndh/1.0.0/val_unseen.json")),
        "rxr_val_unseen_guide.jsonl.gz": _rxr_guides(r2r / "R2R_val_unseen.json"),
        "REVERIE_val_seen.json": _reverie(r2r / "R2R_val_seen.json"),
    }
    for name, data in files.items():
        (brought / name).write_bytes(data)
    return top


BROUGHT = ("preds.json", "ndh_preds.json", "rxr_val_unseen_guide.jsonl.gz",
           "REVERIE_val_seen.json")


def _folder(doc: str, made: Path, real_data: Path, tmp_path: Path) -> Path:
    """The folder ``doc``'s examples run in (see the module)."""
    top = tmp_path / "top"
    top.mkdir()
    (top / "shared").symlink_to(real_data.parent.resolve())
    if doc == "README.md":
        work = top / "pp-r2r"
        subprocess.run(["git", "clone", "--quiet", str(ROOT), str(work)], check=True)
        (work / ".venv").symlink_to(Path(sys.prefix))
    else:
        work = top / "work"
        work.mkdir()
        (work / "data").symlink_to(top / "shared" / "data")
        _link_tree(made / "out", work / "out")
    for name in BROUGHT:
        shutil.copyfile(made / "brought" / name, work / name)
    return work


def _stand_in(command: str) -> str:
    """``make`` without remaking ``.venv`` (see the module)."""
    return re.sub(r"^make\b", "make -o .venv/.installed", command)


def _script(commands: list[Command]) -> str:
    lines = []
    for i, c in enumerate(commands):
        lines += [_stand_in(c.text), f"printf '\\n{SEP} {i} %s\\n' $?"]
    return "\n".join(lines) + "\n"


def run_block(block: Block, cwd: Path) -> list[str]:
    """Run ``block`` in ``cwd``; the problems found, one line each (empty: as written)."""
    commands = block.commands()
    env = {k: v for k, v in os.environ.items()
           if k not in ("VIRTUAL_ENV", "PP_R2R_CONNECTIVITY", "PYTHONPATH")}
    activates = "source .venv/bin/activate" in block.text
    env.update(PATH="/usr/bin:/bin" if activates else f"{BIN}:/usr/bin:/bin",
               PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    done = subprocess.run(["bash", "-c", _script(commands)], cwd=cwd, env=env, text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, timeout=600)
    parts = re.split(rf"\n{SEP} (\d+) (\d+)\n", done.stdout)
    results = {int(i): (int(rc), out) for out, i, rc in zip(parts[0::3], parts[1::3],
                                                             parts[2::3])}
    problems = []
    for i, c in enumerate(commands):
        if i not in results:
            problems.append(f"{block.where}: {c.text!r} did not run ({done.stdout[-1500:]})")
            break
        rc, out = results[i]
        out = out.removesuffix("\n")
        fails = bool(c.shown) and c.shown[-1].startswith("Error:")
        if (rc != 0) != fails:
            problems.append(f"{block.where}: {c.text!r} exited {rc}:\n{out[-2000:]}")
        elif c.shown is not None and not shown_pattern(c.shown).fullmatch(
                out + "\n" if out else ""):
            problems.append(f"{block.where}: {c.text!r} printed, not what the page shows:\n"
                            f"{out[-2000:]}")
    return problems


@pytest.mark.parametrize("text, problem", [
    ("$ echo a; echo b >&2\na\nb\n", None),
    ("$ echo a ... z\na ... z\n$ printf 'x\\ny\\nz\\n'\nx\n...\n", None),
    ("$ echo a\nb\n", "printed, not what the page shows"),
    ("$ false\n", "exited 1"),
    ("$ sh -c 'echo Error: no; exit 1'\nError: no\n", None),
    ("$ echo Error: no\nError: no\n", "exited 0"),
])
def test_a_console_block_is_compared_with_what_it_prints(text, problem, tmp_path):
    """The runner itself: a shown output must be the output, a failing command fails the
    block, and a shown ``Error:`` must come with a non-zero exit."""
    problems = run_block(Block("page.md", 1, "console", text, None), tmp_path)
    if problem is None:
        assert problems == []
    else:
        assert len(problems) == 1 and problem in problems[0]


def test_shell_state_holds_within_a_block(tmp_path):
    block = Block("page.md", 1, "sh", "cd /\nx=1\ntest \"$x\" = 1 && test \"$PWD\" = /\n",
                  None)
    assert run_block(block, tmp_path) == []


@pytest.mark.realdata
@pytest.mark.slow
@pytest.mark.parametrize("doc", RUN_DOCS)
def test_the_examples_of_a_page_run_as_written(doc, made, real_data, tmp_path):
    work = _folder(doc, made, real_data, tmp_path)
    problems = []
    for b in ALL_BLOCKS:
        if b.doc == doc and b.lang in SHELL and b.not_run is None:
            problems += run_block(b, work)
    assert not problems, "\n".join(problems)
