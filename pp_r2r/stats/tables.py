"""The display tables of Tables 1-3, the detours, the scans and the comparison with the paper:
what Markdown and LaTeX draw (:func:`display_tables`), as strings, rounded as the paper rounds.
"""

from __future__ import annotations

from dataclasses import dataclass

from pp_r2r.core.paper import TABLE3_DENOMINATORS
from pp_r2r.stats.compare import agreement, comparison_notes, comparison_rows, fixed, is_found
from pp_r2r.stats.definitions import (
    BINS,
    PARTS,
    SET_BINS,
    SETS_DEFINITION,
    DETOURS_DEFINITION_MULTI,
    FOUND_PARTITION_DEFINITION,
    TABLE3_DEFINITION,
    TABLE3_DEFINITION_MULTI,
    deletion_setting,
    tables_of,
)

__all__ = ["NA", "DisplayTable", "display_tables"]


@dataclass(frozen=True)
class DisplayTable:
    """A table of display strings: what Markdown and LaTeX render."""

    key: str
    title: str
    header: tuple[str, ...]
    align: str
    """One ``l`` or ``r`` per column."""
    rows: tuple[tuple[str, ...], ...]
    notes: tuple[str, ...] = ()


NA = "n/a"

_LABELS = {
    "r2r.trajectories": "R2R paths",
    "r2r.steps.mean": "R2R steps",
    "r2r.distance.mean": "R2R distance (m)",
    "pp_r2r.trajectories": "PP-R2R paths",
    "pp_r2r.steps.mean": "PP-R2R steps",
    "pp_r2r.distance.mean": "PP-R2R distance (m)",
    "deletable_steps.min": "deletable steps, min",
    "deletable_steps.max": "deletable steps, max",
    "deletable_steps.mean": "deletable steps, mean",
    "bins.1-2.pct": "1-2 deletable (%)",
    "bins.3-4.pct": "3-4 deletable (%)",
    "bins.5+.pct": "5+ deletable (%)",
    "beginning.pct": "beginning (%)",
    "middle.pct": "middle (%)",
    "end.pct": "end (%)",
}

_SUMMARY_NOTE = "Each mean is shown as mean (min / median / max)."


def _count(n: int | None) -> str:
    return NA if n is None else f"{n:,}"


def _num(x, d: int) -> str:
    if x is None:
        return NA
    return str(x) if isinstance(x, int) else fixed(x, d)


def _stat(s: dict | None, d: int) -> str:
    if s is None or not s["count"]:
        return NA
    spread = " / ".join(_num(s[k], d) for k in ("min", "median", "max"))
    return f"{fixed(s['mean'], d)} ({spread})"


def _pct(s: dict) -> str:
    return NA if s["pct"] is None else fixed(s["pct"], 2)


def _signed(x: float, d: int) -> str:
    """``x`` to ``d`` decimals with its sign, zero without one.

    >>> _signed(-0.9999999999999982, 1), _signed(4.31, 2), _signed(-1e-15, 1)
    ('-1.0', '+4.31', '0.0')
    """
    text = f"{x:+.{d}f}"
    return fixed(0, d) if float(text) == 0 else text


def _setting(stats: dict) -> str:
    """What a title adds for a ``--deletions K >= 2`` dataset, or for another ground truth than
    the paper's (nothing for the paper's setting, ``K = 1`` and ``rejoin``).

    >>> _setting({"config": {"radius": "none"}})
    ''
    >>> _setting({"config": {"deletions": 2, "consecutive": True, "gt_policy": "replan"}})
    ' (K = 2 consecutive deletions per episode, ground truth replan)'
    >>> _setting({"config": {"radius": "none", "gt_policy": "local-detour"}})
    ' (ground truth local-detour)'
    """
    k, consecutive, policy = deletion_setting(stats["config"])
    if k == 1:
        return "" if policy == "rejoin" else f" (ground truth {policy})"
    kind = " consecutive" if consecutive else ""
    return f" (K = {k}{kind} deletions per episode, ground truth {policy})"


def _names(stats: dict) -> tuple[str, str]:
    """``(the input's name, the perturbed one's)`` in Table 1's words: NDH for an NDH build.

    >>> _names({"config": {"radius": "none"}}), _names({"config": {"format": "ndh"}})
    (('R2R', 'PP-R2R'), ('NDH', 'PP-NDH'))
    """
    return ("NDH", "PP-NDH") if stats["config"].get("format") == "ndh" else ("R2R", "PP-R2R")


def _k(stats: dict) -> int:
    return deletion_setting(stats["config"])[0]


def _table1(stats: dict) -> list[DisplayTable]:
    rows = []
    for s in stats["splits"]:
        r, p = s["table1"]["r2r"], s["table1"]["pp_r2r"]
        rows.append((s["name"], _count(r["trajectories"]), _stat(r["steps"], 1),
                     _stat(r["distance"], 1), _count(p["trajectories"]), _count(p["episodes"]),
                     _stat(p["steps"], 1), _stat(p["distance"], 1)))
    k = _k(stats)
    if k == 1:
        paths, each = "with a deletable step", ""
    else:
        paths = f"with a qualifying set of K = {k} deletable steps"
        each = f", each with its {k} deleted edges (the paper's PP-R2R deletes one)"
    r2r, pp = _names(stats)
    field = stats["config"].get("path_field")
    what = f"every input entry's {field} (the path cut)" if r2r == "NDH" else "every input path"
    note = (f"{_SUMMARY_NOTE} Steps count viewpoints. {r2r}: {what}; {pp} paths: "
            f"those {paths}; {pp} steps and distance: over every perturbed episode{each}.")
    return [DisplayTable(
        "1", f"Table 1. {r2r} and {pp}: trajectories, steps and distance" + _setting(stats),
        ("split", f"{r2r} paths", f"{r2r} steps", f"{r2r} distance (m)", f"{pp} paths",
         f"{pp} episodes", f"{pp} steps", f"{pp} distance (m)"),
        "lrrrrrrr", tuple(rows), (note,),
    )]


def _sets_table(stats: dict, setting: str) -> DisplayTable:
    rows = []
    for s in stats["splits"]:
        t = s["table2"]["sets"]
        rows.append((s["name"], _count(s["table2"]["paths"]), _stat(t["per_path"], 2),
                     *(_pct(t["bins"][b]) for b in SET_BINS), _count(t["candidates"]),
                     _pct(t["rejected"]), _count(t["paths_without_set"])))
    return DisplayTable(
        "2-sets", "Table 2b. Qualifying deletion sets per perturbable path" + setting,
        ("split", "perturbable paths", "qualifying sets", *(f"{b} (%)" for b in SET_BINS),
         "candidate sets", "rejected (%)", "paths without a set"),
        "lrrrrrrrrrr", tuple(rows),
        (_SUMMARY_NOTE + " " + SETS_DEFINITION + " Shares of perturbable paths by their "
         "number of qualifying sets; rejected: candidate sets the joint rule rejected; "
         "paths without a set: paths with deletable steps but no qualifying set.",),
    )


def _table2(stats: dict) -> list[DisplayTable]:
    """Table 2, and for ``K >= 2`` Table 2b (the qualifying sets). With one deletion the title
    names no ground truth: which steps are deletable does not depend on it."""
    rows = []
    for s in stats["splits"]:
        t = s["table2"]
        rows.append((s["name"], _count(t["paths"]), _stat(t["deletable_steps"], 2),
                     *(_pct(t["bins"][b]) for b in BINS)))
    note = (_SUMMARY_NOTE + " Shares of perturbable paths with 1-2, 3-4 and 5 or more deletable "
            "steps (the paper's 1-2 / 2-4 / 4-6).")
    k = _k(stats)
    setting = _setting(stats) if k > 1 else ""
    if k > 1:
        note += (f" Deletable steps are Algorithm 1's, each on its own; a perturbable path has a "
                 f"qualifying set of K = {k} of them, so at least {k}.")
    out = [DisplayTable(
        "2", "Table 2. Deletable steps per perturbable path" + setting,
        ("split", "perturbable paths", "deletable steps", "1-2 (%)", "3-4 (%)", "5+ (%)"),
        "lrrrrr", tuple(rows), (note,),
    )]
    return out + ([_sets_table(stats, setting)] if k > 1 else [])


def _table3(stats: dict) -> list[DisplayTable]:
    """Table 3; for ``K >= 2`` with the deleted steps by third (and the setting in the title:
    with one deletion, which steps are deletable does not depend on the ground truth)."""
    multi = _k(stats) > 1
    rows = []
    for s in stats["splits"]:
        t = s["table3"]
        row = (s["name"], _count(t["paths"]), *(_pct(t[p]) for p in PARTS))
        if multi:
            d = t["deleted_steps"]
            row += (_count(d["count"]), *(_pct(d[p]) for p in PARTS))
        rows.append(row)
    header = ("split", "perturbable paths", "beginning (%)", "middle (%)", "end (%)")
    if not multi:
        return [DisplayTable(
            "3", "Table 3. Perturbable paths with a deletable step in each third", header,
            "lrrrr", tuple(rows), (TABLE3_DEFINITION,),
        )]
    return [DisplayTable(
        "3", "Table 3. Perturbable paths with a deleted step in each third" + _setting(stats),
        header + ("deleted steps", "beginning (% of steps)", "middle (% of steps)",
                  "end (% of steps)"),
        "lrrrrrrrr", tuple(rows), (TABLE3_DEFINITION_MULTI,),
    )]


def _detours(stats: dict) -> list[DisplayTable]:
    multi = _k(stats) > 1
    rows = []
    for s in stats["splits"]:
        t = s["detours"]
        extra = ((_count(t["detours"]), _stat(t["detours_per_episode"], 2),
                  _stat(t["detour_length"], 1)) if multi else ())
        rows.append((s["name"], _count(t["episodes"]), *extra, _stat(t["extra_steps"], 1),
                     _stat(t["extra_metres"], 1), _stat(t["rejoin_offset"], 1),
                     _pct(t["rejoin_at_next"]), _pct(t["rejoin_at_goal"]),
                     _pct(t["backtracking"])))
    notes = (_SUMMARY_NOTE + " Extra steps and metres: the perturbation-aware path over the "
             "original. Rejoin offset: rejoin index minus the deleted step (1: the detour rejoins "
             "at the far end of the deleted edge); rejoin next and goal: shares of "
             f"{'detours' if multi else 'episodes'} rejoining there. Backtracking: the detour "
             "passes through a viewpoint the path had already left.",)
    header: tuple[str, ...] = ("split", "episodes")
    if multi:
        notes += (DETOURS_DEFINITION_MULTI,)
        header += ("detours", "detours per episode", "detour length (m)")
    header += ("extra steps", "extra metres", "rejoin offset", "rejoin next (%)",
               "rejoin goal (%)", "backtracking (%)")
    return [DisplayTable(
        "detours", "Detours of the perturbed episodes" + _setting(stats), header,
        "l" + "r" * (len(header) - 1), tuple(rows), notes,
    )]


def _scans(stats: dict) -> list[DisplayTable]:
    rows = tuple(
        (r["scan"], " ".join(r["splits"]), _count(r["num_input_paths"]),
         _count(r["num_perturbable_paths"]), _count(r["num_episodes"]),
         "none" if r["radius"] is None else fixed(r["radius"], 3))
        for r in stats["scans"]
    )
    setting = stats["config"]["radius"]
    note = f"Radius setting: {setting}."
    if stats["radius"] is not None:
        note += f" r over the scans (m): {_stat(stats['radius'], 3)}."
    return [DisplayTable(
        "scans", "Scans" + _setting(stats),
        ("scan", "splits", "input paths", "perturbable paths", "episodes", "r (m)"),
        "llrrrr", rows, (note,),
    )]


def _cells(c: dict) -> tuple[str, str, str, str]:
    """A comparison row as ``(computed, paper, difference, equal)``, rounded as the paper."""
    d = c["decimals"]
    computed = c["computed"]
    shown = diff = equal = NA
    if computed is not None:
        shown = f"{computed:,}" if isinstance(computed, int) else fixed(computed, d)
        equal = "not comparable"
        if c.get("comparable", True):
            diff = _signed(float(fixed(computed, d)) - c["published"], d)
            equal = "yes" if c["match"] else "no"
    published = f"{c['published']:,}" if d == 0 else fixed(c["published"], d)
    return shown, published, diff, equal


_COMPARED = "Computed values rounded as the paper rounds; difference = computed - paper."


def _comparison(stats: dict, rows: list[dict], table: str,
                once: tuple[str, ...] = ()) -> DisplayTable:
    """The published values of ``table`` beside the computed ones; ``once``: the notes of the
    whole comparison (:func:`~pp_r2r.stats.compare.comparison_notes`), on its first table."""
    out = [(c["split"], _LABELS[c["metric"]], *_cells(c))
           for c in rows if c["table"] == table and not is_found(c)]
    notes = (_COMPARED,)
    if table == "2":
        notes += ("The paper gives min / max / mean deletable steps (1 / 6 / 4) once for all "
                  "of PP-R2R; they are compared with each split.",)
    k, _, policy = deletion_setting(stats["config"])
    if k > 1:
        which = ("only its R2R cells (the input paths) are compared" if table == "1"
                 else "none of its cells is comparable")
        notes += (f"The paper's figures are for one deleted edge per episode (K = 1); this "
                  f"dataset deletes K = {k}, so {which}.",)
    elif policy != "rejoin" and table == "1":
        notes += (f"The paper's ground truth is rejoin (Eq. 2-3); this dataset's is {policy}, "
                  "so its PP-R2R steps and distance are not compared.",)
    notes += once
    return DisplayTable(
        f"{table}-paper", f"Table {table} beside the paper" + _setting(stats),
        ("split", "quantity", "computed", "paper", "difference", "equal"),
        "llrrrl", tuple(out), notes,
    )


def _found_comparison(stats: dict, rows: list[dict]) -> DisplayTable:
    """Table 3's published values beside the partition found by search, with the counts and
    the denominators they need."""
    out = [(c["split"], _LABELS[c["metric"].removeprefix("found_partition.")],
            _count(c["count"]), _count(c["denominator"]), *_cells(c))
           for c in rows if is_found(c)]
    notes = (FOUND_PARTITION_DEFINITION,
             "Shares of the denominators the published figures need ("
             + ", ".join(f"{k} {v:,}" for k, v in TABLE3_DENOMINATORS.items())
             + ": train's perturbable paths in Table 1, val_seen's and val_unseen's less one): "
             "no count of Table 1's 335 or 769 paths gives the published val_seen and "
             "val_unseen figures (84.73, 81.44 and 94.90 are not k/335). " + _COMPARED)
    if _k(stats) > 1:
        notes += ("The partition was found for one deleted edge per episode (K = 1); this "
                  f"dataset deletes K = {_k(stats)}, so none of its cells is comparable.",)
    return DisplayTable(
        "3-found-paper",
        "Table 3 beside the paper, by the partition found by search" + _setting(stats),
        ("split", "quantity", "paths", "of", "computed", "paper", "difference", "equal"),
        "llrrrrrl", tuple(out), notes,
    )


def _agreement(stats: dict, rows: list[dict], chosen: list[str]) -> DisplayTable:
    """How many published cells of the tables shown agree: the table that ends a comparison."""
    groups = [(f"Table {t}", [r for r in rows if r["table"] == t and not is_found(r)])
              for t in chosen]
    if "3" in chosen:
        groups.append(("Table 3, partition found by search", [r for r in rows if is_found(r)]))
    out = tuple((name, _count(len(g)), _count(sum(r["match"] is not None for r in g)),
                 _count(sum(r["match"] is True for r in g))) for name, g in groups)
    shown = [r for r in rows if r["table"] in chosen]
    counts = agreement(shown)
    summary = "As pinned, {} of {} cells agree".format(*counts["pinned"])
    if "3" in chosen:
        summary += "; Table 3 by the partition found by search: {} of {} cells agree".format(
            *counts["found"])
    notes = ("Compared: the published cells this dataset's values can be set beside (not those "
             "of another K, nor unknown values); agree: equal at the paper's precision. Why "
             "cells differ, what the pinned Table 3 counts and how the partition was found: "
             "docs/stats.md.", summary + ".")
    return DisplayTable(
        "paper", "Agreement with the paper" + _setting(stats),
        ("comparison", "published cells", "compared", "agree"), "lrrr", out, notes,
    )


_BUILDERS = {"1": _table1, "2": _table2, "3": _table3, "detours": _detours, "scans": _scans}


def display_tables(
    stats: dict, table: str = "all", compare: str | None = None
) -> list[DisplayTable]:
    """The tables :func:`render_markdown` and :func:`render_latex` draw, in order.

    With ``compare="paper"``, each of Tables 1-3 is followed by the published values beside the
    computed ones (:func:`compare_with_paper`), the first of them with the notes of the whole
    comparison, Table 3 also by the partition found by search (``key`` ``3-found-paper``), and
    the tables end with how many cells agree (``key`` ``paper``). A ``--deletions K >= 2`` dataset's Table 2 is
    followed by Table 2b, its qualifying deletion sets (``key`` ``2-sets``).
    """
    rows = comparison_rows(stats, compare)
    once = tuple(comparison_notes(stats)) if rows is not None else ()
    out = []
    for t in tables_of(table):
        out += _BUILDERS[t](stats)
        if rows is not None and t in ("1", "2", "3"):
            out.append(_comparison(stats, rows, t, once))
            once = ()
        if rows is not None and t == "3":
            out.append(_found_comparison(stats, rows))
    paper = [t for t in tables_of(table) if t in ("1", "2", "3")]
    if rows is not None and paper:
        out.append(_agreement(stats, rows, paper))
    return out

