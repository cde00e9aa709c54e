"""What the program loads and sets up at start-up: the command line and a build import none of
the heavy libraries that other commands use, and only the program collects garbage less often.
These are facts about imports and settings, not timings (benchmarks/ measures the start-up)."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("numpy", "networkx", "jsonschema", "jsonschema_rs", "tqdm", "scipy", "torch",
         "matplotlib")


def test_a_build_imports_no_heavy_library(tmp_path):
    code = (
        "import sys\n"
        "from pp_r2r.cli import cli\n"
        f"cli(['build', '--out', {str(tmp_path)!r}, '-q'], standalone_mode=False)\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.splitlines()[-1] == "[]"
    assert (tmp_path / "pp_r2r_demo" / "1.0.0" / "manifest.json").is_file()


def test_validate_without_graphs_imports_no_networkx(house_inputs, tmp_path):
    """networkx (some 0.15 s of start-up) is imported when a graph is first searched: a
    validate without graphs never loads it."""
    conn, files = house_inputs
    code = (
        "import shutil, sys\n"
        "from pp_r2r.cli import cli\n"
        f"cli(['build', '--connectivity', {str(conn)!r}, *{[str(f) for f in files]!r}, "
        f"'--out', {str(tmp_path / 'out')!r}, '-q'], standalone_mode=False)\n"
        f"shutil.rmtree({str(conn)!r})  # the graphs gone: validate cannot find them\n"
        f"cli(['validate', {str(tmp_path / 'out' / 'pp_r2r' / '1.0.0')!r}], "
        "standalone_mode=False)\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert "graph checks skipped" in done.stdout + done.stderr
    assert done.stdout.splitlines()[-1] == "['jsonschema_rs']"


def test_the_program_collects_garbage_less_often_a_library_as_usual():
    code = ("import gc, sys\n"
            "sys.argv[0] = sys.argv[1]\n"
            "import pp_r2r\n"
            "print(gc.get_threshold()[0])\n")
    from pp_r2r._startup import GC_THRESHOLD

    def threshold(argv0: str) -> int:
        return int(subprocess.run([sys.executable, "-c", code, argv0], capture_output=True,
                                  text=True, check=True).stdout)

    default = int(subprocess.run([sys.executable, "-c", "import gc; print(gc.get_threshold()[0])"],
                                 capture_output=True, text=True, check=True).stdout)
    assert threshold("/usr/local/bin/pp-r2r") == GC_THRESHOLD != default
    assert threshold("train.py") == default
