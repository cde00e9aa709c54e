"""Where the time of the real build goes: a Markdown summary for BENCHMARKS.md.

* start-up: the import of the command line and the build, in a fresh interpreter (the median
  of 5), beside the import of orjson alone (what the floor imports);
* the connectivity of the 90 scans read into graphs (the least of 5 runs): orjson's parse
  alone, the graphs of the released files (whose per-value checks are skipped), and the graphs
  with every check (as for a file that is not the release's);
* exit: how long a ``pp-r2r build`` process of the four R2R splits (``--radius none``) takes to
  end after its last exit handler, with the heap frozen (as the program leaves it) and unfrozen
  (the median of 5 alternating runs each);
* the rest: one build of the four R2R splits (``--radius mean``) in this process with
  ``workers=1`` under cProfile, its time grouped by
  area (each C function's own time goes to the area of the Python code that called it), and
  the functions with the most own time. Profiling slows Python-level calls more than C ones, so
  the shares lean towards the Python code; they tell where to look, the table above how fast.

    python benchmarks/profile_build.py [--data ../shared/data]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent

AREAS = [  # (area, path fragments of the code it holds), first match wins
    ("shortest-path searches in Python (core/search.py)", ("core/search.py",)),
    ("Algorithm 1 and Eq. 2-3 per step and path (core/perturb.py, core/search.py)",
     ("core/perturb.py", "core/sets.py", "core/radius.py")),
    ("connectivity graphs: parse (orjson), check, hash (core/graph.py, io/connectivity.py)",
     ("core/graph.py", "io/connectivity.py")),
    ("annotations: parse and check (io/annotations.py, io/jsonio.py)",
     ("io/annotations.py", "io/jsonio.py")),
    ("episodes and table records: dicts and orjson (builder/worker.py, core/entry.py, core/ids.py)",
     ("builder/worker.py", "core/entry.py", "core/ids.py")),
    ("writing and hashing the files (builder/writer.py)", ("builder/writer.py",)),
    ("the build's own loop, manifest (builder/__init__.py, pool.py, manifest.py, results.py)",
     ("builder/",)),
]


def area(filename: str) -> str:
    name = filename.replace("\\", "/")
    return next((a for a, parts in AREAS if any(p in name for p in parts)), "other")


def import_times(repeat: int = 5) -> tuple[float, float, float]:
    """Median wall seconds of a bare interpreter, one importing orjson, one importing the build."""
    def wall(code: str) -> float:
        runs = []
        for _ in range(repeat):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], check=True)
            runs.append(time.perf_counter() - t)
        return statistics.median(runs)
    return (wall("pass"), wall("import orjson"),
            wall("import pp_r2r.cli.build, pp_r2r.builder"))


def graph_times(data: Path, repeat: int = 5) -> tuple[float, float, float]:
    """Seconds, the least of ``repeat`` runs, to read the released connectivity files into
    graphs: orjson's parse alone, the graphs of released files, the graphs with every check."""
    import orjson

    from pp_r2r.core.graph import parse_scan

    blobs = [(f.name.removesuffix("_connectivity.json"), f.read_bytes())
             for f in sorted((data / "connectivity").glob("*_connectivity.json"))]

    def least(read) -> float:
        runs = []
        for _ in range(repeat):
            t = time.perf_counter()
            for scan, blob in blobs:  # each result dropped at once, as the build drops the items
                read(blob, scan)
            runs.append(time.perf_counter() - t)
        return min(runs)
    return (least(lambda blob, scan: orjson.loads(blob)),
            least(lambda blob, scan: parse_scan(blob, scan, released=True)),
            least(lambda blob, scan: parse_scan(blob, scan)))


_EXIT = """
import atexit, gc, sys, time
def _said():
    sys.stderr.write(f"\\nlast-handler {time.time():.6f}\\n")
    sys.stderr.flush()
if sys.argv.pop(1) == "unfrozen":
    atexit.register(gc.unfreeze)  # runs after _said, so the teardown collects
atexit.register(_said)  # registered before the program's own handler: runs after it
sys.argv[0] = "pp-r2r"
from pp_r2r.cli import cli
cli(prog_name="pp-r2r")
"""
"""A ``pp-r2r`` program that says on stderr when its last exit handler ran."""


def exit_times(data: Path, repeat: int = 5) -> tuple[float, float]:
    """Median seconds from a build process's last exit handler to its end: as the program
    leaves the heap (frozen), and unfrozen."""
    inputs = [str(data / "R2R" / f"R2R_{s}.json") for s in ("train", "val_seen", "val_unseen",
                                                             "test")]
    runs: dict[str, list[float]] = {"frozen": [], "unfrozen": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeat):
            for mode, out in runs.items():
                cmd = [sys.executable, "-c", _EXIT, mode, "build", "--connectivity",
                       str(data / "connectivity"), *inputs, "--out", tmp, "--force", "-q",
                       "--radius", "none"]
                done = subprocess.run(cmd, check=True, capture_output=True, text=True)
                end = time.time()
                said = float(done.stderr.rsplit("last-handler ", 1)[1].split()[0])
                out.append(end - said)
    return statistics.median(runs["frozen"]), statistics.median(runs["unfrozen"])


def profile(data: Path) -> pstats.Stats:
    from pp_r2r.builder import build_dataset
    from pp_r2r.io.annotations import parse_annotation_arg

    sources = [parse_annotation_arg(str(data / "R2R" / f"R2R_{s}.json"))
               for s in ("train", "val_seen", "val_unseen", "test")]
    with tempfile.TemporaryDirectory() as tmp:
        prof = cProfile.Profile()
        prof.enable()
        build_dataset(data / "connectivity", sources, tmp, radius="mean", workers=1)
        prof.disable()
    return pstats.Stats(prof)


def by_area(stats: pstats.Stats) -> tuple[Counter, float, list]:
    """Own time per area (C functions' time split among their callers) and the top functions."""
    areas: Counter = Counter()
    total = 0.0
    own = []
    for (file, line, name), (_, _, tt, _, callers) in stats.stats.items():
        total += tt
        if file == "~":  # a C function: its time goes to its callers, in proportion
            calls = sum(c[3] for c in callers.values()) or 1.0
            for (cfile, _, _), c in callers.items():
                areas[area(cfile)] += tt * c[3] / calls
        else:
            areas[area(file)] += tt
        own.append((tt, f"{Path(file).name}:{line}({name})" if file != "~" else name))
    own.sort(reverse=True)
    return areas, total, own[:12]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path,
                    default=HERE.parent.parent / "shared" / "data")
    args = ap.parse_args(argv)
    bare, floor, build = import_times()
    parse, released, checked = graph_times(args.data)
    frozen, unfrozen = exit_times(args.data)
    areas, total, top = by_area(profile(args.data))
    lines = [
        "Start-up, median of 5 fresh interpreters: bare "
        f"{bare:.3f} s, importing orjson (the floor's imports) {floor:.3f} s, importing the "
        f"command line and the build {build:.3f} s.",
        "",
        f"Connectivity of the 90 scans into graphs, the least of 5 runs: orjson's parse alone "
        f"{parse:.3f} s; the graphs {released:.3f} s from the released files (their per-value "
        f"checks skipped), {checked:.3f} s with every check (a file that is not the release's).",
        "",
        f"Exit, median of 5 builds each: the process ends {1000 * frozen:.0f} ms after its last "
        f"exit handler with the heap frozen (as the program leaves it), {1000 * unfrozen:.0f} ms "
        "with it unfrozen.",
        "",
        f"The rest, one in-process build (`--radius mean`, `--workers 1`) under cProfile, "
        f"{total:.2f} s of profiled time:",
        "",
        "| area | share |",
        "| --- | ---: |",
    ]
    lines += [f"| {a} | {100 * t / total:.0f} % |" for a, t in areas.most_common()]
    lines += ["", "Functions with the most own time:", "", "| function | own time (s) |",
              "| --- | ---: |"]
    lines += [f"| `{name}` | {t:.3f} |" for t, name in top]
    print("\n".join(lines))


if __name__ == "__main__":
    main()
