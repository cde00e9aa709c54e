"""The I/O floor of a build: read every input, write the same output bytes with orjson.

It parses each connectivity file of the scans a build used and each annotation file, then
serialises a finished build's split files and deletable-edge tables again with orjson and writes
them: the work any build must do, and nothing else. The finished build's files are parsed first
(the objects have to come from somewhere), which this floor counts too, so it is a little above
the true floor.

    python benchmarks/floor.py --reference out/pp_r2r/1.0.0 --connectivity DIR --out DIR R2R_*.json
"""

from __future__ import annotations

import argparse
from pathlib import Path

import orjson


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("annotations", nargs="+")
    ap.add_argument("--connectivity", required=True)
    ap.add_argument("--reference", required=True, help="a finished dataset directory")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    ref, out = Path(args.reference), Path(args.out)
    manifest = orjson.loads((ref / "manifest.json").read_bytes())
    outputs = []
    for s in manifest["splits"]:
        for rel in (s["file"], s["deletable_edges"]["file"]):
            outputs.append((rel, orjson.loads((ref / rel).read_bytes())))
    for f in manifest["inputs"]["connectivity"]:
        orjson.loads((Path(args.connectivity) / f["file"]).read_bytes())
    for a in args.annotations:
        orjson.loads(Path(a).read_bytes())
    (out / "deletable_edges").mkdir(parents=True, exist_ok=True)
    for rel, obj in outputs:
        (out / rel).write_bytes(orjson.dumps(obj) + b"\n")


if __name__ == "__main__":
    main()
