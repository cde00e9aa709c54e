"""CPU time of PROPER's own work per training iteration: Algorithm 2's pool and the selection.

What an agent codebase adds to each iteration when it trains with :mod:`pp_r2r.proper`, apart
from the extra rollouts and the losses' tensor work: planning one deletable step per R2R
instruction (Algorithm 1 on its path, computed once per path and cached), matching each
finished rollout against its ground truth, perturbing the matched ones (the PP-R2R entry of
the deleted step), committing them to the pool, drawing the pool's items for the next batch,
and :func:`~pp_r2r.proper.selection.select_samples` on the batch.

The batch is EnvDrop's: 64 R2R instructions drawn from the real train split (plus up to
``--pool-batch`` pool items), on the real connectivity graphs, with rollouts of up to
``--horizon`` (40) viewpoints. A rollout follows its ground truth for a uniformly drawn number
of steps and then walks to random neighbours (a seeded stand-in for the agent). The graphs are
read before the clock starts. The first iterations meet new paths (Algorithm 1 runs: "cold");
the table prints the mean per iteration in windows, and the whole run's mean per part.

    python benchmarks/bench_proper_pool.py [--data ../shared/data] [--iterations 300]
        [--batch 64] [--pool-batch 64] [--horizon 40] [--prob 1.0] [--seed 0]
"""

from __future__ import annotations

import argparse
import random
import statistics
import time
from pathlib import Path

import orjson

from common import DATA
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.proper import PerturbationTable, ProgressivePool, make_items, select_samples

PARTS = ("plan", "match+perturb", "commit", "sample", "select")


def options() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--pool-batch", type=int, default=64)
    ap.add_argument("--horizon", type=int, default=40)
    ap.add_argument("--prob", type=float, default=1.0,
                    help="probability that an R2R instruction is planned a cut [default: 1.0]")
    ap.add_argument("--seed", type=int, default=0)
    return ap


def rollout(path, graph, horizon: int, rng: random.Random) -> list:
    """The ground truth for a random number of steps, then random neighbours."""
    follow = rng.randint(0, len(path) - 1)
    walk = list(path[: follow + 1])
    while len(walk) < horizon and rng.random() > 0.15:
        walk.append(rng.choice(list(graph.neighbors(walk[-1]))))
    return walk


def one_iteration(n, items, pool, graphs, args, rng, clock):
    """One iteration's PROPER work, each part's seconds added to ``clock``."""
    batch = [items[i] for i in rng.sample(range(len(items)), args.batch)]
    trajectories = [rollout(it.entry["path"], graphs[it.entry["scan"]], args.horizon, rng)
                    for it in batch]
    t0 = time.perf_counter()
    plans = pool.plan(batch, args.prob)
    t1 = time.perf_counter()
    for it, traj, plan in zip(batch, trajectories, plans):
        pool.collect(it, traj, n, plan)
    t2 = time.perf_counter()
    pool.commit()
    t3 = time.perf_counter()
    based = pool.sample(k=args.pool_batch)
    t4 = time.perf_counter()
    select_samples(batch + based, len(batch) + len(based), [])
    t5 = time.perf_counter()
    for part, dt in zip(PARTS, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)):
        clock[part] += dt
    return t5 - t0


def main() -> None:
    args = options().parse_args()
    entries = orjson.loads((args.data / "R2R" / "R2R_train.json").read_bytes())
    items = make_items(entries, "R2R_train.json")
    store = ConnectivityStore(args.data / "connectivity")
    t0 = time.perf_counter()
    scans = sorted({e["scan"] for e in entries})
    graphs = {s: store.graph(s) for s in scans}
    for s in scans:
        store.scan(s)
    print(f"{len(items)} train instructions, {len(scans)} scans read in "
          f"{time.perf_counter() - t0:.2f} s (before the clock)")
    pool = ProgressivePool(table=PerturbationTable(store, radius="mean"), seed=args.seed)
    rng = random.Random(args.seed)
    window = max(1, args.iterations // 6)
    total = dict.fromkeys(PARTS, 0.0)
    print(f"\n{'iterations':>12} {'ms/iter':>9} {'median':>7} " + " ".join(f"{p:>14}" for p in PARTS)
          + f" {'pool':>7} {'share':>7}")
    for start in range(1, args.iterations + 1, window):
        clock = dict.fromkeys(PARTS, 0.0)
        stop = min(start + window, args.iterations + 1)
        each = [one_iteration(n, items, pool, graphs, args, rng, clock)
                for n in range(start, stop)]
        k = stop - start
        print(f"{start:>5}-{stop - 1:<6} {1000 * sum(clock.values()) / k:>9.2f} "
              f"{1000 * statistics.median(each):>7.2f} "
              + " ".join(f"{1000 * clock[p] / k:>14.3f}" for p in PARTS)
              + f" {pool.size:>7} {pool.share(len(items)):>7.3f}")
        for p in PARTS:
            total[p] += clock[p]
    n = args.iterations
    print(f"{'all':>12} {1000 * sum(total.values()) / n:>9.2f} {'':>7} "
          + " ".join(f"{1000 * total[p] / n:>14.3f}" for p in PARTS))
    print(f"\nms per iteration, mean (and median) of each window (batch {args.batch} + up to {args.pool_batch} pool items, "
          f"horizon {args.horizon}); the pool's own work is plan + match+perturb + commit + "
          "sample; select is the sample selection of the losses")


if __name__ == "__main__":
    main()
