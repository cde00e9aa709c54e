"""Tables from finished runs, shaped like the paper's Table 4 and Table 8 (no torch).

* **Table 4** (the paper's "navigation performance on PP-R2R"): per run, the per-free (R2R) and
  per-based (PP-R2R) validation rows, with NE (m), SR (%) and SPL (%) on val_seen and
  val_unseen; then the success each run loses under perturbation (per-free SR minus per-based
  SR, percentage points), the paper's measure of deviation robustness.
* **Table 8** (the paper's variants table): per run, what it trains with - ML (IL + RL) and CL
  (contrastive) on per-free and on per-based trajectories, and how the perturbed ones come in -
  and its per-based NE / SR / SPL on val_unseen (val_seen where a run has no val_unseen, as the
  demo sample).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import orjson

from pp_r2r.errors import TrainError
from pp_r2r.io.jsonio import dumps_meta

__all__ = ["TABLES", "load_run", "table4", "table8", "render_report"]

TABLES = ("4", "8", "all")
_TRAINING = {
    # variant: (per-free ML, per-free CL, per-based ML, per-based CL, perturbed data)
    "baseline": (True, False, False, False, "-"),
    "non-progressive": (True, False, True, False, "all PP-R2R"),
    "progressive": (True, False, True, False, "Algorithm 2 pool"),
    "proper": (True, True, True, True, "Algorithm 2 pool"),
}


def load_run(run_dir: str | os.PathLike) -> dict:
    """``results.json`` of a finished run, with ``name`` (the directory's name) added."""
    path = Path(run_dir) / "results.json"
    try:
        data = orjson.loads(path.read_bytes())
    except FileNotFoundError as err:
        why = "an unfinished run" if (Path(run_dir) / "config.json").is_file() else "not a run"
        raise TrainError(f"{run_dir}: {why} (no results.json) - pass the --out of a finished "
                         "pp-r2r train") from err
    except (OSError, orjson.JSONDecodeError) as err:
        raise TrainError(f"{path}: cannot read: {err}") from err
    if not isinstance(data, dict) or "eval" not in data or "variant" not in data:
        raise TrainError(f"{path}: not the results of pp-r2r train")
    data["name"] = Path(run_dir).name
    return data


def _metric(run: dict, split: str, setting: str, key: str) -> float | None:
    s = run["eval"].get(split, {}).get(setting)
    return None if s is None else s["metrics"][key]


def _fmt(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _table(head: list[str], rows: list[list[str]], right_from: int) -> str:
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
    """The tables of ``run_dirs`` (Markdown), or their rows as JSON (``fmt="json"``).

    Raises
    ------
    TrainError
        A directory that is not a finished run.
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
    if fmt == "json":
        return dumps_meta({k: [dict(zip(v[0], r)) for r in v[1]] for k, v in parts.items()}
                          ).decode()
    out = []
    if "table4" in parts:
        out.append("Table 4 shape: per-free (R2R) and per-based (PP-R2R) validation\n\n"
                   + _table(*parts["table4"], 3))
        out.append("Success lost under perturbation (per-free SR - per-based SR)\n\n"
                   + _table(*parts["sr_drop"], 1))
    if "table8" in parts:
        head, rows, split = parts["table8"]
        out.append(f"Table 8 shape: variants, per-based {split}\n\n" + _table(head, rows, 7))
    return "\n\n".join(out) + "\n"
