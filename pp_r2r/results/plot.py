"""SR and SPL per group as a bar chart (``pp-r2r eval --by ... --plot FILE``).

Drawn with the conventions of :mod:`pp_r2r.render.common`: the Agg canvas, its style and
colours, no metadata (the same summary gives the same bytes), the format by the file's suffix
(PNG, SVG or PDF). Labels are plain text: a ``$`` in a scan or split name is printed as it is,
never read as mathtext.
"""

from __future__ import annotations

import os

from pp_r2r.render.common import BLUE, ORANGE, RC, figure_format, new_figure, require_matplotlib
from pp_r2r.render.common import save

__all__ = ["PLAIN_TEXT", "plot_groups", "write_plot"]

PLAIN_TEXT = {"text.usetex": False, "text.parse_math": False}
"""What keeps every label plain text."""
BY_WORDS = {"cut": "position of the cut", "step": "step of the cut",
            "detour": "extra length of the detour", "deletions": "deleted edges (K)",
            "scan": "scan"}


def plot_groups(summary: dict, fmt: str = "png") -> bytes:
    """The bytes of the chart of ``summary["by"]`` (:func:`pp_r2r.evaluate.evaluate` with
    ``by``) in ``fmt``."""
    mpl = require_matplotlib()
    groups = summary["by"]["groups"]
    labels = [f"{g['group']}\n(n={g['num_episodes']})" for g in groups]
    with mpl.rc_context(RC | PLAIN_TEXT):
        fig = new_figure(max(480, 90 * len(groups) + 160), 420)
        ax = fig.add_subplot()
        xs = range(len(groups))
        width = 0.38
        for k, (metric, colour) in enumerate((("SR", BLUE), ("SPL", ORANGE))):
            ax.bar([x + (k - 0.5) * width for x in xs],
                   [g["metrics"][metric] for g in groups], width, label=metric, color=colour)
        ax.set_xticks(list(xs), labels)
        ax.set_ylim(0, 100)
        ax.set_ylabel("%")
        ax.set_xlabel(BY_WORDS[summary["by"]["by"]])
        ax.set_title(f"{summary['split']} ({summary['setting']}): SR and SPL by "
                     f"{BY_WORDS[summary['by']['by']]}")
        ax.legend()
        return save(fig, fmt)


def write_plot(summary: dict, path: str | os.PathLike) -> None:
    """Draw :func:`plot_groups` to ``path`` (format by suffix), atomically.

    Raises ``ValueError`` for a suffix that is no figure format, and
    :class:`~pp_r2r.errors.MissingDependency` without matplotlib.
    """
    from pp_r2r.io.jsonio import write_atomic

    write_atomic(path, plot_groups(summary, figure_format(path)))
