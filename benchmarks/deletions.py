"""Real PP-R2R builds for K = 1, 2, 3 deletions under every ground-truth policy: sizes, mean
path lengths, and whether each validates clean (README, "Several deleted edges").

    python benchmarks/deletions.py [--data ../shared/data] [--radius mean] [--consecutive]

Prints one Markdown table: per split and K, the episodes and perturbable paths (the same under
every policy) and, per policy, the mean length and viewpoint count of the new paths and the
mean number of detours; then one line per build saying whether ``pp-r2r validate`` found it
clean. Exits 1 if any build is invalid.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

from pp_r2r.builder import build_dataset
from pp_r2r.core.entry import cuts_of
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.io.jsonio import read_entries
from pp_r2r.core.perturb import POLICIES
from pp_r2r.validate import validate_dataset

SPLITS = ("train", "val_seen", "val_unseen")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[1].parent / "shared"
                                          / "data"))
    ap.add_argument("--radius", default="mean")
    ap.add_argument("--consecutive", action="store_true")
    ap.add_argument("--ks", default="1,2,3")
    args = ap.parse_args(argv)
    data = Path(args.data)
    sources = [parse_annotation_arg(str(data / "R2R" / f"R2R_{s}.json")) for s in SPLITS]
    ks = [int(k) for k in args.ks.split(",")]
    rows: dict[tuple[str, int], dict] = {}
    verdicts = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in ks:
            for policy in POLICIES:
                name = f"k{k}-{policy}"
                result = build_dataset(data / "connectivity", sources, tmp, radius=args.radius,
                                       deletions=k, consecutive=args.consecutive,
                                       gt_policy=policy, name=name)
                report = validate_dataset(result.directory, connectivity=data / "connectivity",
                                          annotations=data / "R2R")
                verdicts.append((name, report.valid, report.summary()))
                for split in result.splits:
                    entries = read_entries(result.directory / split.file)
                    row = rows.setdefault((split.source.split, k), {
                        "episodes": split.num_examples,
                        "paths": split.num_perturbable_paths,
                        "input": split.num_input_paths,
                    })
                    row[policy] = (
                        statistics.fmean(e["distance"] for e in entries) if entries else 0.0,
                        statistics.fmean(len(e["path"]) for e in entries) if entries else 0.0,
                        statistics.fmean(len(cuts_of(e["perturbation"]).detours)
                                         for e in entries) if entries else 0.0,
                    )
    print(f"radius {args.radius}" + (", consecutive" if args.consecutive else ""))
    print()
    print("| split | K | perturbable paths | episodes | "
          + " | ".join(f"`{p}`" for p in POLICIES) + " |")
    print("| --- | ---: | ---: | ---: | " + " | ".join("---" for _ in POLICIES) + " |")
    for split in SPLITS:
        for k in ks:
            row = rows[split, k]
            cells = [f"{row[p][0]:.2f} m, {row[p][1]:.2f} vp, {row[p][2]:.2f} det"
                     for p in POLICIES]
            print(f"| {split} | {k} | {row['paths']:,} of {row['input']:,} | "
                  f"{row['episodes']:,} | " + " | ".join(cells) + " |")
    print()
    for name, valid, summary in verdicts:
        print(f"{name}: {'valid' if valid else 'INVALID'} - {summary}")
    return 0 if all(v for _, v, _ in verdicts) else 1


if __name__ == "__main__":
    sys.exit(main())
