"""The compiled core, ``pp_r2r/core/_steps.c``: Algorithm 1 and Eq. 2-3 for one deletion, per
step, and the graph of a connectivity file, with the pure-Python code's answers float for float
(``tests/test_compiled.py``).

The install builds it where a C compiler is found (``hatch_build.py``); without it, or with
``PP_R2R_PURE_PYTHON=1`` in the environment, :class:`~pp_r2r.core.perturb.Perturber` runs the
same algorithms in Python (BENCHMARKS.md says how much slower).
"""

from __future__ import annotations

import functools
import math
import os
from types import ModuleType
from typing import Callable

from pp_r2r.core.search import LENGTH_TOL

__all__ = ["core", "scan_bytes"]


def _module() -> ModuleType | None:
    if os.environ.get("PP_R2R_PURE_PYTHON"):
        return None
    try:
        from pp_r2r.core import _steps
    except ImportError:
        return None
    return _steps


def core(unreachable: str, outside: str, walked: str,
         perturbation: type) -> Callable[..., object] | None:
    """``Core(nodes, index, adj, positions, has_positions, radius, policy)``, the compiled
    scan, returning these rejection reasons and ``perturbation`` instances (each defined once,
    in Python); ``None`` where it is not built or is switched off."""
    _steps = _module()
    if _steps is None:
        return None
    context = (unreachable, outside, walked, perturbation, math.fsum, math.dist, LENGTH_TOL)
    return functools.partial(_steps.Core, context)


def scan_bytes() -> Callable[[bytes], tuple | None] | None:
    """``scan_bytes(data)``: what :func:`~pp_r2r.core.graph.parse_scan` makes of a
    connectivity file's bytes, ``(nodes, positions, edges, excluded)``, read without building
    the whole document; ``None`` for anything it does not take on (a file that is not JSON or
    fails a check, escapes in strings, a pair unobstructed one way only: the Python code then
    does it all, and says what is wrong). ``None`` itself where the core is not built."""
    _steps = _module()
    return None if _steps is None else _steps.scan_bytes
