"""What the ``pp-r2r`` program sets up before it imports the package: nothing for a library user.

* **Ctrl-C while still importing**: one line and exit status 130, no traceback. Importing the
  package and its commands takes a moment; a Ctrl-C then would stop the interpreter with a
  traceback before the command line (:class:`pp_r2r.cli._common.Group`, which prints the one
  line itself) is running.
* **Fewer garbage collections**: the imports alone allocate enough objects for about 30 of
  them (5 ms of a 0.35 s build of the R2R splits). A command is one short process that makes
  few reference cycles, so it collects once per :data:`GC_THRESHOLD` allocations (the
  interpreter's default is 700).
* **No collections at exit**: the interpreter's teardown collects the whole heap more than once
  (about 10 ms after a build, while the program's files are long closed). The program's first
  exit handler, which runs after every other, freezes the heap (:func:`gc.freeze`), so that the
  teardown has nothing to collect.

:func:`program_start` is called first thing in ``pp_r2r/__init__.py``, so that the handler is
in place before any other module of the package is imported. From then on, a Ctrl-C at any point
of start-up gives the one line and 130: :func:`_stop` until the command line replaces it, the
command line's own handling after (it restores the default handler inside its ``try``).
"""

import atexit
import gc
import os
import signal
import sys

__all__ = ["GC_THRESHOLD", "STARTUP_FD", "program_start"]

STARTUP_FD = "PP_R2R_STARTUP_FD"
"""Environment variable for the test of a Ctrl-C at start-up: a file descriptor (one end of a
socket pair) on which the program, once its handler is in place, writes one byte and then waits
for one byte (or the other end's close) before it goes on importing. The test's SIGINT then
lands at a known point of start-up, however busy the machine is."""

GC_THRESHOLD = 50_000
"""Allocations between two collections of the youngest generation, in the program."""


def _stop(signum, frame) -> None:  # pragma: no cover - exercised in a subprocess
    os.write(2, b"\nInterrupted (Ctrl-C).\n")
    os._exit(130)


def program_start() -> None:
    """In the ``pp-r2r`` program: SIGINT prints one line and exits 130 until the command line
    takes over, and garbage is collected less often, and not at exit (see the module's
    docstring)."""
    if os.path.basename(sys.argv[0] if sys.argv else "") != "pp-r2r":
        return
    gc.set_threshold(GC_THRESHOLD, *gc.get_threshold()[1:])
    # the first registered runs last (see the module's docstring); getattr: the package itself
    # imports on Python 3.6, which has no gc.freeze; the program needs 3.10
    atexit.register(getattr(gc, "freeze"))
    try:
        signal.signal(signal.SIGINT, _stop)
    except ValueError:  # pragma: no cover - not the main thread
        return
    _handshake(os.environ.pop(STARTUP_FD, ""))


def _handshake(fd: str) -> None:  # pragma: no cover - exercised in a subprocess
    """Say on file descriptor ``fd`` (:data:`STARTUP_FD`; nothing when empty) that the handler
    is in place, and wait for the answer."""
    if not fd.isdigit():
        return
    os.write(int(fd), b"r")
    os.read(int(fd), 1)
    os.close(int(fd))
