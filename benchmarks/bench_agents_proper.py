"""CPU time per training iteration of EnvDrop and Recurrent-VLN-BERT, without and with PROPER.

Each codebase is set up as ``tests/test_agents_proper.py`` sets it up (a copy of the peer with
its environment and PROPER patches, the real simulator, made-up 36 x 2048 features), here with
all the R2R and PP-R2R entries of the test's two val_unseen scans as its train split, at the
size it trains at: EnvDrop with its run script's flags (``--angleFeatSize 128 --subout max
--mlWeight 0.2``, batch 64, LSTM 512), Recurrent-VLN-BERT with PREVALENT's size (9 language and
4 cross-modal layers of 768, where its pretrained weights would load; ``--angleFeatSize 128``,
batch 8). Its own ``train.py`` runs ``--iters N`` without ``--proper``, then with it (the
patches' defaults: ``--properPoolShare 0.25 --properPlan 0.5 --properIntra 2``), one iteration
at a time, from untrained weights. The table gives the median CPU seconds of an iteration (the
first left out: warm-up), the difference, the pool's own work inside a PROPER iteration
(planning, matching and perturbing by Algorithm 1, the intra-negatives' items, the sample
selection, the pool's bookkeeping) and its share of the baseline iteration, and each run's peak
resident memory (without, with ``--proper``). The rest of the difference is the extra
rollouts (the intra-negatives teacher-forced) and the losses' tensor work.

    python benchmarks/bench_agents_proper.py [--data ../shared/data] [--iters 4]
        [--codebase envdrop --codebase recurrent-vln-bert]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from common import DATA  # noqa: E402
from test_agents_proper import pp_entries, setup_codebase  # noqa: E402

TRAINS_AT = {
    "envdrop": ["--attn", "soft", "--featdropout", "0.3", "--angleFeatSize", "128",
                "--feedback", "sample", "--mlWeight", "0.2", "--subout", "max", "--dropout",
                "0.5", "--optim", "rms", "--lr", "1e-4", "--maxAction", "35",
                "--batchSize", "64"],
    "recurrent-vln-bert": ["--vlnbert", "prevalent", "--maxAction", "15", "--batchSize", "8",
                           "--feedback", "sample", "--lr", "1e-5", "--optim", "adamW",
                           "--mlWeight", "0.20", "--maxInput", "80", "--angleFeatSize", "128",
                           "--featdropout", "0.4", "--dropout", "0.5"],
}
"""Each codebase's own run script (EnvDrop ``run/agent.bash``, Recurrent-VLN-BERT
``run/train_agent.bash``), less its data and logging options."""


def options() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--iters", type=int, default=4, help="iterations per run [default: 4]")
    ap.add_argument("--codebase", action="append", choices=sorted(TRAINS_AT))
    return ap


def run(codebase: str, repo: Path, name: str, args: list) -> dict:
    """The codebase's ``train.py`` under the test's harness, timed one iteration at a time."""
    out = repo / f"bench-{name}.json"
    env = dict(os.environ, PP_R2R_BENCH="full", OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "test_agents_proper.py"),
                           codebase, str(repo), str(out), "--name", name] + args,
                          capture_output=True, text=True, env=env)
    if proc.returncode:
        sys.exit(f"{codebase} {name} failed:\n{proc.stderr[-3000:]}")
    return json.loads(out.read_text())


def measure(codebase: str, entries: dict, work: Path, iters: int) -> dict:
    repo = setup_codebase(codebase, entries, work, train=len(entries["pp"]))  # batch 64 fits
    common = ["--train", "listener", "--iters", str(iters)] + TRAINS_AT[codebase]
    base = run(codebase, repo, "base", common)
    proper = run(codebase, repo, "proper", common + ["--proper"])
    b = statistics.median(base["iterations"][1:])
    p = statistics.median(proper["iterations"][1:])
    pool = statistics.median(proper["pool_seconds"][1:])
    return {"baseline": b, "proper": p, "pool": pool,
            "rss": (base["max_rss_kib"] / 2**20, proper["max_rss_kib"] / 2**20)}


def main(argv=None) -> None:
    a = options().parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "build").mkdir()
        entries = pp_entries(a.data, tmp / "build")
        rows = {}
        for codebase in a.codebase or sorted(TRAINS_AT):
            (tmp / codebase).mkdir()
            rows[codebase] = measure(codebase, entries, tmp / codebase, a.iters)
    print(f"CPU seconds per training iteration, median of {a.iters - 1} (1 warm-up left out)")
    print(f"{'codebase':<20} {'baseline':>9} {'--proper':>9} {'diff':>8} {'pool':>8} "
          f"{'pool/base':>9} {'peak GiB':>13}")
    for codebase, r in rows.items():
        print(f"{codebase:<20} {r['baseline']:9.3f} {r['proper']:9.3f} "
              f"{r['proper'] - r['baseline']:+8.3f} {r['pool']:8.4f} "
              f"{100 * r['pool'] / r['baseline']:8.2f}% {r['rss'][0]:6.2f} {r['rss'][1]:6.2f}")


if __name__ == "__main__":
    main()
