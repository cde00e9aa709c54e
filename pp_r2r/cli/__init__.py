"""The ``pp-r2r`` command line: each command parses its options, calls one library function,
prints, and maps the library's errors to exit codes (see :mod:`pp_r2r.errors`)."""

from pp_r2r.cli._common import cli, progress
from pp_r2r.cli import (  # noqa: F401
    build, download, evaluate, export, render, stats, train, validate,
)

__all__ = ["cli", "progress", "main"]


def main() -> None:  # pragma: no cover
    cli(prog_name="pp-r2r")
