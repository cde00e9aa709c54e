"""``pp-r2r validate`` on the real build of all four R2R splits, against the code of a reference
commit (0959174, before validate became a registry of rules with jsonschema-rs in front).

It checks the reference commit out with ``git worktree add --detach`` into a temporary folder,
builds train, val_seen, val_unseen and test with its code, ``--radius none`` and the default
``--radius mean`` (or takes ``--dataset DIR``, repeatable), and runs
``python -m pp_r2r validate DIR --connectivity ... --annotations ...`` of both codes as fresh
processes on the same datasets, alternately (which one goes first swaps every round), ``--repeat``
times. It prints the median wall time and CPU time (user + system of the child) of each, their
ratio, and whether the two reports are the same bytes.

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


def compare(old: Path, new: Path, dataset: Path, data: Path, repeat: int) -> dict:
    argv = [str(dataset.resolve()), "--connectivity", str((data / "connectivity").resolve()),
            "--annotations", str((data / "R2R").resolve())]
    times: dict[str, list] = {"old": [], "new": []}
    outputs = {}
    for k in range(repeat):
        for name in (("old", "new") if k % 2 == 0 else ("new", "old")):
            wall, cpu, stdout = run_validate(old if name == "old" else new, argv)
            times[name].append((wall, cpu))
            outputs[name] = stdout
    med = {name: (statistics.median(w for w, _ in t), statistics.median(c for _, c in t))
           for name, t in times.items()}
    return {"dataset": dataset, "old": med["old"], "new": med["new"],
            "same": outputs["old"] == outputs["new"], "report": outputs["new"].decode()}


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
            rows = [compare(old, ROOT, d, args.data, args.repeat) for d in datasets]
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           check=True)
    print(f"pp-r2r validate --connectivity --annotations, median of {args.repeat} fresh "
          f"processes each, alternately; {args.commit} against the working tree")
    print(f"| dataset | {args.commit} wall s | now wall s | wall ratio | {args.commit} CPU s | "
          "now CPU s | CPU ratio | same report |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        (ow, oc), (nw, nc) = r["old"], r["new"]
        print(f"| {r['dataset'].parent.parent.name}/{r['dataset'].parent.name} | {ow:.2f} | "
              f"{nw:.2f} | {ow / nw:.1f}x | {oc:.2f} | {nc:.2f} | {oc / nc:.1f}x | "
              f"{'yes' if r['same'] else 'NO'} |")
    for r in rows:
        print(r["report"], end="")


if __name__ == "__main__":
    main()
