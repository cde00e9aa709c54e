"""``pp-r2r validate`` on the real build of all four R2R splits, against the code of a reference
commit (0959174, before validate became a registry of rules with jsonschema-rs in front).

It checks the reference commit out with ``git worktree add --detach`` into a temporary folder,
builds train, val_seen, val_unseen and test with its code, ``--radius none`` and the default
``--radius mean`` (or takes ``--dataset DIR``, repeatable), and runs
``python -m pp_r2r validate DIR --connectivity ... --annotations ...`` of both codes (this one
with the default ``--workers auto`` and with ``--workers 1``) as fresh processes on the same
datasets, in rotating order (which one goes first changes every round), ``--repeat`` times. It
prints the median wall time and CPU time (user + system of the process tree) of each, their
ratios, and whether the reports are the same bytes.

    python benchmarks/bench_validate.py [--data ../shared/data] [--dataset DIR] [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPLITS = ("train", "val_seen", "val_unseen", "test")


def run_validate(code: Path, argv: list[str]) -> tuple[float, float, bytes]:
    """``(wall s, CPU s, stdout)`` of ``python -m pp_r2r validate ARGV`` with ``code`` first on
    the path."""
    env = {**os.environ, "PYTHONPATH": str(code)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "pp_r2r", "validate", *argv], env=env,
                          capture_output=True, cwd=code)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode not in (0, 1):
        raise SystemExit(f"validate with the code in {code} failed:\n{done.stderr.decode()}")
    return wall, cpu, done.stdout


def build(code: Path, data: Path, out: Path) -> list[Path]:
    """The four splits built by the reference commit's code (``code``), ``--radius none`` and
    ``mean``: a dataset both codes accept (later builds record other generator versions in the
    manifest, which the reference's schema refuses)."""
    files = [str((data / "R2R" / f"R2R_{s}.json").resolve()) for s in SPLITS]
    env = {**os.environ, "PYTHONPATH": str(code)}
    dirs = []
    for radius in ("none", "mean"):
        done = subprocess.run(
            [sys.executable, "-m", "pp_r2r", "build", "--connectivity",
             str((data / "connectivity").resolve()), *files, "--radius", radius,
             "--out", str(out / radius), "--quiet"], env=env, cwd=code, capture_output=True,
            check=True)
        dirs.append(Path(done.stdout.decode().strip()))
    return dirs


def compare(old: Path, new: Path, dataset: Path, data: Path, repeat: int,
            graphs: bool = True) -> dict:
    """The reference code, this code (``--workers auto``, the default) and this code with
    ``--workers 1``, each ``repeat`` times, in rotating order: median (wall, CPU) of each;
    with ``--connectivity`` and ``--annotations``, or (``graphs=False``) with neither."""
    argv = [str(dataset.resolve())]
    if graphs:
        argv += ["--connectivity", str((data / "connectivity").resolve()),
                 "--annotations", str((data / "R2R").resolve())]
    variants = {"old": (old, argv), "new": (new, argv), "one": (new, [*argv, "--workers", "1"])}
    times: dict[str, list] = {name: [] for name in variants}
    outputs = {}
    names = list(variants)
    for k in range(repeat):
        for name in names[k % 3:] + names[:k % 3]:
            code, args = variants[name]
            wall, cpu, stdout = run_validate(code, args)
            times[name].append((wall, cpu))
            outputs[name] = stdout
    med = {name: (statistics.median(w for w, _ in t), statistics.median(c for _, c in t))
           for name, t in times.items()}
    return {"dataset": dataset, "graphs": graphs, **med,
            "same": outputs["old"] == outputs["new"] == outputs["one"],
            "report": outputs["new"].decode()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--dataset", type=Path, action="append", default=[],
                        help="a built dataset directory to validate instead of fresh builds")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--commit", default="0959174", help="the reference commit")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "reference"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--quiet",
                        str(old), args.commit], check=True)
        try:
            datasets = args.dataset or build(old, args.data, Path(tmp) / "built")
            rows = [compare(old, ROOT, d, args.data, args.repeat, graphs)
                    for graphs in (True, False) for d in datasets]
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           check=True)
    print(f"pp-r2r validate, with --connectivity --annotations and with neither (no graph "
          f"checks), median of {args.repeat} fresh "
          f"processes each, in rotating order; {args.commit} against the working tree with "
          "--workers auto (the default) and --workers 1; CPU: user + system of the process "
          "tree")
    print(f"| dataset | checks | {args.commit} wall s | now wall s | ratio | --workers 1 wall s "
          f"| ratio | {args.commit} CPU s | now CPU s | ratio | --workers 1 CPU s | ratio "
          "| same report |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    for r in rows:
        (ow, oc), (nw, nc), (w1, c1) = r["old"], r["new"], r["one"]
        checks = "graphs, inputs" if r["graphs"] else "files only"
        print(f"| {r['dataset'].parent.parent.name}/{r['dataset'].parent.name} | {checks} | "
              f"{ow:.2f} | {nw:.2f} | {ow / nw:.2f}x | {w1:.2f} | {ow / w1:.2f}x | {oc:.2f} | {nc:.2f} | "
              f"{oc / nc:.2f}x | {c1:.2f} | {oc / c1:.2f}x | {'yes' if r['same'] else 'NO'} |")
    for r in rows:
        if r["graphs"]:
            print(r["report"], end="")


if __name__ == "__main__":
    main()
