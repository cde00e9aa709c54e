"""The test suite against that of a reference commit (0959174, before the layered redesign).

It checks the reference commit out with ``git worktree add --detach`` into a temporary folder,
runs its suite and then this working tree's, one after the other, each with ``python -m pytest
-q -p no:cacheprovider --junitxml=...`` from its own folder (the same interpreter and packages),
and prints each suite's wall time and test count, the time of each test module (a ``*_multi``
module of the reference counts as its general twin, into which the redesign merged it), and the
totals over the modules both suites have.

    python benchmarks/bench_suite.py [--commit 0959174] [--also test_eval_realdata=test_eval]

``--also NEW=OLD`` counts a module of this tree as the successor of a reference module (for
example the real-data part of ``test_eval_multi``, now ``test_eval_realdata``). It takes about
as long as the two suites (some 10 minutes on two cores).
"""

from __future__ import annotations

import argparse
import collections
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_suite(folder: Path, junit: Path) -> tuple[float, str]:
    """``(wall s, pytest's last line)`` of the suite in ``folder``."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           f"--junitxml={junit}"], cwd=folder, capture_output=True, text=True)
    wall = time.perf_counter() - start
    last = (done.stdout.strip().splitlines() or ["(no output)"])[-1]
    if done.returncode != 0:
        raise SystemExit(f"the suite in {folder} failed: {last}")
    return wall, last


def module_times(junit: Path, rename: dict[str, str]) -> tuple[dict, dict]:
    """Seconds and tests per test module (doctests together as ``doctests``)."""
    seconds, tests = collections.Counter(), collections.Counter()
    for case in ET.parse(junit).iter("testcase"):
        name = case.get("classname") or "?"
        module = name.split(".")[1] if name.startswith("tests.") else "doctests"
        module = rename.get(module, module).removesuffix("_multi")
        seconds[module] += float(case.get("time") or 0)
        tests[module] += 1
    return seconds, tests


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commit", default="0959174")
    parser.add_argument("--also", action="append", default=[], metavar="NEW=OLD")
    args = parser.parse_args()
    rename = dict(pair.split("=", 1) for pair in args.also)
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "reference"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--quiet",
                        str(old), args.commit], check=True)
        try:
            old_wall, old_last = run_suite(old, Path(tmp) / "old.xml")
            new_wall, new_last = run_suite(ROOT, Path(tmp) / "new.xml")
            (os_, on), (ns, nn) = (module_times(Path(tmp) / "old.xml", {}),
                                   module_times(Path(tmp) / "new.xml", rename))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           check=True)
    print(f"{args.commit}: {old_last} (wall {old_wall:.0f} s); now: {new_last} "
          f"(wall {new_wall:.0f} s)")
    print(f"| module | {args.commit} s | tests | now s | tests |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for m in sorted(set(os_) | set(ns), key=lambda m: -max(os_.get(m, 0), ns.get(m, 0))):
        print(f"| {m} | {os_.get(m, 0):.1f} | {on.get(m, 0)} | {ns.get(m, 0):.1f} | "
              f"{nn.get(m, 0)} |")
    common = [m for m in os_ if m in ns]
    print(f"| **modules in both** | {sum(os_[m] for m in common):.1f} | "
          f"{sum(on[m] for m in common)} | {sum(ns[m] for m in common):.1f} | "
          f"{sum(nn[m] for m in common)} |")


if __name__ == "__main__":
    main()
