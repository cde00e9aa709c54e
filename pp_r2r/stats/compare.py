"""The statistics beside the paper's published Tables 1-3 (:data:`pp_r2r.core.paper.PUBLISHED`)."""

from __future__ import annotations

from pp_r2r.core.paper import PUBLISHED, TABLE3_DENOMINATORS, Published
from pp_r2r.stats.definitions import SECTIONS, deletion_setting

__all__ = ["PATH_METRICS", "RADIUS_NOTE", "fixed", "compare_with_paper", "is_found", "agreement",
           "comparison_notes", "comparison_rows"]

PATH_METRICS = ("pp_r2r.steps.mean", "pp_r2r.distance.mean")
"""Published cells that measure the new paths (and so depend on the ground-truth policy)."""


RADIUS_NOTE = (
    "The published counts are those of a build with --radius none, which reproduces Tables 1 "
    "and 2; this dataset was built with --radius {radius}, so its perturbable paths, episodes "
    "and Tables 2 and 3 are not the paper's (build with --radius none to compare them)."
)
"""Said beside the paper's figures for a dataset built with another radius than ``none``."""


def fixed(x: float, d: int) -> str:
    """``x`` to ``d`` decimals, without the sign of a negative zero.

    >>> fixed(-0.004, 2), fixed(2.345, 1)
    ('0.00', '2.3')
    """
    text = f"{x:.{d}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def _lookup(section: dict, metric: str):
    value = section
    for key in metric.split("."):
        if value is None:
            return None
        value = value[key]
    return value


def _row(p: Published, metric: str, computed, comparable: bool, flagged: bool) -> dict:
    known = computed is not None and comparable
    row = {
        "table": p.table,
        "split": p.split,
        "metric": metric,
        "computed": computed,
        "published": p.value,
        "decimals": p.decimals,
        "difference": computed - p.value if known else None,
        "match": fixed(computed, p.decimals) == p.text if known else None,
    }
    if flagged:
        row["comparable"] = comparable
    return row


def _found_rows(by_name: dict, k: int, flagged: bool) -> list[dict]:
    """Table 3's published cells beside the partition found by search (``found_partition``):
    its counts over :data:`~pp_r2r.core.paper.TABLE3_DENOMINATORS`."""
    rows = []
    for p in PUBLISHED:
        split = by_name.get(p.split)
        found = (split.get("table3") or {}).get("found_partition") if split else None
        if p.table != "3" or found is None or p.split not in TABLE3_DENOMINATORS:
            continue
        part, denominator = p.metric.split(".")[0], TABLE3_DENOMINATORS[p.split]
        row = _row(p, f"found_partition.{part}.pct", 100 * found[part] / denominator, k == 1,
                   flagged)
        rows.append({**row, "count": found[part], "denominator": denominator})
    return rows


def compare_with_paper(stats: dict) -> list[dict]:
    """Each published cell of Tables 1-3 (:data:`pp_r2r.core.paper.PUBLISHED`) beside the computed one.

    One row per published cell whose split (by name) and table are in ``stats``:
    ``table``, ``split``, ``metric``, ``computed`` (full precision, ``None`` if unknown),
    ``published``, ``decimals`` (of the published value), ``difference`` (``computed -
    published``) and ``match`` (whether the computed value, rounded as the paper rounds, is
    the published one). Then Table 3's cells again, beside the partition found by search
    (metric ``found_partition.PART.pct``, with its ``count`` and the ``denominator`` the
    published figure needs, :data:`~pp_r2r.core.paper.TABLE3_DENOMINATORS`).

    The paper's figures are for one deleted edge per episode and the rejoin ground truth. For a
    ``--deletions K >= 2`` dataset, or another ``--gt-policy``, each row also has
    ``comparable``: for ``K >= 2`` true only for Table 1's R2R cells (the input paths, the same
    whatever ``K``), for another policy false only for the cells that measure the new paths
    (:data:`PATH_METRICS`); the rows not comparable keep ``computed`` and ``published`` but
    have no ``difference`` and no ``match`` (``None``).
    """
    k, _, policy = deletion_setting(stats["config"])
    flagged = k > 1 or policy != "rejoin"
    by_name = {s["name"]: s for s in stats["splits"]}
    rows = []
    for p in PUBLISHED:
        split = by_name.get(p.split)
        section = split.get(SECTIONS[p.table]) if split else None
        if section is None:
            continue
        if k > 1:
            comparable = p.table == "1" and p.metric.startswith("r2r.")
        else:  # another ground truth changes the new paths, not which steps are deletable
            comparable = policy == "rejoin" or p.metric not in PATH_METRICS
        rows.append(_row(p, p.metric, _lookup(section, p.metric), comparable, flagged))
    return rows + _found_rows(by_name, k, flagged)


def is_found(row: dict) -> bool:
    """Whether a comparison row is one of the partition found by search."""
    return row["metric"].startswith("found_partition.")


def agreement(rows: list[dict]) -> dict:
    """How many comparable cells agree: ``{"pinned": (agree, cells), "found": (agree, cells)}``,
    the pinned definitions of Tables 1-3 and Table 3 by the partition found by search.

    >>> agreement([{"metric": "r2r.trajectories", "match": True},
    ...            {"metric": "end.pct", "match": False},
    ...            {"metric": "found_partition.end.pct", "match": None}])
    {'pinned': (1, 2), 'found': (0, 0)}
    """
    out = {}
    for key, want in (("pinned", False), ("found", True)):
        known = [r for r in rows if is_found(r) == want and r["match"] is not None]
        out[key] = (sum(r["match"] for r in known), len(known))
    return out


def comparison_notes(stats: dict) -> list[str]:
    """What the comparison with the paper says once, whatever tables it shows: for a dataset
    built with another radius than ``none``, that the published counts are those of ``none``.

    >>> comparison_notes({"config": {"radius": "none"}})
    []
    >>> comparison_notes({"config": {"radius": 1.5}})[0].split("; ")[1][:42]
    'this dataset was built with --radius 1.5, '
    """
    radius = stats["config"]["radius"]
    return [] if radius == "none" else [RADIUS_NOTE.format(radius=radius)]


def comparison_rows(stats: dict, compare: str | None) -> list[dict] | None:
    """The rows of :func:`compare_with_paper` for ``compare="paper"`` (those ``stats`` holds
    already, if any), ``None`` for no comparison."""
    if compare is None:
        return None
    if compare != "paper":
        raise ValueError(f"unknown comparison {compare!r}: expected 'paper'")
    return stats.get("comparison") or compare_with_paper(stats)
