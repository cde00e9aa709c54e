"""Tables from finished runs, shaped like the paper's Tables 4 and 8, and over seeds (no torch);
the one reader of a run's ``results.json`` and of its ``log.jsonl`` (:func:`read_results`,
:func:`read_log`), which ``train --resume`` and ``train-report --plot`` use too.

* **Table 4** (the paper's "navigation performance on PP-R2R"): per run, the per-free (R2R) and
  per-based (PP-R2R) validation rows, with NE (m), SR (%) and SPL (%) on val_seen and
  val_unseen; then the success each run loses under perturbation (per-free SR minus per-based
  SR, percentage points), the paper's measure of deviation robustness.
* **Table 8** (the paper's variants table): per run, what it trains with - ML (IL + RL) and CL
  (contrastive) on per-free and on per-based trajectories, and how the perturbed ones come in -
  and its per-based NE / SR / SPL on val_unseen (val_seen where a run has no val_unseen, as the
  demo sample).
* **Seeds** (:mod:`pp_r2r.train.aggregate`): per configuration, its knobs; each cell's mean and
  standard deviation over the seeds; each seed's values; and each variant minus the baseline
  of the same seed and starting checkpoint, with the 95% t interval of the mean difference.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import orjson

from pp_r2r.errors import InputError, TrainError
from pp_r2r.io.files import LIMITS, read_user_bytes
from pp_r2r.io.jsonio import dumps_meta

__all__ = ["TABLES", "load_run", "log_records", "read_log", "read_results", "table4", "table8",
           "render_report"]

TABLES = ("4", "8", "seeds", "all")
_TRAINING = {
    # variant: (per-free ML, per-free CL, per-based ML, per-based CL, perturbed data)
    "baseline": (True, False, False, False, "-"),
    "non-progressive": (True, False, True, False, "all PP-R2R"),
    "progressive": (True, False, True, False, "Algorithm 2 pool"),
    "proper": (True, True, True, True, "Algorithm 2 pool"),
}


def read_results(run_dir: str | os.PathLike) -> dict:
    """``results.json`` of a finished run: a regular file within its bound, the results of
    ``pp-r2r train`` (a pipe or a device is refused unread)."""
    path = Path(run_dir) / "results.json"
    if not os.path.lexists(path):
        why = "an unfinished run" if (Path(run_dir) / "config.json").is_file() else "not a run"
        raise TrainError(f"{run_dir}: {why} (no results.json) - pass the --out of a finished "
                         "pp-r2r train")
    try:
        data = orjson.loads(read_user_bytes(path, "results file", LIMITS["config"]))
    except InputError as err:
        raise TrainError(str(err)) from err
    except orjson.JSONDecodeError as err:
        raise TrainError(f"{path}: cannot read: {err}") from err
    if not isinstance(data, dict) or "eval" not in data or "variant" not in data:
        raise TrainError(f"{path}: not the results of pp-r2r train")
    return data


def load_run(run_dir: str | os.PathLike) -> dict:
    """:func:`read_results` of a run, with ``name`` (the directory's name) added."""
    return {**read_results(run_dir), "name": Path(run_dir).name}


def read_log(run_dir: str | os.PathLike) -> list[bytes]:
    """The lines of a run's ``log.jsonl``, one JSON record each with its newline (a run stopped
    while writing may end in a partial line); a regular file within its bound only."""
    try:
        data = read_user_bytes(Path(run_dir) / "log.jsonl", "run log", LIMITS["log"])
    except InputError as err:
        raise TrainError(str(err)) from err
    return data.splitlines(keepends=True)


def log_records(run_dir: str | os.PathLike, lines: Sequence[bytes]) -> list[dict]:
    """The records of ``lines`` of a run's log (:func:`read_log`); a line that is not JSON is a
    :class:`TrainError` naming the log."""
    try:
        return [orjson.loads(ln) for ln in lines]
    except orjson.JSONDecodeError as err:
        raise TrainError(f"{Path(run_dir) / 'log.jsonl'}: cannot read the run's log: {err}"
                         ) from err


def _metric(run: dict, split: str, setting: str, key: str) -> float | None:
    s = run["eval"].get(split, {}).get(setting)
    return None if s is None else s["metrics"][key]


def _fmt(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def markdown_table(head: list[str], rows: list[list[str]], right_from: int) -> str:
    """A Markdown table, the columns from ``right_from`` on right-aligned."""
    align = ["---"] * right_from + ["---:"] * (len(head) - right_from)
    return "\n".join("| " + " | ".join(r) + " |" for r in (head, align, *rows))


def table4(runs: Sequence[dict]) -> tuple[list[str], list[list[str]]]:
    head = ["Method", "PROPER", "Validation", "Val Seen NE (m)", "Val Seen SR (%)",
            "Val Seen SPL (%)", "Val Unseen NE (m)", "Val Unseen SR (%)", "Val Unseen SPL (%)"]
    rows = []
    for run in runs:
        for setting, label in (("per-free", "Per-free"), ("per-based", "Per-based")):
            row = [f"{run['name']} ({run['variant']})",
                   "✓" if run["variant"] == "proper" else "✗", label]
            for split in ("val_seen", "val_unseen"):
                row += [_fmt(_metric(run, split, setting, k)) for k in ("NE", "SR", "SPL")]
            rows.append(row)
    return head, rows


def _drops(runs: Sequence[dict]) -> tuple[list[str], list[list[str]]]:
    head = ["Method", "Val Seen SR drop (pp)", "Val Unseen SR drop (pp)"]
    rows = []
    for run in runs:
        row = [f"{run['name']} ({run['variant']})"]
        for split in ("val_seen", "val_unseen"):
            a, b = (_metric(run, split, s, "SR") for s in ("per-free", "per-based"))
            row.append("-" if a is None or b is None else f"{a - b:.2f}")
        rows.append(row)
    return head, rows


def table8(runs: Sequence[dict]) -> tuple[list[str], list[list[str]], str]:
    split = "val_unseen" if all("val_unseen" in r["eval"] for r in runs) else "val_seen"
    head = ["Method", "Variant", "Per-free ML", "Per-free CL", "Per-based ML", "Per-based CL",
            "Perturbed data", f"{split} per-based NE (m)", "SR (%)", "SPL (%)"]
    rows = []
    for run in runs:
        flags = _TRAINING[run["variant"]]
        row = [run["name"], run["variant"], *("✓" if f else "" for f in flags[:4]), flags[4]]
        row += [_fmt(_metric(run, split, "per-based", k)) for k in ("NE", "SR", "SPL")]
        rows.append(row)
    return head, rows, split


def render_report(run_dirs: Sequence[str | os.PathLike], table: str = "all",
                  fmt: str = "markdown") -> str:
    """The tables of ``run_dirs`` (Markdown), or their rows as JSON (``fmt="json"``; the seeds
    tables as numbers, see :func:`seeds_json`).

    Raises
    ------
    TrainError
        A directory that is not a finished run, or two runs of one configuration and seed.
    """
    if table not in TABLES:
        raise ValueError(f"table must be one of {TABLES}, not {table!r}")
    runs = [load_run(d) for d in run_dirs]
    parts: dict = {}
    if table in ("4", "all"):
        parts["table4"] = table4(runs)
        parts["sr_drop"] = _drops(runs)
    if table in ("8", "all"):
        parts["table8"] = table8(runs)
    groups = _groups(runs) if table in ("seeds", "all") else None
    if fmt == "json":
        data = {k: [dict(zip(v[0], r)) for r in v[1]] for k, v in parts.items()}
        if groups is not None:
            data["seeds"] = seeds_json(groups)
        return dumps_meta(data).decode()
    out = [] if groups is None else [seeds_markdown(groups)]
    if "table4" in parts:
        out.append("Table 4 shape: per-free (R2R) and per-based (PP-R2R) validation\n\n"
                   + markdown_table(*parts["table4"], 3))
        out.append("Success lost under perturbation (per-free SR - per-based SR)\n\n"
                   + markdown_table(*parts["sr_drop"], 1))
    if "table8" in parts:
        head, rows, split = parts["table8"]
        out.append(f"Table 8 shape: variants, per-based {split}\n\n"
                   + markdown_table(head, rows, 7))
    return "\n\n".join(out) + "\n"


# --- over seeds ----------------------------------------------------------------------------

_CELL_HEAD = [f"{sp} {m}{u}" for sp in ("Val Seen", "Val Unseen")
              for m, u in (("NE", " (m)"), ("SR", " (%)"), ("SPL", " (%)"))]
_HOW = ("sd: the sample standard deviation over the seeds. Paired: the variant minus the "
        "baseline of the same seed and starting checkpoint, the mean over the seeds "
        "[95% t interval: mean +- t(0.975, n-1) sd / sqrt(n), t = {t}].")


def _groups(runs: Sequence[dict]) -> list:
    from pp_r2r.train.aggregate import group_runs

    try:
        return group_runs(runs)
    except ValueError as err:
        raise TrainError(str(err)) from err


def _cells(setting: str) -> list[tuple[str, str, str]]:
    from pp_r2r.train.aggregate import CELLS

    return [c for c in CELLS if c[1] == setting]


def _signed(x: float) -> str:
    return f"{x:+.2f}"


def _init_text(run: dict) -> str:
    init = run.get("init")
    if not init:
        return "random"
    name = Path(init["path"]).parent.parent.name or init["path"]
    return f"{name} at iteration {init['iteration']} (sha256 {init['sha256'][:8]})"


def _config_rows(groups) -> list[list[str]]:
    rows = []
    for g in groups:
        c, proper = g.config, g.variant == "proper"
        warm = f"iteration {c.get('contrastive_warmup', 0) + 1}" if proper else "-"
        rows.append([g.label, " / ".join(map(str, g.seeds)), str(c["iters"]),
                     _init_text(g.runs[0]), f"{c['lambda_il']:g}",
                     f"{c['lambda_f']:g}" if proper else "-",
                     f"{c['lambda_p']:g}" if proper else "-",
                     f"{c['tau']:g}" if proper else "-", warm,
                     f"{c['perturb_prob']:g}" if g.variant in ("progressive", "proper") else "-",
                     str(c["pool_batch_size"]) if g.variant != "baseline" else "-"])
    return rows


def _mean_text(values) -> str:
    from pp_r2r.train.aggregate import mean_sd

    vs = [v for v in values if v is not None]
    m, sd = mean_sd(vs)
    return "-" if m is None else f"{m:.2f}" if sd is None else f"{m:.2f} ± {sd:.2f}"


def _seed_text(values) -> str:
    return " / ".join(_fmt(v) for v in values)


def _paired_text(r: dict) -> str:
    if r["mean"] is None:
        return "-"
    if r["ci"] is None:
        return f"{_signed(r['mean'])} (n = {r['n']})"
    lo, hi = r["ci"]
    return f"{_signed(r['mean'])} [{_signed(lo)}, {_signed(hi)}]"


def _pairs(groups) -> list[tuple]:
    from pp_r2r.train.aggregate import baseline_of

    return [(g, b) for g in groups if (b := baseline_of(g, groups)) is not None]


def seeds_markdown(groups) -> str:
    """The configurations, mean +- sd, per-seed values and paired comparisons of ``groups``."""
    from pp_r2r.train.aggregate import comparison, t_quantile

    settings = (("per-free", "Per-free"), ("per-based", "Per-based"))
    conf_head = ["Configuration", "Seeds", "Iterations", "Starts from", "lambda_IL",
                 "lambda_f", "lambda_p", "tau", "L_f, L_p from", "Perturb prob", "Pool batch"]
    mean_rows, seed_rows, pair_rows, diff_rows = [], [], [], []
    for g in groups:
        for setting, label in settings:
            cells = _cells(setting)
            mean_rows.append([g.label, label, str(len(g.runs)),
                              *(_mean_text(g.values(c)) for c in cells)])
            seed_rows.append([g.label, label, " / ".join(map(str, g.seeds)),
                              *(_seed_text(g.values(c)) for c in cells)])
    ns = set()
    for g, b in _pairs(groups):
        for setting, label in settings:
            rs = [comparison(g, b, c) for c in _cells(setting)]
            ns |= {r["n"] for r in rs}
            seeds = rs[0]["seeds"]
            pair_rows.append([f"{g.label} - {b.label}", label, str(len(seeds)),
                              *(_paired_text(r) for r in rs)])
            diff_rows.append([f"{g.label} - {b.label}", label, " / ".join(map(str, seeds)),
                              *(" / ".join(map(_signed, r["diffs"])) or "-" for r in rs)])
    ts = ", ".join(f"{t_quantile(0.975, n - 1):.2f} for {n} seeds" for n in sorted(ns) if n > 1)
    out = ["Configurations\n\n" + markdown_table(conf_head, _config_rows(groups), 2),
           "Mean ± sd over the seeds\n\n"
           + markdown_table(["Configuration", "Validation", "Seeds", *_CELL_HEAD], mean_rows, 2),
           "Per seed\n\n"
           + markdown_table(["Configuration", "Validation", "Seeds", *_CELL_HEAD], seed_rows, 3)]
    if pair_rows:
        head = ["Comparison", "Validation", "Pairs", *_CELL_HEAD]
        out.append("Paired with the baseline: mean difference [95% t interval]\n\n"
                   + markdown_table(head, pair_rows, 2))
        out.append("Paired differences per seed\n\n" + markdown_table(
            ["Comparison", "Validation", "Seeds", *_CELL_HEAD], diff_rows, 3))
    out.append(_HOW.format(t=ts or "-"))
    return "\n\n".join(out)


def seeds_json(groups) -> dict:
    """The numbers of :func:`seeds_markdown`: per configuration its seeds, knobs, each cell's
    per-seed values, mean and sd, and the paired comparison with its baseline."""
    from pp_r2r.train.aggregate import CELLS, baseline_of, comparison, mean_sd

    out = []
    for g in groups:
        cells = {}
        for c in CELLS:
            vals = g.values(c)
            m, sd = mean_sd([v for v in vals if v is not None])
            cells[" ".join(c)] = {"values": vals, "mean": m, "sd": sd}
        base = baseline_of(g, groups)
        out.append({
            "label": g.label, "variant": g.variant, "seeds": g.seeds, "config": g.config,
            "init": g.runs[0].get("init"), "runs": [r.get("name") for r in g.runs],
            "cells": cells, "baseline": None if base is None else base.label,
            "paired": None if base is None else {" ".join(c): comparison(g, base, c)
                                                 for c in CELLS},
        })
    return {"groups": out, "interval": "95% Student t over the paired per-seed differences"}
