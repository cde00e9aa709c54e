"""The ``pp-r2r`` command line: each command parses its options, calls one library function,
prints, and maps the library's errors to exit codes (see :mod:`pp_r2r.errors`). A command's
module is imported when the command is first used (:class:`pp_r2r.cli._common.LazyGroup`)."""

from pp_r2r.cli._common import cli, progress

__all__ = ["cli", "progress", "main"]


def main() -> None:  # pragma: no cover
    cli(prog_name="pp-r2r")
