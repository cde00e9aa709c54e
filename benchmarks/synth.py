"""Synthetic R2R-like entries at scale, every path distinct, for the build's scale benchmark.

Each path is a random simple walk (no viewpoint twice) on one of the scans of the connectivity
folder (the 90 released ones): its start is drawn uniformly from all their viewpoints, so a scan
is drawn in proportion to its size, and its number of viewpoints from the lengths of the R2R
train paths (5, 6 or 7 viewpoints, a few 4); a walk that gets stuck, or that an earlier entry
already holds, is drawn again. So no path repeats, and the build's per-path memo never answers:
every entry costs a full evaluation, as in an augmentation set or RxR-sized data of new paths.
Each entry has one short instruction. Deterministic for a seed; written as JSON Lines:

    python benchmarks/synth.py --connectivity DIR --train R2R_train.json -n 100000 --out synth.jsonl
"""

from __future__ import annotations

import argparse
import bisect
import math
import random
from itertools import accumulate
from pathlib import Path

import orjson

from pp_r2r.io.connectivity import ConnectivityStore

WORDS = ("walk past the table", "turn left at the door", "go up the stairs",
         "stop by the sofa", "exit the bedroom", "wait near the plant")


def scans_of(connectivity: str | Path) -> list[str]:
    return sorted(p.name.removesuffix("_connectivity.json")
                  for p in Path(connectivity).glob("*_connectivity.json"))


def synth_entries(connectivity, train_file, n, seed=0):
    """``n`` R2R-like entries with distinct paths (``path_id`` 0..n-1), the same for a seed."""
    rng = random.Random(seed)
    lengths = [len(e["path"]) for e in orjson.loads(Path(train_file).read_bytes())
               if len(e["path"]) > 1]
    store = ConnectivityStore(connectivity)
    graphs = []
    for scan in scans_of(connectivity):
        sg = store.scan(scan)
        adj: list[list[int]] = [[] for _ in sg.nodes]
        weight = {}
        for i, j, w in sg.edges:
            adj[i].append(j)
            adj[j].append(i)
            weight[i, j] = weight[j, i] = w
        graphs.append((scan, sg.nodes, adj, weight))
    sizes = list(accumulate(len(g[1]) for g in graphs))
    seen: set[tuple] = set()
    made = 0
    while made < n:
        start = rng.randrange(sizes[-1])
        s = bisect.bisect_right(sizes, start)
        scan, nodes, adj, weight = graphs[s]
        walk = [start - (sizes[s - 1] if s else 0)]
        want = rng.choice(lengths)
        while len(walk) < want:
            options = [y for y in adj[walk[-1]] if y not in walk]
            if not options:
                break
            walk.append(rng.choice(options))
        key = (s, *walk)
        if len(walk) < want or key in seen:
            continue
        seen.add(key)
        length = math.fsum(weight[a, b] for a, b in zip(walk, walk[1:]))
        yield {"distance": round(length, 2), "scan": scan, "path_id": made,
               "path": [nodes[x] for x in walk], "heading": round(rng.uniform(0, 2 * math.pi), 3),
               "instructions": [f"{rng.choice(WORDS)} and {rng.choice(WORDS)}."]}
        made += 1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connectivity", required=True)
    ap.add_argument("--train", required=True, help="R2R_train.json: the lengths of its paths")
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
