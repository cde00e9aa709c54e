"""What the ``pp-r2r`` program sets up before it imports the package: nothing for a library user.

* **Ctrl-C while still importing**: one line and exit status 130, no traceback. Importing the
  package and its commands takes a moment; a Ctrl-C then would stop the interpreter with a
  traceback before the command line (:class:`pp_r2r.cli._common.Group`, which prints the one
  line itself) is running.
* **Fewer garbage collections**: the imports alone allocate enough objects for about 30 of
  them (5 ms of a 0.35 s build of the R2R splits). A command is one short process that makes
  few reference cycles, so it collects once per :data:`GC_THRESHOLD` allocations (the
  interpreter's default is 700).

:func:`program_start` is called first thing in ``pp_r2r/__init__.py``.
"""

import gc
import os
import signal
import sys

__all__ = ["GC_THRESHOLD", "program_start"]

GC_THRESHOLD = 50_000
"""Allocations between two collections of the youngest generation, in the program."""


def _stop(signum, frame) -> None:  # pragma: no cover - exercised in a subprocess
    os.write(2, b"\nInterrupted (Ctrl-C).\n")
    os._exit(130)


def program_start() -> None:
    """In the ``pp-r2r`` program: SIGINT prints one line and exits 130 until the command line
    takes over, and garbage is collected less often (see the module's docstring)."""
    if os.path.basename(sys.argv[0] if sys.argv else "") != "pp-r2r":
        return
    gc.set_threshold(GC_THRESHOLD, *gc.get_threshold()[1:])
    try:
        signal.signal(signal.SIGINT, _stop)
    except ValueError:  # pragma: no cover - not the main thread
        pass
