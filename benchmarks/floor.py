"""The I/O floor of a build: read and parse every input, write the build's output bytes.

In one process, it reads and parses (orjson) each annotation file and the connectivity file of
each scan they use, which is what the build reads; then it writes the output files of a finished
build, read as bytes and never parsed (the cheapest code that can make them): every split file,
deletable-edge table and the manifest. Whatever a build does beyond this is the perturbation
itself. The interpreter's start-up counts here as in the build: run it as a fresh process.

    python benchmarks/floor.py --reference out/pp_r2r/1.0.0 --connectivity DIR --out DIR R2R_*.json

The annotation files may be JSON arrays or JSON Lines, gzipped or not.
"""

from __future__ import annotations

import argparse
import gzip
from pathlib import Path

import orjson


def read_inputs(annotations: list[str], connectivity: str) -> int:
    """Parse every annotation file and the connectivity file of every scan they use; the
    number of entries."""
    scans, entries = set(), 0
    for a in annotations:
        data = Path(a).read_bytes()
        if a.endswith(".gz"):
            data = gzip.decompress(data)
        if a.removesuffix(".gz").endswith(".jsonl"):
            items = [orjson.loads(line) for line in data.splitlines() if line.strip()]
        else:
            items = orjson.loads(data)
        scans.update(e["scan"] for e in items)
        entries += len(items)
    for scan in sorted(scans):
        orjson.loads((Path(connectivity) / f"{scan}_connectivity.json").read_bytes())
    return entries


def copy_outputs(reference: Path, out: Path) -> int:
    """Write every file of the finished dataset ``reference`` under ``out``, as bytes; the
    number of bytes."""
    size = 0
    for f in sorted(p for p in reference.rglob("*") if p.is_file()):
        target = out / f.relative_to(reference)
        target.parent.mkdir(parents=True, exist_ok=True)
        size += target.write_bytes(f.read_bytes())
    return size


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("annotations", nargs="+")
    ap.add_argument("--connectivity", required=True)
    ap.add_argument("--reference", required=True, help="a finished dataset directory")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    read_inputs(args.annotations, args.connectivity)
    copy_outputs(Path(args.reference), Path(args.out))


if __name__ == "__main__":
    main()
