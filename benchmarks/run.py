"""`make bench`: whole-process wall time and peak memory of builds, medians of several runs.

Cases (each a fresh process, run REPEAT times; wall time and the peak resident memory of the
whole process tree, workers included, sampled every 10 ms from /proc):

* the whole real build, four R2R splits, ``--radius none`` and the default ``mean``;
* the same builds by ``benchmarks/baseline.py`` (networkx, copy + has_path + one Dijkstra per
  candidate), on the same inputs;
* the floor (``benchmarks/floor.py``): read every input, write the same output bytes;
* a synthetic scale series of R2R-like paths (``benchmarks/synth.py``) built to JSON Lines
  with ``--workers 2``.

The table goes to stdout and, with ``--write``, to BENCHMARKS.md.

    python benchmarks/run.py [--data ../shared/data] [--repeat 5] [--scale 10000,100000,1000000]
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SPLITS = ("train", "val_seen", "val_unseen", "test")


def tree_rss(pid: int) -> int:
    """Resident memory (bytes) of ``pid`` and all its descendants."""
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1]) * 1024
                        break
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as f:
                    todo.extend(int(c) for c in f.read().split())
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
    return total


def measure(cmd: list[str]) -> tuple[float, int]:
    """``(wall seconds, peak tree RSS bytes)`` of one run of ``cmd``."""
    peak = 0
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    done = threading.Event()

    def sample():
        nonlocal peak
        while not done.is_set():
            peak = max(peak, tree_rss(proc.pid))
            done.wait(0.01)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    _, err = proc.communicate()
    wall = time.perf_counter() - t0
    done.set()
    sampler.join()
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{err.decode()}")
    return wall, peak


def median_of(cmd, repeat, before=None):
    walls, peaks = [], []
    for _ in range(repeat):
        if before:
            before()
        w, p = measure(cmd)
        walls.append(w)
        peaks.append(p)
    return statistics.median(walls), max(peaks)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    return (f"{cpu}, {os.cpu_count()} cores, {mem:.0f} GiB RAM, Python "
            f"{platform.python_version()}, {platform.system()} {platform.release()}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(HERE.parent.parent / "shared" / "data"))
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline-repeat", type=int, default=3)
    ap.add_argument("--scale", default="10000,100000,1000000")
    ap.add_argument("--scale-repeat", type=int, default=3)
    ap.add_argument("--write", action="store_true", help="also write BENCHMARKS.md")
    args = ap.parse_args(argv)
    data = Path(args.data)
    if not (data / "connectivity").is_dir():
        raise SystemExit(f"no data at {data}: pass --data")
    py = sys.executable
    conn = str(data / "connectivity")
    inputs = [str(data / "R2R" / f"R2R_{s}.json") for s in SPLITS]
    work = Path(tempfile.mkdtemp(prefix="pp_r2r_bench."))
    rows = []
    results = {}
    try:
        for radius in ("none", "mean"):
            out = work / f"build-{radius}"
            build = [py, "-m", "pp_r2r", "build", "--connectivity", conn, *inputs, "--radius",
                     radius, "--out", str(out), "--force", "-q"]
            w, m = median_of(build, args.repeat)
            results["build", radius] = w
            rows.append((f"build, 4 R2R splits, --radius {radius}", w, m, ""))
            ref = out / "pp_r2r" / "1.0.0"
            floor = [py, str(HERE / "floor.py"), "--reference", str(ref), "--connectivity", conn,
                     "--out", str(work / f"floor-{radius}"), *inputs]
            fw, fm = median_of(floor, args.repeat)
            rows.append((f"floor (read inputs, write the same bytes), --radius {radius}", fw, fm,
                         f"build / floor = {w / fw:.2f}"))
            slow = [py, str(HERE / "baseline.py"), "--connectivity", conn, "--radius", radius,
                    "--out", str(work / f"baseline-{radius}"), *inputs]
            bw, bm = median_of(slow, args.baseline_repeat)
            rows.append((f"straightforward baseline, --radius {radius}", bw, bm,
                         f"baseline / build = {bw / w:.1f}x"))
        train = str(data / "R2R" / "R2R_train.json")
        per_path = {}
        for n in [int(x) for x in args.scale.split(",") if x]:
            synth = work / f"synth_{n}.jsonl"
            subprocess.run([py, str(HERE / "synth.py"), "--connectivity", conn, "--train", train,
                            "-n", str(n), "--out", str(synth)], check=True)
            out = work / f"scale-{n}"
            cmd = [py, "-m", "pp_r2r", "build", "--connectivity", conn, str(synth), "--radius",
                   "none", "--workers", "2", "--out", str(out), "--force", "-q"]
            w, m = median_of(cmd, args.scale_repeat)
            per_path[n] = w / n
            first = per_path[min(per_path)]
            rows.append((f"synthetic {n:,} paths to JSON Lines, --workers 2", w, m,
                         f"{1e6 * w / n:.1f} us/path ({w / n / first:.2f}x of the smallest)"))
            shutil.rmtree(out, ignore_errors=True)
            synth.unlink()
    finally:
        shutil.rmtree(work, ignore_errors=True)

    lines = [
        f"Machine: {machine()}.",
        f"Wall time is the median of {args.repeat} runs ({args.baseline_repeat} for the baseline, "
        f"{args.scale_repeat} for the synthetic series), each a fresh process; peak memory is "
        "the largest resident set of the whole process tree (workers included) over those runs.",
        "",
        "| case | wall (s) | peak memory (MiB) | ratio |",
        "| --- | ---: | ---: | --- |",
    ]
    lines += [f"| {c} | {w:.2f} | {m / 2**20:.0f} | {r} |" for c, w, m, r in rows]
    table = "\n".join(lines)
    print(table)
    if args.write:
        text = (HERE.parent / "BENCHMARKS.md").read_text() if (HERE.parent / "BENCHMARKS.md").exists() else ""
        start, end = "<!-- bench:start -->", "<!-- bench:end -->"
        if start in text and end in text:
            text = text[: text.index(start) + len(start)] + "\n" + table + "\n" + text[text.index(end):]
        else:
            text = f"# Benchmarks\n\n{start}\n{table}\n{end}\n"
        (HERE.parent / "BENCHMARKS.md").write_text(text)


if __name__ == "__main__":
    main()
