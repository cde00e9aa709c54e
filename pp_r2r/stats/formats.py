"""The statistics as text: GitHub Markdown, LaTeX booktabs tabulars, tidy CSV and JSON
(:func:`render`)."""

from __future__ import annotations

import csv
import io
from typing import Iterable, Sequence

from pp_r2r.io.jsonio import dumps_meta
from pp_r2r.stats.compare import comparison_notes, comparison_rows, is_found
from pp_r2r.stats.definitions import SECTIONS, select, tables_of
from pp_r2r.stats.tables import DisplayTable, display_tables

__all__ = ["FORMATS", "CSV_COLUMNS", "render_markdown", "render_latex", "render_csv",
           "render_json", "with_comparison", "render"]

FORMATS = ("markdown", "csv", "latex", "json")


def _md_rows(header: Sequence[str], align: str, rows: Sequence[Sequence[str]]) -> list[str]:
    """A pipe table whose columns line up: every cell padded to its column's width, left or
    right as the column is aligned, the rule as wide (at least three dashes).

    >>> print("\\n".join(_md_rows(("split", "n"), "lr", [("train", "4,675"), ("val", "3")])))
    | split |     n |
    | ----- | ----: |
    | train | 4,675 |
    | val   |     3 |
    """
    cells = [[c.replace("|", "\\|") for c in r] for r in (header, *rows)]
    widths = [max(3 if a == "l" else 4, *(len(r[i]) for r in cells))
              for i, a in enumerate(align)]

    def line(row):
        return "| " + " | ".join(c.ljust(w) if a == "l" else c.rjust(w)
                                 for c, w, a in zip(row, widths, align)) + " |"

    rule = ["-" * w if a == "l" else "-" * (w - 1) + ":" for w, a in zip(widths, align)]
    return [line(cells[0]), "| " + " | ".join(rule) + " |", *(line(r) for r in cells[1:])]


def render_markdown(tables: Sequence[DisplayTable]) -> str:
    """GitHub-flavoured Markdown: a heading, a pipe table and its notes per table; the columns
    of each table line up in plain text too."""
    out = []
    for t in tables:
        out += [f"### {t.title}", "", *_md_rows(t.header, t.align, t.rows)]
        for note in t.notes:
            out += ["", note]
        out.append("")
    return "\n".join(out)


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
        "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}"}


def _tex(text: str) -> str:
    r"""Escape LaTeX's special characters.

    >>> print(_tex("val_seen 5% & more"))
    val\_seen 5\% \& more
    """
    return "".join(_TEX.get(ch, ch) for ch in text)


def render_latex(tables: Sequence[DisplayTable]) -> str:
    r"""One booktabs ``tabular`` per table, titles and notes as comments.

    The text is a table body: put it inside a ``table`` environment (or ``\input`` it there) of
    a document that loads ``booktabs``.
    """
    blocks = ["% pp-r2r stats: booktabs tabulars (\\usepackage{booktabs})"]
    for t in tables:
        lines = [f"% {t.title}", *(f"% {n}" for n in t.notes)]
        lines += [r"\begin{tabular}{" + t.align + "}", r"\toprule",
                  " & ".join(_tex(h) for h in t.header) + r" \\", r"\midrule"]
        lines += [" & ".join(_tex(c) for c in row) + r" \\" for row in t.rows]
        lines += [r"\bottomrule", r"\end{tabular}"]
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


CSV_COLUMNS = ("table", "group", "metric", "value", "published", "difference", "match")


def _flatten(value, prefix: str) -> Iterable[tuple[str, object]]:
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _flatten(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(value, list) and all(isinstance(x, dict) and "value" in x for x in value):
        for x in value:
            yield f"{prefix}.{x['value']}", x["count"]
    elif isinstance(value, list):
        yield prefix, " ".join(map(str, value))
    else:
        yield prefix, value


def _csv_value(x) -> str:
    if x is None:
        return ""
    if isinstance(x, bool):
        return "true" if x else "false"
    return repr(x) if isinstance(x, float) else str(x)


def render_csv(stats: dict, table: str = "all", compare: str | None = None) -> str:
    """Tidy CSV, one row per number: ``table, group, metric, value, published, difference, match``.

    ``group`` is the split (Tables 1-3, detours) or the scan (``scans``; ``all`` for the radius
    over scans); ``metric`` the dotted key of the JSON output (histograms as
    ``histogram.VALUE``); values at full precision. ``published``, ``difference`` and ``match``
    are filled for the paper's cells with ``compare="paper"`` (for a ``--deletions K >= 2``
    dataset, ``difference`` and ``match`` stay empty where the cell is not comparable, see
    :func:`compare_with_paper`); a compared value that is not a number of the JSON (Table 3 by
    the partition found by search, ``found_partition.PART.pct``) follows its split's rows.
    """
    chosen = tables_of(table)
    rows = comparison_rows(stats, compare) or []
    paper = {(c["table"], c["split"], c["metric"]): c for c in rows}
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for t in chosen:
        if t == "scans":
            for r in stats["scans"]:
                for metric, value in _flatten({k: v for k, v in r.items() if k != "scan"}, ""):
                    w.writerow(("scans", r["scan"], metric, _csv_value(value), "", "", ""))
            for metric, value in _flatten({"radius": stats["radius"]}, ""):
                w.writerow(("scans", "all", metric, _csv_value(value), "", "", ""))
            continue
        for s in stats["splits"]:
            cells = list(_flatten(s[SECTIONS[t]], ""))
            cells += [(c["metric"], c["computed"]) for c in rows
                      if (c["table"], c["split"]) == (t, s["name"]) and is_found(c)]
            for metric, value in cells:
                c = paper.get((t, s["name"], metric))
                extra = ("", "", "") if c is None else (
                    _csv_value(c["published"]), _csv_value(c["difference"]),
                    _csv_value(c["match"]))
                w.writerow((t, s["name"], metric, _csv_value(value), *extra))
    return buf.getvalue()


def render_json(stats: dict, table: str = "all", compare: str | None = None) -> str:
    """The statistics as indented JSON with sorted keys (``schemas/stats.schema.json``)."""
    return dumps_meta(with_comparison(stats, table, compare)).decode()


def with_comparison(stats: dict, table: str = "all", compare: str | None = None) -> dict:
    """``stats`` with only the sections of ``table`` and, for ``compare="paper"``, the
    comparison rows and its notes (on the first of Tables 1-3 shown)."""
    rows = comparison_rows(stats, compare)
    out = dict(stats)
    if rows is not None:
        out["comparison"] = rows
        first = next((t for t in tables_of(table) if t in ("1", "2", "3")), None)
        if first is not None:
            out["notes"] = [*stats["notes"],
                            *({"table": first, "text": n} for n in comparison_notes(stats))]
    return select(out, table)


def render(
    stats: dict, fmt: str = "markdown", table: str = "all", compare: str | None = None
) -> str:
    """``stats`` as ``markdown``, ``csv``, ``latex`` or ``json`` text (ends with a newline)."""
    if fmt == "markdown":
        return render_markdown(display_tables(stats, table, compare))
    if fmt == "latex":
        return render_latex(display_tables(stats, table, compare))
    if fmt == "csv":
        return render_csv(stats, table, compare)
    if fmt == "json":
        return render_json(stats, table, compare)
    raise ValueError(f"unknown format {fmt!r}: expected one of {', '.join(FORMATS)}")
