"""The paper's figure of SPL against the share of perturbed data during training, from run logs.

The paper's figure ("SPL (%) with respect to the perturbed data proportion", Section 4)
samples the validation SPL and the perturbed data proportion every 2,000 iterations. Here each
point is one periodic validation of a run (``pp-r2r train --eval-every N``, on ``--eval-paths``
paths per split; see :mod:`pp_r2r.train.evaluation`): its SPL, and the share of perturbed items
in the training data at that iteration, ``|pool| / (|pool| + R2R train instructions)`` (0 for
``baseline``, constant for ``non-progressive``, growing with Algorithm 2's pool for
``progressive`` and ``proper``). A run without periodic validation gives one point, its final
evaluation. Panels: val_seen and val_unseen (columns, those the runs have), per-free and
per-based SPL (rows); one colour per configuration (:mod:`pp_r2r.train.aggregate`), each seed
a thin line, the mean over the seeds at each validation a thick one.

Drawn as every figure of the package is (:mod:`pp_r2r.io.figures`): PNG, SVG or PDF by the
file's suffix, and the same runs give the same bytes (fixed SVG ids, no dates, text kept as
text).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

from pp_r2r.errors import TrainError
from pp_r2r.io.figures import (BLACK, BLUE, GREEN, ORANGE, PURPLE, RC, SKY, VERMILLION,
                               figure_format, new_figure, require_matplotlib, save)
from pp_r2r.io.jsonio import write_atomic

__all__ = ["points", "plot_share"]

_SPLITS = (("val_seen", "Val Seen"), ("val_unseen", "Val Unseen"))
_SETTINGS = (("per-free", "per-free SPL (%)"), ("per-based", "per-based SPL (%)"))
_COLOURS = (BLACK, ORANGE, BLUE, VERMILLION, GREEN, PURPLE, SKY)
_RC = {**RC, "font.size": 8, "axes.titlesize": "large", "figure.titlesize": "large"}
"""The package's style with this figure's smaller text (its four panels are 400 x 300 pixels
each), as in the figure of docs/results/training-cpu/."""


def _log(run_dir: Path) -> list[dict]:
    from pp_r2r.train.report import log_records, read_log

    return log_records(run_dir, [ln for ln in read_log(run_dir) if ln.strip()])


def points(run: dict, log: Sequence[dict]) -> list[dict]:
    """``{iter, share, split: {setting: SPL}}`` per periodic validation of a run (its final
    evaluation if it has none).

    >>> run = {"iters": 4, "train": {"r2r_items": 30, "pool": 10, "share": 0.25},
    ...        "eval": {"val_seen": {"per-free": {"metrics": {"SPL": 40.0}}}}}
    >>> log = [{"iter": 2, "pool": 10, "val": {"val_seen": {"per-free": {"SPL": 30.0}}}}]
    >>> points(run, log)
    [{'iter': 2, 'share': 25.0, 'val_seen': {'per-free': 30.0}}]
    >>> points(run, [])
    [{'iter': 4, 'share': 25.0, 'val_seen': {'per-free': 40.0}}]
    """
    n = run["train"]["r2r_items"]
    out = []
    for rec in log:
        if "val" in rec:
            out.append({"iter": rec["iter"], "share": 100.0 * rec["pool"] / (rec["pool"] + n),
                        **{sp: {st: m["SPL"] for st, m in v.items()}
                           for sp, v in rec["val"].items()}})
    if not out:
        out.append({"iter": run["iters"], "share": 100.0 * run["train"]["share"],
                    **{sp: {st: s["metrics"]["SPL"] for st, s in v.items()}
                       for sp, v in run["eval"].items()}})
    return out


def _mean_curve(curves: list[list[dict]], split: str, setting: str):
    """Mean share and SPL over the seeds at each validation iteration all seeds have."""
    by_iter: dict[int, list[tuple[float, float]]] = {}
    for curve in curves:
        for p in curve:
            v = p.get(split, {}).get(setting)
            if v is not None:
                by_iter.setdefault(p["iter"], []).append((p["share"], v))
    xs, ys = [], []
    for it in sorted(by_iter):
        pts = by_iter[it]
        if len(pts) == len(curves):
            xs.append(sum(x for x, _ in pts) / len(pts))
            ys.append(sum(y for _, y in pts) / len(pts))
    return xs, ys


def _draw(fig, groups, curves) -> None:
    splits = [(sp, title) for sp, title in _SPLITS
              if any(sp in p for cs in curves.values() for c in cs for p in c)]
    axes = fig.subplots(len(_SETTINGS), len(splits), sharex=True, squeeze=False)
    for r, (setting, ylabel) in enumerate(_SETTINGS):
        for c, (split, title) in enumerate(splits):
            ax = axes[r][c]
            for k, g in enumerate(groups):
                colour = _COLOURS[k % len(_COLOURS)]
                for curve in curves[g.label]:
                    pts = [(p["share"], p[split][setting]) for p in curve
                           if p.get(split, {}).get(setting) is not None]
                    ax.plot([x for x, _ in pts], [y for _, y in pts], color=colour, lw=0.6,
                            alpha=0.45, marker=".", ms=3)
                xs, ys = _mean_curve(curves[g.label], split, setting)
                ax.plot(xs, ys, color=colour, lw=1.8, marker="o", ms=3.5,
                        label=f"{g.label} ({len(g.runs)} seeds)")
            ax.grid(True, lw=0.3, alpha=0.5)
            if r == 0:
                ax.set_title(title)
            if r == len(_SETTINGS) - 1:
                ax.set_xlabel("perturbed share of the training data (%)")
            if c == 0:
                ax.set_ylabel(ylabel)
    axes[0][0].legend(loc="best", frameon=False)


def plot_share(run_dirs: Sequence[str | os.PathLike], out: str | os.PathLike) -> Path:
    """Draw the figure of ``run_dirs`` to ``out`` (``.png``, ``.svg`` or ``.pdf``), atomically.

    Raises
    ------
    TrainError
        An unknown suffix, or a directory that is not a finished run.
    MissingDependency
        matplotlib is not installed.
    """
    from pp_r2r.train.aggregate import group_runs
    from pp_r2r.train.report import load_run

    out = Path(out)
    try:
        fmt = figure_format(out)
    except ValueError as err:
        raise TrainError(str(err)) from None
    matplotlib = require_matplotlib()
    runs = [load_run(d) for d in run_dirs]
    logs = {id(r): _log(Path(d)) for r, d in zip(runs, run_dirs)}
    try:
        groups = group_runs(runs)
    except ValueError as err:
        raise TrainError(str(err)) from err
    curves = {g.label: [points(r, logs[id(r)]) for r in g.runs] for g in groups}
    with matplotlib.rc_context(_RC):
        fig = new_figure(800, 600)
        _draw(fig, groups, curves)
        fig.suptitle("SPL against the share of perturbed data during training")
        data = save(fig, fmt)
    write_atomic(out, data)
    return out
