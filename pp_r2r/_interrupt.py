"""Ctrl-C while ``pp-r2r`` is still importing: one line and exit status 130, no traceback.

Importing the package and its commands takes a second or two; a Ctrl-C then would stop the
interpreter with a traceback before the command line (:class:`pp_r2r.cli._common.Group`,
which prints the one line itself) is running. :func:`guard_import` is called first thing in
``pp_r2r/__init__.py`` and does something only in the ``pp-r2r`` program: a library user's
Ctrl-C keeps its usual meaning.
"""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["guard_import"]


def _stop(signum, frame) -> None:  # pragma: no cover - exercised in a subprocess
    os.write(2, b"\nInterrupted (Ctrl-C).\n")
    os._exit(130)


def guard_import() -> None:
    """In the ``pp-r2r`` program, make SIGINT print one line and exit 130 until the command
    line takes over."""
    if os.path.basename(sys.argv[0] if sys.argv else "") != "pp-r2r":
        return
    try:
        signal.signal(signal.SIGINT, _stop)
    except ValueError:  # pragma: no cover - not the main thread
        pass
