"""Synthetic R2R-like paths at scale, for the build's scale benchmark.

Paths are shortest paths of 4-7 viewpoints between viewpoints of the real train scans, drawn
deterministically from a seed, each with a short instruction, written as JSON Lines:

    python benchmarks/synth.py --connectivity DIR --train R2R_train.json -n 100000 --out aug_100k.jsonl
"""

from __future__ import annotations

import argparse
import math
import random
from pathlib import Path

import networkx as nx
import orjson

from pp_r2r.io.connectivity import ConnectivityStore

WORDS = ("walk past the table", "turn left at the door", "go up the stairs",
         "stop by the sofa", "exit the bedroom", "wait near the plant")


def synth_entries(connectivity, train_file, n, seed=0):
    """``n`` R2R-like entries (``path_id`` 0..n-1), the same for the same seed."""
    rng = random.Random(seed)
    scans = sorted({e["scan"] for e in orjson.loads(Path(train_file).read_bytes())})
    store = ConnectivityStore(connectivity)
    pools = []
    for scan in scans:
        G = store.graph(scan)
        paths = []
        for source, targets in nx.all_pairs_dijkstra_path(G):
            paths.extend(p for p in targets.values() if 4 <= len(p) <= 7)
        paths.sort()
        pools.append((scan, G, paths))
    for i in range(n):
        scan, G, paths = pools[rng.randrange(len(pools))]
        path = paths[rng.randrange(len(paths))]
        length = math.fsum(G[a][b]["weight"] for a, b in zip(path, path[1:]))
        yield {"distance": round(length, 2), "scan": scan, "path_id": i, "path": path,
               "heading": round(rng.uniform(0, 2 * math.pi), 3),
               "instructions": [f"{rng.choice(WORDS)} and {rng.choice(WORDS)}."]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connectivity", required=True)
    ap.add_argument("--train", required=True, help="R2R_train.json: which scans to use")
    ap.add_argument("-n", type=int, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    out = Path(args.out)
    tmp = out.with_name(out.name + ".tmp")
    with open(tmp, "wb") as f:
        for e in synth_entries(args.connectivity, args.train, args.n, args.seed):
            f.write(orjson.dumps(e) + b"\n")
    tmp.replace(out)


if __name__ == "__main__":
    main()
