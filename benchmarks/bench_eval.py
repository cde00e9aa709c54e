"""Wall time of ``pp-r2r eval`` on the whole real val_unseen PP-R2R split (all instructions).

It builds val_unseen with ``--radius none`` into a temporary folder (or takes ``--dataset``),
writes one prediction per instruction (a seeded random walk of 0-12 moves on the episode's graph,
so that every trajectory is scored in full), then times :func:`pp_r2r.evaluate.evaluate` end to
end: reading and checking the split and the predictions, loading the connectivity graphs, the
distance tables and every metric. It prints the median over ``--repeat`` runs, per run and per
1000 scored instructions, for the perturbed graph and for ``--graph full``; then the same for
``--against`` (:func:`pp_r2r.results.runs.compare_results`: both files scored, and the paired
bootstrap of 1000 resamples) and for the bootstrap alone. ``--deletions K`` builds with ``K``
deleted edges per episode (every edge removed from the episode's graph).

    python benchmarks/bench_eval.py [--data ../shared/data] [--dataset DIR] [--deletions K]
        [--repeat 5]
"""

from __future__ import annotations

import random
import statistics
import tempfile
import time
from pathlib import Path

import orjson

from common import val_unseen_dataset, val_unseen_options
from pp_r2r.core.navigation import NavEnv
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.evaluate import evaluate
from pp_r2r.results.compare import paired_comparison
from pp_r2r.results.runs import compare_results


def random_predictions(entries, env, seed=0):
    rng = random.Random(seed)
    preds = []
    for e in entries:
        ep = env.episode(e)
        for k in range(len(e["instructions"])):
            walk = [ep.start]
            for _ in range(rng.randint(0, 12)):
                nbrs = ep.neighbours(walk[-1])
                walk.append(rng.choice(nbrs) if nbrs else walk[-1])
            preds.append({"instr_id": f"{e['path_id']}_{k}", "trajectory": ep.trajectory(walk)})
    return preds


def main() -> None:
    args = val_unseen_options(__doc__.splitlines()[0]).parse_args()
    conn = args.data / "connectivity"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        dataset = val_unseen_dataset(args, tmp)
        entries = orjson.loads((dataset / "R2R_val_unseen.json").read_bytes())
        preds = tmp / "preds.json"
        preds.write_bytes(orjson.dumps(random_predictions(entries, NavEnv(ConnectivityStore(conn)))))
        for graph in ("episode", "full"):
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                result = evaluate(dataset, "val_unseen", preds, connectivity=conn, graph=graph)
                times.append(time.perf_counter() - t0)
            n = result.summary["num_episodes"]
            med = statistics.median(times)
            print(
                f"val_unseen, graph {graph}: {n} instructions ({len(entries)} paths), median "
                f"{med:.3f} s per run over {args.repeat}, {1000 * med / n:.3f} s per 1000 instructions"
            )
        compare(dataset, conn, preds, entries, tmp, args.repeat)


def compare(dataset, conn, preds, entries, tmp, repeat) -> None:
    """``--against`` a stop baseline, end to end, and its bootstrap alone."""
    stop = tmp / "stop.json"
    stop.write_bytes(orjson.dumps([dict(p, trajectory=p["trajectory"][:1])
                                   for p in orjson.loads(preds.read_bytes())]))
    runs, boots = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = compare_results(dataset, "val_unseen", preds, stop, connectivity=conn)
        runs.append(time.perf_counter() - t0)
        half = len(result.episodes) // 2
        t0 = time.perf_counter()
        paired_comparison(result.episodes[:half], result.episodes[half:])
        boots.append(time.perf_counter() - t0)
    n = result.summary["num_episodes"]
    print(f"val_unseen, --against: {n} instructions ({len(entries)} paths), median "
          f"{statistics.median(runs):.3f} s per run over {repeat}; the paired bootstrap "
          f"(1000 resamples) alone {statistics.median(boots):.3f} s")


if __name__ == "__main__":
    main()
