"""Wall time of ``pp-r2r validate`` on the real build of all four R2R splits.

It builds train, val_seen, val_unseen and test with ``--radius none`` and the default
``--radius mean`` into a temporary folder (or takes ``--dataset DIR``, repeatable), then times
:func:`pp_r2r.validate.validate_dataset` end to end, with the graph checks
(``--connectivity``) and, for the ``none`` build, the input checks (``--annotations``): reading
and hashing every file, every schema, every invariant. It prints the median over ``--repeat``
runs, and the same without the graphs.

    python benchmarks/bench_validate.py [--data ../shared/data] [--dataset DIR] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from pp_r2r.build import build_dataset
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.validate import validate_dataset

SPLITS = ("train", "val_seen", "val_unseen", "test")


def timed(repeat: int, fn) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[2]
                        / "shared" / "data")
    parser.add_argument("--dataset", type=Path, action="append", default=[],
                        help="a built dataset directory to time instead of fresh builds")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    conn = args.data / "connectivity"
    with tempfile.TemporaryDirectory() as tmp:
        datasets = [(d, None) for d in args.dataset]
        if not datasets:
            files = [parse_annotation_arg(str(args.data / "R2R" / f"R2R_{s}.json"))
                     for s in SPLITS]
            for radius in ("none", "mean"):
                built = build_dataset(conn, files, Path(tmp) / radius, radius=radius)
                datasets.append((built.directory, args.data / "R2R" if radius == "none" else None))
        for directory, inputs in datasets:
            full, report = timed(args.repeat, lambda: validate_dataset(
                directory, connectivity=conn, annotations=inputs))
            bare, _ = timed(args.repeat, lambda: validate_dataset(directory))
            status = "valid" if report.valid else f"{len(report.problems)} problems"
            print(f"{directory}: {status}, {report.entries_checked} episodes, "
                  f"{report.input_paths_checked} input paths")
            print(f"  with graphs{' and inputs' if inputs else ''}: median {full:.2f} s "
                  f"over {args.repeat} runs; without graphs: median {bare:.2f} s")


if __name__ == "__main__":
    main()
