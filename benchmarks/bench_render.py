"""Wall time of ``pp-r2r render`` for one real val_unseen episode (the "< 2 s" claim).

It builds val_unseen with ``--radius none`` into a temporary folder (or takes ``--dataset``),
then times, for the episode ``--id`` (a new ``path_id``; default: the one with the median
detour length), the whole command in a fresh process (``python -m pp_r2r render ...``: Python,
pp_r2r and matplotlib imports, finding the id in the split files, loading the scan's graph,
drawing, writing the PNG), and :func:`pp_r2r.render.render_episodes` in this process (imports
already done), PNG, SVG and PDF in each view (``path``, the default, places the viewpoint
numbers after a layout pass; ``floor`` does not). It prints the median over ``--repeat`` runs
of each.
``--deletions K`` builds with ``K`` deleted edges per episode (the median is then over the
detours' total length).

    python benchmarks/bench_render.py [--data ../shared/data] [--dataset DIR] [--id ID]
        [--deletions K] [--repeat 5]
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import orjson

from common import val_unseen_dataset, val_unseen_options
from pp_r2r.core.entry import cuts_of
from pp_r2r.render import FORMATS, VIEWS, render_episodes


def detour_length(entry: dict) -> float:
    """The total length of an entry's detours (one for ``--deletions 1``)."""
    return sum(d.length for d in cuts_of(entry["perturbation"]).detours)


def main() -> None:
    ap = val_unseen_options(__doc__.splitlines()[0])
    ap.add_argument("--id", help="the path_id to render [default: the median detour]")
    args = ap.parse_args()
    conn = args.data / "connectivity"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        dataset = val_unseen_dataset(args, tmp)
        episode_id = args.id
        if episode_id is None:
            entries = orjson.loads((dataset / "R2R_val_unseen.json").read_bytes())
            entries.sort(key=lambda e: (detour_length(e), e["path_id"]))
            episode_id = str(entries[len(entries) // 2]["path_id"])

        cold = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "pp_r2r", "render", str(dataset), "--id", episode_id,
                 "-o", str(tmp / "cold.png"), "--connectivity", str(conn), "-q"],
                check=True, stdout=subprocess.DEVNULL,
            )
            cold.append(time.perf_counter() - t0)
        print(f"val_unseen episode {episode_id}, fresh process (pp-r2r render, PNG, default size): "
              f"median {statistics.median(cold):.3f} s over {args.repeat}")
        for view in VIEWS:
            for suffix in FORMATS:
                warm = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    render_episodes(dataset, episode_id, tmp / f"warm.{suffix}",
                                    connectivity=conn, view=view)
                    warm.append(time.perf_counter() - t0)
                print(f"val_unseen episode {episode_id}, render_episodes in process "
                      f"({suffix.upper()}, --view {view}): median "
                      f"{statistics.median(warm):.3f} s over {args.repeat}")


if __name__ == "__main__":
    main()
