"""What keeps a build's start-up short (benchmarks/ measures it): the command line and a
build import none of the heavy libraries that other commands use."""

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
