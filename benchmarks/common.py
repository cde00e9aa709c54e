"""What ``bench_eval.py`` and ``bench_render.py`` share: their options and the val_unseen
dataset they time (built into a temporary folder unless ``--dataset`` names one)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pp_r2r.builder import build_dataset
from pp_r2r.io.annotations import parse_annotation_arg

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def val_unseen_options(description: str) -> argparse.ArgumentParser:
    """``--data``, ``--dataset``, ``--deletions`` and ``--repeat``; a script adds its own."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--dataset", type=Path, help="a built dataset directory with val_unseen")
    ap.add_argument("--deletions", type=int, default=1,
                    help="deleted edges per episode of the build [default: 1]")
    ap.add_argument("--repeat", type=int, default=5)
    return ap


def val_unseen_dataset(args: argparse.Namespace, tmp: Path) -> Path:
    """``args.dataset``, or real val_unseen built with ``--radius none`` into ``tmp``."""
    if args.dataset is not None:
        return args.dataset
    src = parse_annotation_arg(str(args.data / "R2R" / "R2R_val_unseen.json"))
    return build_dataset(args.data / "connectivity", [src], tmp / "out", radius="none",
                         deletions=args.deletions).directory
