"""The episode figure: one panel per entry, each a top-down view of the scan, and a legend.

Element ids
-----------
In an SVG the elements carry ids that a program can find: ``original-path``, ``detour``,
``deleted-edge``, ``deleted-edge-marker``, ``start``, ``goal``, ``rejoin-node``,
``navigation-graph``, ``viewpoints``, ``other-floors-graph`` and ``other-floors-viewpoints``
(only when other floors exist), ``scale-bar`` and ``legend``; with several panels each id gets
the panel's number, ``deleted-edge-1``, ``deleted-edge-2``, ... For an entry with several
deleted edges the marks of each edge and each detour are numbered from 0 in path order instead
of ``deleted-edge``, ``deleted-edge-marker``, ``detour`` and ``rejoin-node``:
``deleted-edge-0``, ``deleted-edge-1``, ``deleted-edge-marker-0``, ..., ``detour-0``,
``rejoin-node-0`` (detour 0's rejoin node), ...; with several panels the panel's number
follows, ``deleted-edge-1-3`` being edge 1 of panel 3.
"""

from __future__ import annotations

import math
from typing import Sequence

from pp_r2r.core.entry import Cuts
from pp_r2r.errors import InputError
from pp_r2r.render.common import (BLUE, FADED, FORMATS, GRAPH, GREEN, ORANGE, PANEL_WIDTH,
                                  PURPLE, RC, VERMILLION, new_figure, require_matplotlib, save,
                                  scale_length)
from pp_r2r.render.marks import Marked, check_entry, legend_labels, titles
from pp_r2r.render.view import floor_labels, floor_view

__all__ = ["draw_episodes"]

_MAX_COLUMNS = 3


def _arrows(ax, xy, color, zorder):
    """Arrowheads at the middle of each segment, showing the direction of travel."""
    for (x0, y0), (x1, y1) in zip(xy, xy[1:]):
        d = math.hypot(x1 - x0, y1 - y0)
        if d < 1e-9:
            continue
        ux, uy = (x1 - x0) / d * 1e-3, (y1 - y0) / d * 1e-3
        mx, my = (x0 + x1) / 2, (y0 + y1) / 2
        ax.annotate(
            "", xy=(mx + ux, my + uy), xytext=(mx - ux, my - uy),
            arrowprops={"arrowstyle": "-|>,head_length=0.7,head_width=0.35", "color": color,
                        "lw": 0, "shrinkA": 0, "shrinkB": 0, "mutation_scale": 11},
            zorder=zorder, annotation_clip=False,
        )


def _points(ax, pts, gid: str, **kw) -> None:
    """Markers without a line at ``pts``."""
    ax.plot([a for a, _ in pts], [b for _, b in pts], ls="none", gid=gid, **kw)


def _line(ax, pts, gid: str, zorder: float, **kw):
    """A polyline through ``pts`` (every point a vertex); returns ``pts``."""
    (artist,) = ax.plot([a for a, _ in pts], [b for _, b in pts], gid=gid, zorder=zorder,
                        solid_capstyle="round", solid_joinstyle="round", **kw)
    artist.set_snap(False)
    return pts


class _Panel:
    """One panel being drawn: the axes, the scan, the floors and the id suffix."""

    def __init__(self, ax, G, floor: dict, suffix: str):
        self.ax, self.G, self.floor, self.suffix = ax, G, floor, suffix
        self.pos = {n: G.nodes[n]["position"] for n in G}

    def xy(self, nodes):
        return [(self.pos[n][0], self.pos[n][1]) for n in nodes]

    def graph(self, near: list[str]) -> dict:
        """The navigation graph: the path's floors in grey, the others faded."""
        from matplotlib.collections import LineCollection

        ax, G, suffix = self.ax, self.G, self.suffix
        is_near = set(near)
        near_e, far_e = [], []
        for u, v in G.edges():
            (near_e if u in is_near and v in is_near else far_e).append(self.xy((u, v)))
        if far_e:
            ax.add_collection(LineCollection(far_e, colors=FADED, linewidths=0.5, alpha=0.5,
                                             zorder=1, gid=f"other-floors-graph{suffix}"))
        far_n = [n for n in G if n not in is_near]
        if far_n:
            _points(ax, self.xy(far_n), f"other-floors-viewpoints{suffix}", marker="o", ms=2,
                    color=FADED, alpha=0.6, zorder=1.1)
        ax.add_collection(LineCollection(near_e, colors=GRAPH, linewidths=0.8, alpha=0.7,
                                         zorder=1.2, gid=f"navigation-graph{suffix}"))
        _points(ax, self.xy(near), f"viewpoints{suffix}", marker="o", ms=2.6, color=GRAPH,
                zorder=1.3)
        return {"graph": True, "faded": bool(far_e) or len(near) < len(G)}

    def original(self, orig: list[str], several_floors: bool) -> None:
        """The original path with arrows, its viewpoints numbered from 0."""
        o = _line(self.ax, self.xy(orig), f"original-path{self.suffix}", 3, color=BLUE, lw=3.2,
                  alpha=0.85)
        _arrows(self.ax, o, BLUE, 3.1)
        for k, (x, y) in enumerate(o):
            text = f"{k} F{self.floor[orig[k]]}" if several_floors else str(k)
            self.ax.annotate(text, (x, y), xytext=(5, 5), textcoords="offset points",
                             fontsize=7, color="#1b3a57", zorder=7)

    def cuts(self, cuts: Cuts) -> None:
        """Every detour, deleted edge (dashed, crossed) and rejoin node (hollow diamond)."""
        ax = self.ax

        def gid(base: str, i: int) -> str:  # several deleted edges: marks numbered from 0
            return f"{base}-{i}{self.suffix}" if cuts.k > 1 else f"{base}{self.suffix}"

        for i, d in enumerate(cuts.detours):
            pts = _line(ax, self.xy(d.path), gid("detour", i), 4, color=ORANGE, lw=2.2)
            _arrows(ax, pts, ORANGE, 4.1)
        for i, edge in enumerate(cuts.deleted_edges):
            (a, b) = _line(ax, self.xy(edge), gid("deleted-edge", i), 6.4, color=VERMILLION,
                           lw=3, dash_capstyle="butt", ls=(0, (2.5, 1.5)))
            _points(ax, [((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)], gid("deleted-edge-marker", i),
                    marker="X", ms=11, mfc=VERMILLION, mec="white", mew=1.2, zorder=6.5)
        for i, d in enumerate(cuts.detours):
            _points(ax, self.xy([d.rejoin_node]), gid("rejoin-node", i), marker="D", ms=13,
                    mfc="none", mec=ORANGE, mew=2.2, zorder=6)

    def ends(self, path: list[str]) -> None:
        """The start (green disc) and the goal (star)."""
        s, g = self.xy([path[0], path[-1]])
        _points(self.ax, [s], f"start{self.suffix}", marker="o", ms=10, mfc=GREEN, mec="black",
                mew=1, zorder=6.2)
        _points(self.ax, [g], f"goal{self.suffix}", marker="*", ms=16, mfc=PURPLE, mec="black",
                mew=1, zorder=6.3)

    def frame(self, box, floors: list[int], title: str) -> None:
        """The view (the box, the longer side widened to fill the panel), the axes' labels,
        the title (with the floors when the scan has several) and the scale bar."""
        import numpy as np
        from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

        ax = self.ax
        x0, y0, x1, y1 = box
        ax.dataLim.set_points(np.array([[x0, y0], [x1, y1]]))
        ax.margins(0)
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        n_floors = len(set(self.floor.values()))
        if n_floors > 1:
            title += ("\nfloors (by height, F0 lowest): path on "
                      + ", ".join(f"F{f}" for f in sorted(floors)) + f" of {n_floors}"
                      + ("; the others faded" if len(floors) < n_floors else ""))
        ax.set_title(title, loc="left")
        for side in ax.spines.values():
            side.set_color("#aaaaaa")
        length = scale_length(x1 - x0)
        bar = AnchoredSizeBar(ax.transData, length, f"{length:g} m", "lower right", pad=0.4,
                              borderpad=0.6, sep=3, frameon=False, size_vertical=0,
                              color="black")
        for part in bar.size_bar.get_children():  # an offset box writes no group of its own
            part.set_gid(f"scale-bar{self.suffix}")
        ax.add_artist(bar)


def _panel(ax, G, floor: dict, m: Marked, title: str, suffix: str) -> dict:
    """Draw one episode on ``ax``; returns which legend entries it used."""
    floors, near, box = floor_view(G, floor, m.entry)
    panel = _Panel(ax, G, floor, suffix)
    used = panel.graph(near)
    panel.original(m.original, len(floors) > 1)
    if m.cuts is not None:
        used["detour"] = used["deleted"] = used["rejoin"] = True
        panel.cuts(m.cuts)
    panel.ends(m.entry["path"])
    panel.frame(box, floors, title)
    return used


def _legend_handles(used: dict, labels: dict | None = None):
    from matplotlib.lines import Line2D

    items = [
        ("graph", Line2D([], [], color=GRAPH, lw=0.8, marker="o", ms=2.6), "navigation graph"),
        ("faded", Line2D([], [], color=FADED, lw=0.5, marker="o", ms=2), "other floors"),
        ("path", Line2D([], [], color=BLUE, lw=3.2, alpha=0.85), "original path (0 = start)"),
        ("detour", Line2D([], [], color=ORANGE, lw=2.2), "detour"),
        ("deleted", Line2D([], [], color=VERMILLION, lw=3, ls=(0, (2.5, 1.5)), marker="X",
                           ms=9, mfc=VERMILLION, mec="white"), "deleted edge"),
        ("rejoin", Line2D([], [], ls="none", marker="D", ms=10, mfc="none", mec=ORANGE,
                          mew=2), "rejoin node"),
        ("path", Line2D([], [], ls="none", marker="o", ms=9, mfc=GREEN, mec="black"), "start"),
        ("path", Line2D([], [], ls="none", marker="*", ms=13, mfc=PURPLE, mec="black"), "goal"),
    ]
    labels = labels or {}
    shown = [(h, labels.get(key, label)) for key, h, label in items
             if key == "path" or used.get(key)]
    return [h for h, _ in shown], [label for _, label in shown]


def _checked(entries: Sequence[dict], graph, id_field: str) -> list[Marked]:
    marked = [check_entry(e, f"entry {e.get(id_field, k)}", graph)
              for k, e in enumerate(entries)]
    scans = {e["scan"] for e in entries}
    if len(scans) > 1:
        raise InputError(f"entries of several scans ({', '.join(sorted(scans))}) in one figure")
    return marked


def _grid(n: int) -> tuple[int, int]:
    """``(rows, columns)`` of ``n`` panels: up to three columns, two for four panels."""
    cols = n if n <= _MAX_COLUMNS else 2 if n == 4 else _MAX_COLUMNS
    return math.ceil(n / cols), cols


def _default_size(boxes, rows: int, cols: int) -> tuple[int, int]:
    aspect = max((b[3] - b[1]) / (b[2] - b[0]) for b in boxes)
    height = min(max(round(PANEL_WIDTH * aspect) + 160, 400), 1000)
    return PANEL_WIDTH * cols, height * rows


def draw_episodes(
    entries: Sequence[dict],
    graph,
    *,
    fmt: str = "png",
    size: tuple[int, int] | None = None,
    split: str = "?",
    id_field: str = "path_id",
) -> bytes:
    """The figure of ``entries`` (one panel each, all of one scan) as PNG or SVG bytes.

    Parameters
    ----------
    entries : sequence of dict
        PP-R2R entries (with ``perturbation``) or plain R2R entries, all of the scan ``graph``
        is of.
    graph : networkx.Graph
        The scan's navigation graph (:meth:`pp_r2r.io.connectivity.ConnectivityStore.graph`).
    fmt : {"png", "svg"}
    size : (int, int), optional
        Width and height in pixels. By default each panel is :data:`PANEL_WIDTH` wide and as
        high as the view's aspect asks, plus 160 pixels for the titles and the legend, within
        400 to 1000; panels tile a grid of up to three columns (two for four panels). SVG gets
        the same size in points at 100 pixels per inch.
    split : str
        Split name, for the title.
    id_field : str
        The field holding the entries' ids, for the title.

    Raises
    ------
    InputError
        An entry breaks the entry schema, or names a viewpoint or a step the graph does not
        have.
    MissingDependency
        matplotlib is not installed.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}: expected png or svg")
    if not entries:
        raise ValueError("nothing to draw: no entries")
    marked = _checked(entries, graph, id_field)
    matplotlib = require_matplotlib()
    nodes = list(graph)
    floor = dict(zip(nodes, floor_labels([graph.nodes[n]["position"][2] for n in nodes])))
    n = len(marked)
    rows, cols = _grid(n)
    if size is None:
        size = _default_size([floor_view(graph, floor, m.entry).box for m in marked], rows, cols)
    w, _ = size
    head, panel_titles = titles(split, marked, graph, id_field)
    with matplotlib.rc_context(RC):
        fig = new_figure(*size)
        axes = fig.subplots(rows, cols, squeeze=False).ravel()
        used: dict = {}
        for k, (ax, m) in enumerate(zip(axes, marked)):
            suffix = f"-{k + 1}" if n > 1 else ""
            for key, on in _panel(ax, graph, floor, m, panel_titles[k], suffix).items():
                used[key] = used.get(key, False) or on
        for ax in axes[n:]:
            fig.delaxes(ax)
        fig.suptitle(head)
        handles, names = _legend_handles(used, legend_labels(marked))
        legend = fig.legend(handles, names, loc="outside lower center", frameon=False,
                            ncols=min(len(handles), max(2, w // 170)))
        legend.set_gid("legend")
        return save(fig, fmt)
