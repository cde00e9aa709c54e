"""The compiled core against the Python code it stands in for, in one process, medians.

* every step of the R2R paths (train, val_seen, val_unseen; ``--radius none``):
  ``Perturber.outcome`` of each path with the searches started afresh, compiled and in Python;
* the 90 connectivity files: orjson's parse alone (what the floor does), the compiled reader,
  and the Python graph (orjson, then the checks).

Prints a Markdown table (``make bench`` records it in BENCHMARKS.md).

    python benchmarks/bench_core.py [--data ../shared/data] [--repeat 7]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import orjson

from pp_r2r.core import graph, perturb
from pp_r2r.core.perturb import Perturber
from pp_r2r.io.connectivity import ConnectivityStore

HERE = Path(__file__).resolve().parent


def median_time(fn, repeat: int) -> float:
    runs = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t)
    return statistics.median(runs)


def steps_case(data: Path, repeat: int) -> tuple[float, float, int]:
    """``(compiled s, Python s, paths)``: every path's outcome, fresh Perturbers each run (so
    the searches start afresh), alternating compiled and Python runs."""
    store = ConnectivityStore(data / "connectivity")
    entries = [e for s in ("train", "val_seen", "val_unseen")
               for e in orjson.loads((data / "R2R" / f"R2R_{s}.json").read_bytes())]
    scans = {e["scan"]: store.scan(e["scan"]) for e in entries}
    saved = perturb._compiled

    def run(compiled) -> float:
        perturb._compiled = compiled
        try:
            made = {s: Perturber.from_scan(sg, None) for s, sg in scans.items()}
        finally:
            perturb._compiled = saved
        t = time.perf_counter()
        for e in entries:
            made[e["scan"]].outcome(e["path"])
        return time.perf_counter() - t

    fast, slow = [], []
    for _ in range(repeat):
        fast.append(run(saved))
        slow.append(run(None))
    return statistics.median(fast), statistics.median(slow), len(entries)


def scans_case(data: Path, repeat: int) -> tuple[float, float, float, int]:
    """``(orjson s, compiled s, Python s, files)`` for reading every connectivity file."""
    files = [f.read_bytes() for f in sorted((data / "connectivity").glob("*_connectivity.json"))]
    fast = graph._scan_bytes

    def python() -> None:
        graph._scan_bytes = None
        try:
            for d in files:
                graph.parse_scan(d, "s")
        finally:
            graph._scan_bytes = fast

    def each(read) -> None:  # each result dropped at once, as a build and the floor do
        for d in files:
            read(d)

    return (median_time(lambda: each(orjson.loads), repeat),
            median_time(lambda: each(fast), repeat), median_time(python, repeat), len(files))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=HERE.parent.parent / "shared" / "data")
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args(argv)
    if perturb._compiled is None or graph._scan_bytes is None:
        raise SystemExit("the compiled core is not built (or PP_R2R_PURE_PYTHON is set)")
    c, p, n = steps_case(args.data, args.repeat)
    o, cs, ps, f = scans_case(args.data, args.repeat)
    print("\n".join([
        f"The compiled core against the Python code, in one process, medians of {args.repeat} "
        "(`python benchmarks/bench_core.py`):",
        "",
        "| work | compiled (s) | Python (s) | ratio |",
        "| --- | ---: | ---: | ---: |",
        f"| every step of the {n:,} R2R paths (`Perturber.outcome`, searches afresh, "
        f"`--radius none`) | {c:.3f} | {p:.3f} | {p / c:.1f}x |",
        f"| the {f} connectivity files into graphs (orjson's parse alone: {o:.3f} s) | "
        f"{cs:.3f} | {ps:.3f} | {ps / cs:.1f}x |",
    ]))


if __name__ == "__main__":
    main()
