"""The Markdown tables ``pp-r2r eval`` prints: one setting (:func:`render_table`), one setting
by group (:func:`render_by`), both settings with the drop (:func:`render_settings`) and two
predictions files compared (:func:`render_comparison`).

Every table is padded to a fixed width per column, the first column left-aligned and the
others right-aligned; TL and NE are in metres, the rates in percent, all with two decimals.
"""

from __future__ import annotations

from typing import Sequence

from pp_r2r.core.ndh_scoring import NDH_METRICS
from pp_r2r.core.scoring import METRICS, PER_FREE, UNITS

__all__ = ["graph_label", "markdown", "render_table", "render_by", "render_settings",
           "render_comparison", "metric_label"]


def metric_label(m: str) -> str:
    """``SR (%)``, ``NE (m)``: a metric with its unit."""
    return f"{m} ({UNITS[m]})"


def markdown(rows: Sequence[Sequence[str]]) -> str:
    """``rows`` (the first one the header) as a padded Markdown table.

    >>> print(markdown([["x", "n"], ["long name", "1"]]))
    | x         |   n |
    | :-------- | --: |
    | long name |   1 |
    """
    widths = [max(3, *(len(r[i]) for r in rows)) for i in range(len(rows[0]))]

    def line(cells) -> str:
        return "| " + " | ".join(c.ljust(w) if i == 0 else c.rjust(w)
                                 for i, (c, w) in enumerate(zip(cells, widths))) + " |"

    align = [":" + "-" * (widths[0] - 1), *("-" * (w - 1) + ":" for w in widths[1:])]
    return "\n".join([line(rows[0]), "| " + " | ".join(align) + " |", *map(line, rows[1:])])


def graph_label(summary: dict) -> str:
    """The graph a summary's instructions were scored on, in words for people: ``episode``
    (per-based, without the deleted edges) or ``full`` (``--graph full``, or a per-free split,
    whose episodes delete nothing), whatever the option was.

    >>> graph_label({"graph": "episode", "setting": "per-free"})
    'full'
    """
    if summary["graph"] == "full" or summary["setting"] == PER_FREE:
        return "full"
    return "episode"


def _transposed(summary: dict, columns: list[tuple]) -> str:
    """One row per quantity, one column per ``(title, paths, instructions, metrics, invalid,
    refused)``; the NDH rows (the whole split's only) where the summary has them."""
    label = graph_label(summary)
    rows = [[summary["split"], *(c[0] for c in columns)],
            ["graph", *(label for _ in columns)],
            ["paths", *(str(c[1]) for c in columns)],
            ["instructions", *(str(c[2]) for c in columns)],
            *([metric_label(m), *(f"{c[3][m]:.2f}" for c in columns)] for m in METRICS),
            *([f"{m} ({'m' if m == 'GP' else '%'})", f"{summary['ndh'][m]:.2f}",
               *("" for _ in columns[1:])] for m in (NDH_METRICS if "ndh" in summary else ())),
            ["invalid moves", *(str(c[4]) for c in columns)],
            ["refused moves", *(str(c[5]) for c in columns)]]
    return markdown(rows)


def _whole(summary: dict) -> tuple:
    return (summary["setting"], summary["num_paths"], summary["num_episodes"],
            summary["metrics"], summary["invalid_moves"]["total"],
            summary["invalid_moves"]["refused"])


def render_table(summary: dict) -> str:
    """The summary as a Markdown table, transposed and padded: one row per quantity (TL, NE in
    metres, rates in percent), one column for the split and one per group of
    ``summary["groups"]`` where there are several deletions (``K >= 2``).

    A row per split would grow with every metric and every group (it wrapped at about 150
    characters); this layout stays narrow and shows every metric.

    >>> s = {"split": "val_seen", "setting": "per-based", "graph": "episode", "num_paths": 1,
    ...      "num_episodes": 3, "metrics": dict.fromkeys(METRICS, 100.0) | {"TL": 9.5, "NE": 0.0},
    ...      "invalid_moves": {"total": 0, "refused": 0}}
    >>> print(render_table(s))
    | val_seen      | per-based |
    | :------------ | --------: |
    | graph         |   episode |
    | paths         |         1 |
    | instructions  |         3 |
    | TL (m)        |      9.50 |
    | NE (m)        |      0.00 |
    | SR (%)        |    100.00 |
    | OSR (%)       |    100.00 |
    | SPL (%)       |    100.00 |
    | SPL_gt (%)    |    100.00 |
    | nDTW (%)      |    100.00 |
    | SDTW (%)      |    100.00 |
    | CLS (%)       |    100.00 |
    | invalid moves |         0 |
    | refused moves |         0 |
    >>> s["groups"] = [{"deletions": 2, "detours": 1, "num_paths": 1, "num_episodes": 3,
    ...                 "invalid_moves": 0, "refused_moves": 0, "metrics": s["metrics"]}]
    >>> for row in render_table(s).splitlines()[:3]:
    ...     print(row)
    | val_seen      | per-based | K 2, 1 detour |
    | :------------ | --------: | ------------: |
    | graph         |   episode |       episode |
    """
    columns = [_whole(summary)]
    for g in summary.get("groups", ()):
        plural = "" if g["detours"] == 1 else "s"
        columns.append((f"K {g['deletions']}, {g['detours']} detour{plural}", g["num_paths"],
                        g["num_episodes"], g["metrics"], g["invalid_moves"], g["refused_moves"]))
    return _transposed(summary, columns)


def render_by(summary: dict) -> str:
    """The summary with ``summary["by"]`` (``pp-r2r eval --by``): one column for the split,
    then one per group, each with its numbers of paths and instructions."""
    columns = [_whole(summary)]
    for g in summary["by"]["groups"]:
        columns.append((g["group"], g["num_paths"], g["num_episodes"], g["metrics"],
                        g["invalid_moves"], g["refused_moves"]))
    return _transposed(summary, columns)


def render_settings(summary: dict) -> str:
    """Both settings (:func:`pp_r2r.results.runs.evaluate_settings`) as the paper's Tables 4-8
    lay them out: one row per setting, per-free, per-based, then the drop (per-free minus
    per-based), one column per metric; with ``--by``, the same three rows for each group.

    >>> m = dict.fromkeys(METRICS, 50.0)
    >>> s = {"split": "val", "num_episodes": 2, "drop": dict.fromkeys(METRICS, 10.0),
    ...      "per-free": {"metrics": dict(m, SR=60.0), "invalid_moves": {"total": 0, "refused": 0}},
    ...      "per-based": {"metrics": m, "invalid_moves": {"total": 1, "refused": 1}}}
    >>> for row in render_settings(s).splitlines():
    ...     print("|".join(row.split("|")[1:6]).rstrip())
     val       | instructions | TL (m) | NE (m) | SR (%)
     :-------- | -----------: | -----: | -----: | -----:
     per-free  |            2 |  50.00 |  50.00 |  60.00
     per-based |            2 |  50.00 |  50.00 |  50.00
     drop      |              |  10.00 |  10.00 |  10.00
    """
    head = [summary["split"], "instructions", *map(metric_label, METRICS), "invalid moves",
            "refused moves"]
    rows = [head, *_setting_rows("", summary["num_episodes"], summary)]
    for g in summary.get("by", {}).get("groups", ()):
        rows += _setting_rows(f"{g['group']}: ", g["num_episodes"], g)
    return markdown(rows)


def _setting_rows(prefix: str, n: int, s: dict) -> list[list[str]]:
    """The per-free, per-based and drop rows of a split or of one ``--by`` group (whose
    ``invalid_moves`` is a count, not the split's dict)."""
    rows = []
    for name in ("per-free", "per-based"):
        inv = s[name]["invalid_moves"]
        total, refused = (inv["total"], inv["refused"]) if isinstance(inv, dict) else (
            inv, s[name]["refused_moves"])
        rows.append([prefix + name, str(n), *(f"{s[name]['metrics'][m]:.2f}" for m in METRICS),
                     str(total), str(refused)])
    rows.append([prefix + "drop", "", *(f"{s['drop'][m]:.2f}" for m in METRICS), "", ""])
    return rows


def render_comparison(summary: dict) -> str:
    """Two predictions files compared (:func:`pp_r2r.results.runs.compare_results`): one row
    per metric with A, B, A - B, its paired bootstrap interval and the share of instructions
    whose values differ, then a line that says how the interval was drawn."""
    c = summary["comparison"]
    level = c["bootstrap"]["level"]
    rows = [[summary["split"], "A", "B", "A - B", f"{level:g} % interval", "differ (%)"]]
    for m in METRICS:
        d = c["metrics"][m]
        lo, hi = d["interval"]
        rows.append([metric_label(m), f"{d['A']:.2f}", f"{d['B']:.2f}", f"{d['difference']:.2f}",
                     f"[{lo:.2f}, {hi:.2f}]", f"{d['differ']:.2f}"])
    b = c["bootstrap"]
    note = (f"A: {summary['results']}; B: {summary['against']}; {summary['num_episodes']} "
            f"instructions, paired bootstrap over instructions: {b['resamples']} resamples, "
            f"seed {b['seed']}, percentile interval.")
    return markdown(rows) + "\n\n" + note
