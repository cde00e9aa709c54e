"""`make bench`: the build against its yardsticks, whole processes, medians, ratios in one run.

Cases (each a fresh process, so the interpreter's start-up counts in every row; wall time and
the CPU time of the whole process tree, and its peak resident memory, sampled every 10 ms in one
more run that is not timed):

* the real build of the four R2R splits, ``--radius none`` and ``mean``, with the default
  ``--workers auto`` and with ``--workers 1``;
* the true floor (``floor.py``): read and parse every input, write the build's bytes;
* ``validate`` of the ``--radius none`` build, with the default workers and with one;
* the straightforward networkx baseline (``baseline.py``) and the copy-per-cut one;
* a scale series of distinct synthetic paths (``synth.py``), 10k, 100k and 1M, built to JSON
  Lines with ``--workers 2``;
* where the time of the real build goes: cProfile of one in-process build, by area.

The real-data cases run in alternating rounds (build, floor, baseline, ...), so that a busy
machine slows them alike; each figure is the median over the rounds, and build / floor the
median of the rounds' ratios (the two run one after the other). The table goes to stdout
and, with ``--write``, between the markers of BENCHMARKS.md.

    python benchmarks/run.py [--data ../shared/data] [--rounds 11] [--scale 10000,100000,1000000]
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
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
PY = sys.executable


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


ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
"""Every case's environment: the bytecode cache on, as an installed package has it (pip compiles
it at install)."""


def measure(cmd: list[str], env: dict | None = None, sample: bool = False
            ) -> tuple[float, float, int]:
    """``(wall seconds, CPU seconds of the process tree, peak tree RSS bytes)`` of one run; the
    peak only with ``sample`` (else 0): the sampler reads ``/proc`` every 10 ms, which takes CPU
    from the run on a two-core machine, so the timed runs are not sampled."""
    peak = 0
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=ENV if env is None else env)
    done = threading.Event()

    def sampled():
        nonlocal peak
        while not done.is_set():
            peak = max(peak, tree_rss(proc.pid))
            done.wait(0.01)

    sampler = threading.Thread(target=sampled, daemon=True) if sample else None
    if sampler:
        sampler.start()
    _, err = proc.communicate()
    wall = time.perf_counter() - t0
    done.set()
    if sampler:
        sampler.join()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{err.decode()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, peak


class Case:
    """One command, run once per round; medians over the rounds. Its peak memory comes from
    one more run, before the first round, sampled and not timed."""

    def __init__(self, label: str, cmd: list[str], rounds: int, env: dict | None = None):
        self.label, self.cmd, self.rounds, self.env = label, cmd, rounds, env
        self.runs: list[tuple[float, float, int]] = []
        self.peak: int | None = None

    def run(self) -> None:
        if self.peak is None:
            self.peak = measure(self.cmd, self.env, sample=True)[2]
        if len(self.runs) < self.rounds:
            self.runs.append(measure(self.cmd, self.env))

    @property
    def wall(self) -> float:
        return statistics.median(r[0] for r in self.runs)

    @property
    def cpu(self) -> float:
        return statistics.median(r[1] for r in self.runs)

    def ratios(self, other: Case) -> list[float]:
        """This case's wall time over ``other``'s in each round: the two run one after the
        other, so that a machine that is busier in one round than in the next (a shared host
        drifts by a third over minutes) slows both alike."""
        return [a[0] / b[0] for a, b in zip(self.runs, other.runs)]

    def ratio(self, other: Case) -> float:
        """The median of :meth:`ratios`."""
        return statistics.median(self.ratios(other))

    def spread(self, other: Case) -> str:
        """The first and third quartiles of :meth:`ratios`, as ``"a-b"``."""
        r = self.ratios(other)
        q1, _, q3 = statistics.quantiles(r, n=4) if len(r) > 1 else (r[0], r[0], r[0])
        return f"{q1:.2f}-{q3:.2f}"


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    load = " ".join(f"{x:.1f}" for x in os.getloadavg())
    return (f"{cpu}, {os.cpu_count()} cores, {mem:.0f} GiB RAM, Python "
            f"{platform.python_version()}, {platform.system()} {platform.release()}; load "
            f"average at the start {load}")


PROGRAM = Path(PY).parent / "pp-r2r"
"""The ``pp-r2r`` program as installed beside this interpreter (``python -m pp_r2r`` where it is
not): what a researcher runs."""


def build_cmd(conn: str, inputs: list[str], out: Path, *options: str) -> list[str]:
    program = [str(PROGRAM)] if PROGRAM.is_file() else [PY, "-m", "pp_r2r"]
    return [*program, "build", "--connectivity", conn, *inputs, "--out", str(out), "--force",
            "-q", *options]


def real_cases(data: Path, work: Path, args) -> dict[tuple[str, str], Case]:
    """The real-data cases, run in alternating rounds."""
    conn = str(data / "connectivity")
    inputs = [str(data / "R2R" / f"R2R_{s}.json") for s in SPLITS]
    cases: dict[tuple[str, str], Case] = {}
    for radius in ("none", "mean"):
        out = work / f"build-{radius}"
        subprocess.run(build_cmd(conn, inputs, out, "--radius", radius), check=True, env=ENV,
                       stdout=subprocess.DEVNULL)  # warm-up, and the floor's reference
        cases["build", radius] = Case(f"build, 4 R2R splits, --radius {radius}",
                                      build_cmd(conn, inputs, out, "--radius", radius),
                                      args.rounds)
        cases["floor", radius] = Case(
            f"true floor, --radius {radius}",
            [PY, str(HERE / "floor.py"), "--reference", str(out / "pp_r2r" / "1.0.0"),
             "--connectivity", conn, "--out", str(work / f"floor-{radius}"), *inputs],
            args.rounds)
        cases["build1", radius] = Case(f"build, --workers 1, --radius {radius}",
                                       build_cmd(conn, inputs, work / "b1", "--radius", radius,
                                                 "--workers", "1"), args.rounds)
        cases["networkx", radius] = Case(
            f"networkx baseline, --radius {radius}",
            [PY, str(HERE / "baseline.py"), "--connectivity", conn, "--radius", radius,
             "--out", str(work / f"nx-{radius}"), *inputs], args.baseline_rounds)
        cases["copy", radius] = Case(
            f"copy-per-cut baseline, --radius {radius}",
            [PY, str(HERE / "baseline.py"), "--method", "copy", "--connectivity", conn,
             "--radius", radius, "--out", str(work / f"copy-{radius}"), *inputs],
            args.copy_rounds)
    program = [str(PROGRAM)] if PROGRAM.is_file() else [PY, "-m", "pp_r2r"]
    dataset = str(work / "build-none" / "pp_r2r" / "1.0.0")
    cases["validate", "auto"] = Case("validate, the --radius none build",
                                     [*program, "validate", dataset], args.rounds)
    cases["validate", "1"] = Case("validate, --workers 1",
                                  [*program, "validate", dataset, "--workers", "1"],
                                  args.rounds)
    for _ in range(args.rounds):
        for case in cases.values():
            case.run()
    return cases


def scale_cases(data: Path, work: Path, sizes: list[int], rounds: int) -> list[tuple[int, Case]]:
    """The synthetic series: the first ``n`` entries of one set of distinct paths."""
    if not sizes:
        return []
    full = work / "synth.jsonl"
    subprocess.run([PY, str(HERE / "synth.py"), "--connectivity", str(data / "connectivity"),
                    "--train", str(data / "R2R" / "R2R_train.json"), "-n", str(max(sizes)),
                    "--out", str(full)], check=True)
    out = []
    for n in sizes:
        part = work / f"synth_{n}.jsonl"
        with open(full, "rb") as src, open(part, "wb") as dst:
            for _, line in zip(range(n), src):
                dst.write(line)
        case = Case(f"{n:,} distinct synthetic paths to JSON Lines, --workers 2",
                    build_cmd(str(data / "connectivity"), [str(part)], work / f"scale-{n}",
                              "--radius", "mean", "--workers", "2"), rounds)
        for _ in range(rounds):
            case.run()
        shutil.rmtree(work / f"scale-{n}", ignore_errors=True)
        part.unlink()
        out.append((n, case))
    full.unlink()
    return out


def tables(cases, scale, args, host: str) -> str:
    rows = ["| case | wall (s) | CPU (s) | peak memory (MiB) | ratio |",
            "| --- | ---: | ---: | ---: | --- |"]

    def row(case: Case, ratio: str = "") -> None:
        rows.append(f"| {case.label} | {case.wall:.2f} | {case.cpu:.2f} | "
                    f"{case.peak / 2**20:.0f} | {ratio} |")

    targets = ["| target | measured | met |", "| --- | --- | --- |"]
    for radius in ("none", "mean"):
        b, f = cases["build", radius], cases["floor", radius]
        nx, cp = cases["networkx", radius], cases["copy", radius]
        row(b)
        row(cases["build1", radius], f"{cases['build1', radius].wall / b.wall:.2f}x the default")
        row(f, f"build / floor = {b.ratio(f):.2f} (quartiles {b.spread(f)})")
        row(nx, f"networkx / build = {nx.wall / b.wall:.1f}x")
        row(cp, f"copy / build = {cp.wall / b.wall:.1f}x")
        targets.append(f"| `{radius}`: build >= 10x faster than the networkx baseline | "
                       f"{nx.wall / b.wall:.1f}x | {'yes' if nx.wall / b.wall >= 10 else 'no'} |")
        targets.append(f"| `{radius}`: build within 3x of the true floor | "
                       f"{b.ratio(f):.2f}x (quartiles {b.spread(f)}) | "
                       f"{'yes' if b.ratio(f) <= 3 else 'no'} |")
    v, v1 = cases["validate", "auto"], cases["validate", "1"]
    row(v)
    row(v1, f"{v1.wall / v.wall:.2f}x the default")
    targets.append(f"| `validate` of the real build under 2 s | {v.wall:.2f} s | "
                   f"{'yes' if v.wall < 2 else 'no'} |")
    per_path = {}
    for n, case in scale:
        per_path[n] = case.wall / n
        row(case, f"{1e6 * case.wall / n:.1f} us/path")
    if 10**6 in per_path:
        big = dict(scale)[10**6]
        targets.append(f"| 1M distinct paths under 75 s (`--workers 2`) | {big.wall:.1f} s | "
                       f"{'yes' if big.wall < 75 else 'no'} |")
        targets.append(f"| 1M: under 4 GiB for the whole process tree | "
                       f"{big.peak / 2**30:.2f} GiB | {'yes' if big.peak < 4 * 2**30 else 'no'} |")
    if 10**5 in per_path and 10**6 in per_path:
        r = per_path[10**6] / per_path[10**5]
        targets.append(f"| cost per path 100k -> 1M flat within 1.5x | {r:.2f}x | "
                       f"{'yes' if 1 / 1.5 <= r <= 1.5 else 'no'} |")
    head = [
        f"Machine: {host}.",
        "",
        f"Each figure is the median over {args.rounds} alternating rounds ({args.baseline_rounds} "
        f"for the networkx baseline, {args.copy_rounds} for the copy-per-cut one, "
        f"{args.scale_rounds} for each synthetic size), every run a fresh process; build / "
        "floor is the median of the rounds' ratios (the two run one after the other), with "
        "their first and third quartiles; CPU is "
        "user plus system time of the whole process tree, peak memory its largest resident set "
        "(workers included), sampled every 10 ms in one more run that is not timed (sampling "
        "takes CPU from the run).",
        "",
    ]
    return "\n".join(head + rows + [""] + targets)


def write_section(text: str, name: str, body: str) -> str:
    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    if start in text and end in text:
        return text[: text.index(start) + len(start)] + "\n" + body + "\n" + text[text.index(end):]
    return text + f"\n{start}\n{body}\n{end}\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(HERE.parent.parent / "shared" / "data"))
    ap.add_argument("--rounds", type=int, default=11)
    ap.add_argument("--baseline-rounds", type=int, default=3)
    ap.add_argument("--copy-rounds", type=int, default=1)
    ap.add_argument("--scale", default="10000,100000,1000000")
    ap.add_argument("--scale-rounds", type=int, default=3)
    ap.add_argument("--write", action="store_true", help="also write BENCHMARKS.md")
    args = ap.parse_args(argv)
    data = Path(args.data)
    if not (data / "connectivity").is_dir():
        raise SystemExit(f"no data at {data}: pass --data")
    host = machine()  # before the runs: the load average is the machine's, not the bench's
    work = Path(tempfile.mkdtemp(prefix="pp_r2r_bench."))
    try:
        cases = real_cases(data, work, args)
        scale = scale_cases(data, work, [int(x) for x in args.scale.split(",") if x],
                            args.scale_rounds)
        profile = subprocess.run([PY, str(HERE / "profile_build.py"), "--data", str(data)],
                                 check=True, capture_output=True, text=True).stdout.strip()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    table = tables(cases, scale, args, host)
    print(table + "\n\n" + profile)
    if args.write:
        md = HERE.parent / "BENCHMARKS.md"
        text = md.read_text() if md.exists() else "# Benchmarks\n"
        for name, body in (("bench", table), ("profile", profile)):
            text = write_section(text, name, body)
        md.write_text(text)


if __name__ == "__main__":
    main()
