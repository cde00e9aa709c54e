"""The statistics beside the paper's published Tables 1-3 (:data:`pp_r2r.core.paper.PUBLISHED`)."""

from __future__ import annotations

from pp_r2r.core.paper import PUBLISHED
from pp_r2r.stats.definitions import SECTIONS, deletion_setting

__all__ = ["PATH_METRICS", "RADIUS_NOTE", "fixed", "compare_with_paper", "comparison_notes",
           "comparison_rows"]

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


def compare_with_paper(stats: dict) -> list[dict]:
    """Each published cell of Tables 1-3 (:data:`pp_r2r.core.paper.PUBLISHED`) beside the computed one.

    One row per published cell whose split (by name) and table are in ``stats``:
    ``table``, ``split``, ``metric``, ``computed`` (full precision, ``None`` if unknown),
    ``published``, ``decimals`` (of the published value), ``difference`` (``computed -
    published``) and ``match`` (whether the computed value, rounded as the paper rounds, is
    the published one).

    The paper's figures are for one deleted edge per episode and the rejoin ground truth. For a
    ``--deletions K >= 2`` dataset, or another ``--gt-policy``, each row also has
    ``comparable``: for ``K >= 2`` true only for Table 1's R2R cells (the input paths, the same
    whatever ``K``), for another policy false only for the cells that measure the new paths
    (:data:`PATH_METRICS`); the rows not comparable keep ``computed`` and ``published`` but
    have no ``difference`` and no ``match`` (``None``).
    """
    k, _, policy = deletion_setting(stats["config"])
    by_name = {s["name"]: s for s in stats["splits"]}
    rows = []
    for p in PUBLISHED:
        split = by_name.get(p.split)
        section = split.get(SECTIONS[p.table]) if split else None
        if section is None:
            continue
        computed = _lookup(section, p.metric)
        if k > 1:
            comparable = p.table == "1" and p.metric.startswith("r2r.")
        else:  # another ground truth changes the new paths, not which steps are deletable
            comparable = policy == "rejoin" or p.metric not in PATH_METRICS
        known = computed is not None and comparable
        row = {
            "table": p.table,
            "split": p.split,
            "metric": p.metric,
            "computed": computed,
            "published": p.value,
            "decimals": p.decimals,
            "difference": computed - p.value if known else None,
            "match": fixed(computed, p.decimals) == p.text if known else None,
        }
        if k > 1 or policy != "rejoin":
            row["comparable"] = comparable
        rows.append(row)
    return rows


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
