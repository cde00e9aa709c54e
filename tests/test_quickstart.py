"""The README's Quick start, pasted line by line into a fresh clone with ``../shared`` beside
it, runs without an error (issue 17).

The commands are read at run time from the ``sh`` blocks of README.md's ``## Quick start``
section. They run in one ``bash -e`` session, so
that ``source .venv/bin/activate`` holds for the lines after it, in a ``git clone`` of this
repository whose ``../shared`` links to the real one.

``make test`` is left out (it runs this suite). One stand-in: ``make data`` would create a virtual environment and install into it (about a
minute, and a fresh download of every dependency where there is no wheel cache). The clone's
``.venv`` is the virtual environment running this test instead, and ``make`` is run with
``-o .venv/.installed`` (that file not remade): the rest of the target, both builds from
``../shared/data``, runs as written, with this checkout's pp-r2r.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = [pytest.mark.realdata, pytest.mark.slow]


def quickstart_commands(text: str) -> list[str]:
    """The command lines of the ``sh`` blocks of the ``## Quick start`` section of ``text``.

    >>> quickstart_commands("## Quick start\\n```sh\\nmake data\\n# x\\n\\n```\\n## Next\\n"
    ...                     "```sh\\nno\\n```\\n")
    ['make data']
    """
    m = re.search(r"^## Quick start\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    if m is None:
        return []
    blocks = re.findall(r"^```sh\n(.*?)^```", m.group(1), re.S | re.M)
    return [line.strip() for block in blocks for line in block.splitlines()
            if line.strip() and not line.strip().startswith("#")]


def _commands() -> tuple[list[str], str]:
    commands = quickstart_commands((ROOT / "README.md").read_text())
    if not commands:
        pytest.fail("README.md has no Quick start with a sh block")
    return commands, "README.md"


def _stand_in(command: str) -> str:
    """The line as it runs here: ``make`` without remaking ``.venv`` (see the module), and
    ``make test`` left out: it runs this suite, the one running this test (minutes)."""
    if re.match(r"make\s+test\b", command):
        return f"true  # left out: {command}"
    if re.match(r"make\b", command):
        return "make -o .venv/.installed" + command[len("make"):]
    return command


def test_the_quick_start_runs_in_a_fresh_clone(real_data, tmp_path):
    commands, doc = _commands()
    assert any(c.startswith("make data") for c in commands), doc
    top = tmp_path / "top"
    top.mkdir()
    (top / "shared").symlink_to(real_data.parent.resolve())
    clone = top / "pp-r2r"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
    (clone / ".venv").symlink_to(Path(sys.prefix))
    script = "\n".join(_stand_in(c) for c in commands)
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PP_R2R_CONNECTIVITY")}
    env["PATH"] = "/usr/bin:/bin"  # nothing of this session's: the activation must do it
    done = subprocess.run(["bash", "-e", "-c", script], cwd=clone, env=env,
                          capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, f"{doc}'s Quick start failed:\n{done.stderr[-3000:]}"
    assert (clone / "out" / "pp_r2r_radius-none" / "1.0.0" / "manifest.json").is_file()
    assert (clone / "out" / "pp_r2r_radius-mean" / "1.0.0" / "manifest.json").is_file()
