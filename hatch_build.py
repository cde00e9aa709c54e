"""Build the compiled core, ``pp_r2r/core/_steps.c``, into the wheel (or, for an editable
install, beside its source).

setuptools compiles it, with the compiler and flags the Python in use was built with. Where that
fails (no C compiler) the wheel is pure Python and pp-r2r runs the same algorithms in Python,
with the same results, slower: the build says so and goes on. ``PP_R2R_PURE_PYTHON=1`` skips the
compiled core at install time, and at run time.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

EXTENSION = "pp_r2r.core._steps"
SOURCE = "pp_r2r/core/_steps.c"


def compile_extension(root: Path, out: Path, inplace: bool) -> Path:
    """Compile :data:`SOURCE` under ``root``: into ``out`` as a package tree, or beside the
    source when ``inplace``; the path of the built module."""
    from setuptools import Distribution, Extension
    from setuptools.command.build_ext import build_ext

    ext = Extension(EXTENSION, [SOURCE])
    cwd = os.getcwd()
    os.chdir(root)  # setuptools takes the source and in-place paths relative to it
    try:
        cmd = build_ext(Distribution({"name": "pp-r2r", "ext_modules": [ext]}))
        cmd.build_lib, cmd.build_temp, cmd.inplace = str(out), str(out / "temp"), inplace
        cmd.ensure_finalized()
        cmd.run()
        return root / cmd.get_ext_fullpath(EXTENSION) if inplace else \
            Path(cmd.get_ext_fullpath(EXTENSION))
    finally:
        os.chdir(cwd)


class CompiledCore(BuildHookInterface):
    def initialize(self, version: str, build_data: dict) -> None:
        if self.target_name != "wheel" or os.environ.get("PP_R2R_PURE_PYTHON"):
            return
        self._out = out = Path(tempfile.mkdtemp(prefix="pp_r2r-build-"))
        try:
            built = compile_extension(Path(self.root), out, inplace=version == "editable")
        except Exception as err:  # noqa: BLE001 - any failure leaves the pure-Python build
            self.app.display_warning(
                f"pp-r2r: the compiled core ({SOURCE}) was not built ({err}); the same code "
                "runs in pure Python, slower")
            return
        build_data["pure_python"] = False
        build_data["infer_tag"] = True
        if version != "editable":
            build_data["force_include"][str(built)] = f"pp_r2r/core/{built.name}"

    def finalize(self, version: str, build_data: dict, artifact_path: str) -> None:
        out = getattr(self, "_out", None)
        if out is not None:
            shutil.rmtree(out, ignore_errors=True)
