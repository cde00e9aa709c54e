"""Pictures of PP-R2R: a top-down view of an episode (``pp-r2r render``), histograms of a dataset
(``pp-r2r stats --plot``).

matplotlib is an optional dependency (``pip install 'pp-r2r[viz]'``): it is imported only when a
figure is drawn, always through the Agg canvas (no pyplot, no GUI, no global backend change), and
its absence is a :class:`~pp_r2r.errors.MissingDependency` that says what to install.

The episode view
----------------
:func:`render_episodes` finds an entry by id in a dataset directory (every split the manifest
lists) or in one split file (a plain R2R file too), and draws, in metres with equal aspect, the
x-y positions of the scan's viewpoints: the navigation graph faint, the viewpoints of the
path's floors in grey and other floors faded, the original path (blue, viewpoints numbered from
0), the detour of the perturbation-aware path (orange), the deleted edge (vermillion, dashed,
crossed), the rejoin node (hollow diamond), the start (green) and the goal (star), a legend, a
scale bar, and a title with the scan, the split, the ids and the lengths. An id that is a new
``path_id`` gives that episode; an id that is an original ``path_id`` gives one panel per
perturbation of that path, in step order; an entry without ``perturbation`` (plain R2R) is drawn
with its path only.

An entry of a build with ``--deletions K`` (the plural ``perturbation``, see
:mod:`pp_r2r.core.entry`) is drawn the same way with every deleted edge, every detour of its ground
truth (there may be fewer than ``K``: a detour can pass a later cut) and each detour's rejoin
node; its panel's title names the deleted steps, ``K`` and the ground-truth policy, the legend
says ``deleted edges (K = ...)`` and ``detours (policy ...)``. Panels of one original path come
in the order of their steps ``(t_1, ..., t_K)``. One-deletion entries are drawn exactly as they
were before ``K`` existed.

Floors
------
Matterport3D positions are camera positions, so the height ``z`` of the viewpoints of one floor
varies a little (split levels, steps), and staircases put single viewpoints between floors,
which rules out a plain cut of sorted heights at a fixed jump. :func:`floor_labels` pins the
rule: a viewpoint is *dense* when at least ``max(3, 5 %)`` of the scan's viewpoints (itself
included) lie within 0.3 m of its height; the floors are the groups of dense heights, a new
floor starting where sorted dense heights jump by more than 1.0 m; every viewpoint belongs to
the floor whose height range is nearest to its own (ties: the lower). A scan without dense
heights is one floor. The floors of a figure are those holding a viewpoint of the original or
the perturbation-aware path; the view is fitted to them.

Determinism
-----------
The same inputs and options give byte-identical files: PNG and SVG are written without the
software version or a date (``metadata``), SVG ids are hashed with a fixed salt
(``svg.hashsalt``), text stays text (``svg.fonttype`` ``none``, DejaVu Sans, shipped with
matplotlib), and paths are not simplified, so every viewpoint is a vertex. Files are written to
a temporary name and renamed into place. In an SVG the elements carry ids that a program can
find: ``original-path``, ``detour``, ``deleted-edge``, ``deleted-edge-marker``, ``start``,
``goal``, ``rejoin-node``, ``navigation-graph``, ``viewpoints``, ``other-floors-graph`` and
``other-floors-viewpoints`` (only when other floors exist) and ``scale-bar``; with several
panels each id gets the panel's number, ``deleted-edge-1``, ``deleted-edge-2``, ... For an
entry with several deleted edges the marks of each edge and each detour are numbered from 0 in
path order instead of ``deleted-edge``, ``deleted-edge-marker``, ``detour`` and
``rejoin-node``: ``deleted-edge-0``, ``deleted-edge-1``, ``deleted-edge-marker-0``, ...,
``detour-0``, ``rejoin-node-0`` (detour 0's rejoin node), ...; with several panels the
panel's number follows, ``deleted-edge-1-3`` being edge 1 of panel 3.
"""

from __future__ import annotations

import io
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from pp_r2r.errors import InputError, MissingDependency, OutputError
from pp_r2r.io.jsonio import write_atomic

__all__ = [
    "FORMATS",
    "PANEL_WIDTH",
    "PLOT_SIZE",
    "PLOTS",
    "EpisodeMatch",
    "RenderResult",
    "PlotReport",
    "require_matplotlib",
    "parse_size",
    "figure_format",
    "floor_labels",
    "scale_length",
    "find_episodes",
    "draw_episodes",
    "render_episodes",
    "plot_stats",
]

FORMATS = ("png", "svg")
"""Figure formats, chosen by the output file's suffix."""
PANEL_WIDTH = 900
"""Default width of one panel in pixels; its height follows the view's aspect (see
:func:`draw_episodes`), and several panels tile a grid."""
PLOT_SIZE = (800, 500)
"""Size of each ``stats --plot`` histogram in pixels."""
PLOTS = ("deletable_steps", "extra_metres", "extra_steps")
"""The histograms ``stats --plot`` writes per split, as ``{split}_{plot}.png``."""

_DPI = 100
_MAX_COLUMNS = 3
_RC = {
    "svg.hashsalt": "pp-r2r",
    "svg.fonttype": "none",
    "path.simplify": False,
    "font.family": "DejaVu Sans",
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "legend.fontsize": 8,
    "figure.titlesize": 10,
}
_METADATA = {
    "png": {"Software": None},
    "svg": {"Date": None, "Creator": None},
}
# Okabe-Ito colours: told apart with every common colour-vision deficiency.
_BLUE, _ORANGE, _VERMILLION, _GREEN, _PURPLE = "#0072B2", "#E69F00", "#D55E00", "#009E73", "#CC79A7"
_GRAPH, _FADED = "#8c8c8c", "#c8c8c8"


def require_matplotlib():
    """The ``matplotlib`` module, or :class:`~pp_r2r.errors.MissingDependency` naming the extra."""
    try:
        import matplotlib
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
    except ImportError as err:
        raise MissingDependency(
            "figures need matplotlib, which is not installed - pip install 'pp-r2r[viz]'"
        ) from err
    return matplotlib


# --- small pure helpers -------------------------------------------------------------------------


def parse_size(text: str) -> tuple[int, int]:
    """``"WxH"`` (pixels) as ``(W, H)``; ``ValueError`` for anything else.

    >>> parse_size("800x600"), parse_size(" 1200 X 900 ")
    ((800, 600), (1200, 900))
    >>> parse_size("800")
    Traceback (most recent call last):
    ...
    ValueError: '800' is not WIDTHxHEIGHT in pixels, e.g. 900x760
    """
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise ValueError(f"{text!r} is not WIDTHxHEIGHT in pixels, e.g. 900x760")
    w, h = int(m.group(1)), int(m.group(2))
    if not (200 <= w <= 10000 and 200 <= h <= 10000):
        raise ValueError(f"{text!r}: width and height must lie in 200..10000 pixels")
    return w, h


def figure_format(path: str | os.PathLike) -> str:
    """The format of a figure file by its suffix, ``png`` or ``svg``; ``ValueError`` otherwise.

    >>> figure_format("fig/episode.SVG")
    'svg'
    """
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in FORMATS:
        raise ValueError(f"{os.fspath(path)!r}: the file name must end in .png or .svg")
    return suffix


def floor_labels(
    heights: Sequence[float],
    *,
    band: float = 0.3,
    min_share: float = 0.05,
    min_count: int = 3,
    storey_gap: float = 1.0,
) -> list[int]:
    """The floor (0 the lowest) of each viewpoint height, by the rule in the module's Floors.

    Parameters
    ----------
    heights : sequence of float
        Viewpoint heights ``z`` in metres.
    band : float
        A height is dense when ``max(min_count, min_share * n)`` heights lie within ``band``.
    min_share, min_count : float, int
        See ``band``.
    storey_gap : float
        A jump of more than this between sorted dense heights starts a new floor.

    Returns
    -------
    list of int
        One floor number per height, in input order.

    Examples
    --------
    Two floors of four viewpoints, 3 m apart, and a staircase viewpoint between them, nearer the
    upper floor:

    >>> floor_labels([1.5, 1.6, 1.4, 1.5, 3.6, 4.5, 4.6, 4.4, 4.5])
    [0, 0, 0, 0, 1, 1, 1, 1, 1]
    >>> floor_labels([1.5, 1.52, 1.9])  # one floor: heights within 1 m of each other
    [0, 0, 0]
    """
    z = [float(h) for h in heights]
    n = len(z)
    if not n:
        return []
    zs = sorted(z)
    need = max(min_count, min_share * n)

    import bisect

    dense = [
        v for v in zs
        if bisect.bisect_right(zs, v + band) - bisect.bisect_left(zs, v - band) >= need
    ]
    if not dense:
        return [0] * n
    floors = [[dense[0], dense[0]]]
    for v in dense[1:]:
        if v - floors[-1][1] > storey_gap:
            floors.append([v, v])
        else:
            floors[-1][1] = v

    def nearest(v: float) -> int:
        gaps = [max(lo - v, v - hi, 0.0) for lo, hi in floors]
        return gaps.index(min(gaps))

    return [nearest(v) for v in z]


def scale_length(span: float) -> float:
    """The scale bar's length: the largest of 1, 2 or 5 times a power of ten metres that is
    at most a fifth of ``span``.

    >>> [scale_length(s) for s in (1, 4, 12, 30, 80)]
    [0.2, 0.5, 2.0, 5.0, 10.0]
    """
    target = max(span, 1e-9) / 5
    exp = math.floor(math.log10(target))
    for m in (5, 2, 1):
        if m * 10**exp <= target:
            return float(round(m * 10**exp, 10))
    return float(round(10**exp, 10))  # pragma: no cover


# --- finding episodes ---------------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeMatch:
    """The entries an id matched, all in one split file.

    ``by`` is ``"id"`` when the id is the entries' own id (one entry), ``"original"`` when it is
    their original id (every perturbation of that path, in step order).
    """

    split: str
    file: Path
    entries: tuple[dict, ...]
    by: str
    id_field: str
    manifest: dict | None


def _id_text(value) -> str | None:
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        return None
    return str(value)


def find_episodes(
    source: str | os.PathLike, episode_id: str | int, *, split: str | None = None
) -> EpisodeMatch:
    """The entries of a dataset directory or split file that ``episode_id`` names.

    Parameters
    ----------
    source : path
        A dataset directory (``OUT/NAME/VERSION``; every split its manifest lists is searched)
        or one split file (PP-R2R or plain R2R; JSON array or JSON Lines, maybe gzipped).
    episode_id : str or int
        An entry's id (the manifest's ``config.id_field``, ``path_id`` by default), or an
        original id (``original_path_id``): then every perturbation of that path.
    split : str, optional
        Search only this split (its name or file name).

    Returns
    -------
    EpisodeMatch

    Raises
    ------
    InputError
        No entry has the id (the message names what was searched and, where the deletable-edge
        table knows the path, why it has no episode), entries of several splits have it (pass
        ``split``), or a file is missing or malformed.
    """
    from pp_r2r.io.dataset import split_files

    source = Path(source)
    key = str(episode_id).strip()
    manifest, files = split_files(source, split)
    id_field = "path_id"
    if manifest is not None and isinstance(manifest.get("config"), dict):
        id_field = str(manifest["config"].get("id_field") or "path_id")
    own = tuple(dict.fromkeys((id_field, "path_id")))
    orig = tuple(dict.fromkeys((f"original_{id_field}", "original_path_id")))
    # A cheap test on the bytes before parsing a file (safe for ids JSON writes verbatim).
    needle = key.encode() if re.fullmatch(r"[\w.:-]+", key) else None

    from pp_r2r.io.jsonio import parse_entries, read_bytes

    found: dict[str, list[tuple[str, Path, list[dict]]]] = {"id": [], "original": []}
    for name, file, _ in files:
        data = read_bytes(file)[1]
        if needle is not None and needle not in data:
            continue
        entries = [e for e in parse_entries(data, file) if isinstance(e, dict)]
        for by, fields in (("id", own), ("original", orig)):
            hits = [e for e in entries if any(_id_text(e.get(f)) == key for f in fields)]
            if hits:
                found[by].append((name, file, hits))
    by = "id" if found["id"] else "original"
    matches = found[by]
    if len(matches) > 1:
        raise InputError(
            f"{source}: {id_field} {key} is in several splits ("
            + ", ".join(f"{n} ({f.name})" for n, f, _ in matches)
            + ") - pass --split NAME"
        )
    if not matches:
        raise InputError(_not_found(source, key, id_field, files))
    name, file, hits = matches[0]
    if by == "original":
        hits.sort(key=lambda e: _step(e))
    return EpisodeMatch(name, file, tuple(hits), by, id_field, manifest)


def _step(entry: dict) -> tuple[int, ...]:
    """The sort key of a perturbation: its deleted step, or steps ``(t_1, ..., t_K)``."""
    p = entry.get("perturbation")
    if not isinstance(p, dict):
        return (-1,)
    steps = p.get("steps") if _is_plural(p) else [p.get("step")]
    if not isinstance(steps, list) or not steps:
        return (-1,)
    return tuple(t if isinstance(t, int) else -1 for t in steps)


def _not_found(source: Path, key: str, id_field: str, files) -> str:
    from pp_r2r.io.jsonio import read_entries

    for name, file, record in files:
        table = record.get("deletable_edges") if isinstance(record, dict) else None
        tfile = source / str(table.get("file")) if isinstance(table, dict) else None
        if tfile is None or not tfile.is_file():
            continue
        try:
            rows = read_entries(tfile)
        except InputError:
            continue
        for row in rows:
            if isinstance(row, dict) and _id_text(row.get("path_id")) == key:
                reasons = sorted({
                    str(s.get("reason")) for s in row.get("steps", []) if isinstance(s, dict)
                })
                return (
                    f"{source}: path {key} of split {name} has no deletable step ("
                    + ", ".join(reasons)
                    + f"; see {tfile.relative_to(source)}), so the dataset holds no episode of it"
                    " - render it from the input R2R file instead"
                )
    searched = ", ".join(f.name for _, f, _ in files)
    return (
        f"{source}: no entry has {id_field} or original_{id_field} {key} (searched {searched})"
    )


# --- drawing ------------------------------------------------------------------------------------


def _check_entry(entry: dict, where: str, G) -> None:
    if not isinstance(entry.get("scan"), str):
        raise InputError(f"{where}: field 'scan' is missing or not a string")
    fields = [("path", entry.get("path"))]
    p = entry.get("perturbation")
    if p is not None:
        if not isinstance(p, dict):
            raise InputError(f"{where}: field 'perturbation' is not an object")
        fields.append(("original_path", entry.get("original_path")))
        if _is_plural(p):
            fields += _plural_fields(p, where)
        else:
            fields += [
                ("perturbation.detour", p.get("detour")),
                ("perturbation.deleted_edge", p.get("deleted_edge")),
            ]
            if not isinstance(p.get("rejoin_node"), str):
                raise InputError(
                    f"{where}: field 'perturbation.rejoin_node' is missing or not a string"
                )
            fields.append(("perturbation.rejoin_node", [p["rejoin_node"]]))
    for name, value in fields:
        if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
            raise InputError(f"{where}: field '{name}' is missing or not a list of viewpoint ids")
        for k, v in enumerate(value):
            if v not in G:
                raise InputError(
                    f"{where}: field '{name}[{k}]': viewpoint {v} is not an included viewpoint "
                    f"of scan {entry['scan']} - pass the --connectivity folder the dataset was "
                    "built from"
                )
    if p is not None:
        for name, edge in _edge_fields(p):
            if len(edge) != 2:
                raise InputError(f"{where}: field '{name}' is not two viewpoint ids")


def _is_plural(p: dict) -> bool:
    """Whether a ``perturbation`` is of the plural form (a build with ``--deletions K``)."""
    return "steps" in p or "deleted_edges" in p


def _edge_fields(p: dict) -> list[tuple[str, list]]:
    """``[(field name, edge), ...]``: the deleted edges of a (checked) ``perturbation``."""
    if _is_plural(p):
        return [(f"perturbation.deleted_edges[{k}]", e) for k, e in enumerate(p["deleted_edges"])]
    return [("perturbation.deleted_edge", p["deleted_edge"])]


def _plural_fields(p: dict, where: str) -> list[tuple[str, object]]:
    """The viewpoint-id lists of a plural-form ``perturbation`` to check, by field name."""
    edges, detours = p.get("deleted_edges"), p.get("detours")
    for name, value in (("deleted_edges", edges), ("detours", detours)):
        if not isinstance(value, list) or not value:
            raise InputError(
                f"{where}: field 'perturbation.{name}' is missing or not a non-empty list"
            )
    fields: list[tuple[str, object]] = [
        (f"perturbation.deleted_edges[{k}]", e) for k, e in enumerate(edges)
    ]
    for i, d in enumerate(detours):
        name = f"perturbation.detours[{i}]"
        if not isinstance(d, dict):
            raise InputError(f"{where}: field '{name}' is not an object")
        if not isinstance(d.get("rejoin_node"), str):
            raise InputError(f"{where}: field '{name}.rejoin_node' is missing or not a string")
        fields += [(f"{name}.path", d.get("path")), (f"{name}.rejoin_node", [d["rejoin_node"]])]
    return fields


@dataclass(frozen=True)
class _Marks:
    """What a panel draws of an entry's perturbation, singular or plural form alike."""

    plural: bool
    """The plural form: element ids get an index (``deleted-edge-0``, ...)."""
    steps: tuple
    """The deleted steps, as the entry gives them (maybe not integers)."""
    edges: tuple[tuple[str, ...], ...]
    detours: tuple[tuple[str, ...], ...]
    rejoin_nodes: tuple[str, ...]
    rejoin_indices: tuple
    lengths: tuple
    """The detours' recorded lengths (maybe missing: see :func:`_titles`)."""
    policy: str

    @property
    def k(self) -> int:
        return len(self.edges)


def _marks(p: dict) -> _Marks:
    """The :class:`_Marks` of a ``perturbation`` that :func:`_check_entry` passed."""
    policy = str(p.get("policy", "rejoin"))
    if not _is_plural(p):
        return _Marks(False, (p.get("step"),), (tuple(p["deleted_edge"]),), (tuple(p["detour"]),),
                      (p["rejoin_node"],), (p.get("rejoin_index"),), (p.get("detour_length"),),
                      policy)
    steps = p.get("steps")
    steps = tuple(steps) if isinstance(steps, list) else ()
    ds = p["detours"]
    return _Marks(True, steps, tuple(tuple(e) for e in p["deleted_edges"]),
                  tuple(tuple(d["path"]) for d in ds), tuple(d["rejoin_node"] for d in ds),
                  tuple(d.get("rejoin_index") for d in ds), tuple(d.get("length") for d in ds),
                  policy)


def _length(G, path: list[str]) -> float:
    total = 0.0
    for a, b in zip(path, path[1:]):
        total += G[a][b]["weight"] if G.has_edge(a, b) else math.dist(
            G.nodes[a]["position"], G.nodes[b]["position"]
        )
    return total


def _num(value, fallback: float) -> float:
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return fallback


def _titles(match_split: str, entries: Sequence[dict], G, id_field: str) -> tuple[str, list[str]]:
    first = entries[0]
    scan = first["scan"]
    p0 = first.get("perturbation")
    if p0 is None:
        head = f"scan {scan} · split {match_split}"
    else:
        orig = first["original_path"]
        oid = first.get(f"original_{id_field}", first.get("original_path_id"))
        olen = _num(first.get("original_distance"), _length(G, orig))
        head = (
            f"scan {scan} · split {match_split} · original path {oid}: "
            f"{len(orig)} viewpoints, {olen:.2f} m"
        )
    panels = []
    for e in entries:
        p = e.get("perturbation")
        plen = _num(e.get("distance"), _length(G, e["path"]))
        if p is None:
            panels.append(
                f"{id_field} {e.get(id_field)}: {len(e['path'])} viewpoints, {plen:.2f} m "
                "(R2R, no perturbation)"
            )
            continue
        olen = _num(e.get("original_distance"), _length(G, e["original_path"]))
        if _is_plural(p):
            panels.append(_plural_title(e, _marks(p), G, id_field, plen, olen))
            continue
        dlen = _num(p.get("detour_length"), _length(G, p["detour"]))
        t = p.get("step")
        policy = p.get("policy", "rejoin")  # the paper's rejoin goes unsaid, as before
        panels.append(
            f"{id_field} {e.get(id_field)}: step {t} deleted "
            f"(viewpoints {t}-{t + 1 if isinstance(t, int) else '?'})"
            + (f" · policy {policy}" if policy != "rejoin" else "") + "\n"
            f"perturbation-aware path: {len(e['path'])} viewpoints, {plen:.2f} m "
            f"({plen - olen:+.2f} m)\n"
            f"detour {dlen:.2f} m, rejoins at viewpoint {p.get('rejoin_index')}"
        )
    return head, panels


def _plural_title(e: dict, m: _Marks, G, id_field: str, plen: float, olen: float) -> str:
    """A panel's title for an entry with several deleted edges: its steps, ``K``, the policy,
    the path's length and each detour's length and rejoin index."""
    steps = ", ".join(str(t) for t in m.steps) or "?"
    cuts = ", ".join(f"{t}-{t + 1}" if isinstance(t, int) and not isinstance(t, bool) else "?"
                     for t in m.steps) or "?"
    n = len(m.detours)
    lengths = ", ".join(f"{_num(x, _length(G, list(d))):.2f} m"
                        for x, d in zip(m.lengths, m.detours))
    rejoins = ", ".join(str(i) if isinstance(i, int) else "?" for i in m.rejoin_indices)
    return (
        f"{id_field} {e.get(id_field)}: steps {steps} deleted (viewpoints {cuts}) · "
        f"K = {m.k}, policy {m.policy}\n"
        f"perturbation-aware path: {len(e['path'])} viewpoints, {plen:.2f} m "
        f"({plen - olen:+.2f} m)\n"
        f"{n} detour{'s' if n != 1 else ''} ({lengths}), rejoining at "
        f"viewpoint{'s' if n != 1 else ''} {rejoins}"
    )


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


def _view(G, floor: dict, entry: dict):
    """``(floors, viewpoints, (x0, y0, x1, y1))``: the floors of the entry's paths, their
    viewpoints in graph order, and the padded box that holds them (metres)."""
    p = entry.get("perturbation")
    orig = entry["original_path"] if p is not None else entry["path"]
    floors = sorted({floor[v] for v in (*entry["path"], *orig)})
    near = [n for n in G if floor[n] in floors]
    xs = [G.nodes[n]["position"][0] for n in near]
    ys = [G.nodes[n]["position"][1] for n in near]
    span = max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    pad = max(0.75, 0.05 * span)
    return floors, near, (min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad)


def _panel(ax, G, floor, entry: dict, title: str, suffix: str) -> dict:
    """Draw one episode on ``ax``; returns which legend entries it used."""
    import numpy as np
    from matplotlib.collections import LineCollection
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    pos = {n: G.nodes[n]["position"] for n in G}
    p = entry.get("perturbation")
    path = entry["path"]
    orig = entry["original_path"] if p is not None else path
    floors, near, (x0, y0, x1, y1) = _view(G, floor, entry)
    is_near = set(near)

    def xy(nodes):
        return [(pos[n][0], pos[n][1]) for n in nodes]

    near_e, far_e = [], []
    for u, v in G.edges():
        (near_e if u in is_near and v in is_near else far_e).append(xy((u, v)))
    used = {"graph": True, "faded": bool(far_e) or len(near) < len(G)}
    if far_e:
        ax.add_collection(LineCollection(far_e, colors=_FADED, linewidths=0.5, alpha=0.5,
                                         zorder=1, gid=f"other-floors-graph{suffix}"))
    far_n = [n for n in G if n not in is_near]
    if far_n:
        pts = xy(far_n)
        ax.plot([a for a, _ in pts], [b for _, b in pts], ls="none", marker="o", ms=2,
                color=_FADED, alpha=0.6, zorder=1.1, gid=f"other-floors-viewpoints{suffix}")
    ax.add_collection(LineCollection(near_e, colors=_GRAPH, linewidths=0.8, alpha=0.7,
                                     zorder=1.2, gid=f"navigation-graph{suffix}"))
    pts = xy(near)
    ax.plot([a for a, _ in pts], [b for _, b in pts], ls="none", marker="o", ms=2.6,
            color=_GRAPH, zorder=1.3, gid=f"viewpoints{suffix}")

    def line(nodes, gid, zorder, **kw):
        pts = xy(nodes)
        (artist,) = ax.plot([a for a, _ in pts], [b for _, b in pts], gid=gid, zorder=zorder,
                            solid_capstyle="round", solid_joinstyle="round", **kw)
        artist.set_snap(False)
        return pts

    o = line(orig, f"original-path{suffix}", 3, color=_BLUE, lw=3.2, alpha=0.85)
    _arrows(ax, o, _BLUE, 3.1)
    several = len(floors) > 1
    for k, (x, y) in enumerate(o):
        text = f"{k} F{floor[orig[k]]}" if several else str(k)
        ax.annotate(text, (x, y), xytext=(5, 5), textcoords="offset points", fontsize=7,
                    color="#1b3a57", zorder=7)
    if p is not None:
        used["detour"] = used["deleted"] = used["rejoin"] = True
        m = _marks(p)

        def gid(base: str, i: int) -> str:  # the plural form numbers its marks from 0
            return f"{base}-{i}{suffix}" if m.plural else f"{base}{suffix}"

        for i, detour in enumerate(m.detours):
            d = line(detour, gid("detour", i), 4, color=_ORANGE, lw=2.2)
            _arrows(ax, d, _ORANGE, 4.1)
        for i, edge in enumerate(m.edges):
            line(edge, gid("deleted-edge", i), 6.4, color=_VERMILLION, lw=3,
                 dash_capstyle="butt", ls=(0, (2.5, 1.5)))
            (a, b) = xy(edge)
            ax.plot([(a[0] + b[0]) / 2], [(a[1] + b[1]) / 2], ls="none", marker="X", ms=11,
                    mfc=_VERMILLION, mec="white", mew=1.2, zorder=6.5,
                    gid=gid("deleted-edge-marker", i))
        for i, node in enumerate(m.rejoin_nodes):
            (r,) = xy([node])
            ax.plot([r[0]], [r[1]], ls="none", marker="D", ms=13, mfc="none", mec=_ORANGE,
                    mew=2.2, zorder=6, gid=gid("rejoin-node", i))
    s, g = xy([path[0], path[-1]])
    ax.plot([s[0]], [s[1]], ls="none", marker="o", ms=10, mfc=_GREEN, mec="black", mew=1,
            zorder=6.2, gid=f"start{suffix}")
    ax.plot([g[0]], [g[1]], ls="none", marker="*", ms=16, mfc=_PURPLE, mec="black", mew=1,
            zorder=6.3, gid=f"goal{suffix}")

    # The view: the path's floors, padded; the longer side is widened to fill the panel.
    ax.dataLim.set_points(np.array([[x0, y0], [x1, y1]]))
    ax.margins(0)
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    n_floors = len(set(floor.values()))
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
        part.set_gid(f"scale-bar{suffix}")
    ax.add_artist(bar)
    return used


def _legend_labels(entries: Sequence[dict]) -> dict:
    """The legend's labels of the deleted edges, detours and rejoin nodes: as for one deletion
    unless a panel has several deleted edges; then they say ``K`` and the policy."""
    marks = [_marks(e["perturbation"]) for e in entries if e.get("perturbation") is not None]
    if not any(m.plural for m in marks):
        return {}
    ks = ", ".join(str(k) for k in sorted({m.k for m in marks}))
    policies = ", ".join(sorted({m.policy for m in marks}))
    return {"deleted": f"deleted edges (K = {ks})", "detour": f"detours (policy {policies})",
            "rejoin": "rejoin nodes"}


def _legend_handles(used: dict, labels: dict | None = None):
    from matplotlib.lines import Line2D

    items = [
        ("graph", Line2D([], [], color=_GRAPH, lw=0.8, marker="o", ms=2.6), "navigation graph"),
        ("faded", Line2D([], [], color=_FADED, lw=0.5, marker="o", ms=2), "other floors"),
        ("path", Line2D([], [], color=_BLUE, lw=3.2, alpha=0.85), "original path (0 = start)"),
        ("detour", Line2D([], [], color=_ORANGE, lw=2.2), "detour"),
        ("deleted", Line2D([], [], color=_VERMILLION, lw=3, ls=(0, (2.5, 1.5)), marker="X",
                           ms=9, mfc=_VERMILLION, mec="white"), "deleted edge"),
        ("rejoin", Line2D([], [], ls="none", marker="D", ms=10, mfc="none", mec=_ORANGE,
                          mew=2), "rejoin node"),
        ("path", Line2D([], [], ls="none", marker="o", ms=9, mfc=_GREEN, mec="black"), "start"),
        ("path", Line2D([], [], ls="none", marker="*", ms=13, mfc=_PURPLE, mec="black"), "goal"),
    ]
    labels = labels or {}
    shown = [(h, labels.get(key, label)) for key, h, label in items
             if key == "path" or used.get(key)]
    return [h for h, _ in shown], [label for _, label in shown]


def _save(fig, fmt: str) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=_DPI, metadata=_METADATA[fmt])
    return buf.getvalue()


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
        An entry misses a field or names a viewpoint the graph does not have.
    MissingDependency
        matplotlib is not installed.
    """
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}: expected png or svg")
    if not entries:
        raise ValueError("nothing to draw: no entries")
    for k, e in enumerate(entries):
        _check_entry(e, f"entry {e.get(id_field, k)}", graph)
    scans = {e["scan"] for e in entries}
    if len(scans) > 1:
        raise InputError(f"entries of several scans ({', '.join(sorted(scans))}) in one figure")
    matplotlib = require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    nodes = list(graph)
    labels = floor_labels([graph.nodes[n]["position"][2] for n in nodes])
    floor = dict(zip(nodes, labels))
    n = len(entries)
    cols = n if n <= _MAX_COLUMNS else 2 if n == 4 else _MAX_COLUMNS
    rows = math.ceil(n / cols)
    if size is None:
        boxes = [_view(graph, floor, e)[2] for e in entries]
        aspect = max((b[3] - b[1]) / (b[2] - b[0]) for b in boxes)
        height = min(max(round(PANEL_WIDTH * aspect) + 160, 400), 1000)
        size = (PANEL_WIDTH * cols, height * rows)
    w, h = size
    head, titles = _titles(split, entries, graph, id_field)
    with matplotlib.rc_context(_RC):
        fig = Figure(figsize=(w / _DPI, h / _DPI), dpi=_DPI, layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(rows, cols, squeeze=False).ravel()
        used: dict = {}
        for k, (ax, e) in enumerate(zip(axes, entries)):
            suffix = f"-{k + 1}" if n > 1 else ""
            for key, on in _panel(ax, graph, floor, e, titles[k], suffix).items():
                used[key] = used.get(key, False) or on
        for ax in axes[n:]:
            fig.delaxes(ax)
        fig.suptitle(head)
        handles, names = _legend_handles(used, _legend_labels(entries))
        legend = fig.legend(handles, names, loc="outside lower center", frameon=False,
                            ncols=min(len(handles), max(2, w // 170)))
        legend.set_gid("legend")
        return _save(fig, fmt)


@dataclass(frozen=True)
class RenderResult:
    """What :func:`render_episodes` wrote: the file, and where the entries were found."""

    path: Path
    format: str
    split: str
    file: Path
    by: str
    id_field: str
    ids: tuple
    scan: str


def _default_name(episode_id: str) -> str:
    return re.sub(r"[^\w.-]", "_", str(episode_id)) + ".png"


def render_episodes(
    source: str | os.PathLike,
    episode_id: str | int,
    out: str | os.PathLike | None = None,
    *,
    connectivity: str | os.PathLike,
    split: str | None = None,
    size: tuple[int, int] | None = None,
) -> RenderResult:
    """Find ``episode_id`` (:func:`find_episodes`), draw it (:func:`draw_episodes`), write it.

    Parameters
    ----------
    source : path
        A dataset directory or a split file.
    episode_id : str or int
        A new or an original id; an original id gives one panel per perturbation.
    out : path, optional
        ``.png`` or ``.svg`` [default: ``ID.png`` in the working folder]. Written through a
        temporary file renamed into place; its folder must exist.
    connectivity : path
        The connectivity folder. When the dataset's manifest records the scan's file, the file
        must have the SHA-256 recorded there.
    split : str, optional
        Search only this split.
    size : (int, int), optional
        Width and height in pixels.

    Returns
    -------
    RenderResult

    Raises
    ------
    InputError
        The id matches nothing (or entries of several splits), or an input is missing or
        malformed.
    ConnectivityError
        The scan's connectivity file is missing, malformed or not the one the build read.
    OutputError
        ``out`` cannot be written.
    MissingDependency
        matplotlib is not installed.
    """
    from pp_r2r.io.connectivity import ConnectivityStore
    from pp_r2r.io.dataset import Split, check_connectivity

    out = Path(out) if out is not None else Path(_default_name(episode_id))
    try:
        fmt = figure_format(out)
    except ValueError as err:
        raise OutputError(str(err)) from None
    require_matplotlib()
    match = find_episodes(source, episode_id, split=split)
    scan = match.entries[0].get("scan")
    if not isinstance(scan, str):
        raise InputError(f"{match.file}: {match.id_field} {episode_id}: field 'scan' is missing")
    store = ConnectivityStore(connectivity)
    graph = store.graph(scan)
    check_connectivity(Split(match.split, match.file, [], match.manifest), store)
    try:
        data = draw_episodes(match.entries, graph, fmt=fmt, size=size, split=match.split,
                             id_field=match.id_field)
    except InputError as err:
        raise InputError(f"{match.file}: {err}") from err
    write_atomic(out, data)
    return RenderResult(
        out, fmt, match.split, match.file, match.by, match.id_field,
        tuple(e.get(match.id_field) for e in match.entries), scan,
    )


# --- dataset histograms -------------------------------------------------------------------------


@dataclass(frozen=True)
class PlotReport:
    """The files :func:`plot_stats` wrote, and the splits it skipped (no perturbed episode)."""

    directory: Path
    files: tuple[Path, ...]
    skipped: tuple[str, ...]

    def summary(self) -> str:
        """One line for stderr, e.g. ``Wrote 6 plots to figs (skipped test: no episodes)``."""
        text = f"Wrote {len(self.files)} plots to {self.directory}"
        if self.skipped:
            text += f" (skipped {', '.join(self.skipped)}: no perturbed episodes)"
        return text


def _bars(fig, counts: dict, width: float, discrete: bool, title: str, xlabel: str,
          ylabel: str, color: str) -> None:
    """A histogram from ``{bin: count}``: bins centred on integers, or left edges ``width``
    wide; each bar labelled with its count when there are few."""
    from matplotlib.ticker import MaxNLocator

    ax = fig.subplots()
    xs = sorted(counts)
    ys = [counts[x] for x in xs]
    bars = ax.bar(xs, ys, width=0.8 * width if discrete else width,
                  align="center" if discrete else "edge", color=color, edgecolor="white",
                  linewidth=0.5)
    if len(xs) <= 30:
        ax.bar_label(bars, labels=[str(y) if y else "" for y in ys], fontsize=7, padding=2)
    if discrete:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(title, loc="left")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.margins(y=0.12)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)


def _metre_bins(values: list[float]) -> tuple[dict, float]:
    """``({left edge: count}, width)``: bins ``[k w, (k+1) w)`` of a round width ``w`` (1 m, or
    wider so that there are at most 40); nonempty bins only.

    >>> _metre_bins([-0.004, 0.3, 2.5, 2.9])
    ({-1.0: 1, 0.0: 1, 2.0: 2}, 1.0)
    """
    span = max(values) - min(values)
    width = next((w for w in (1.0, 2.0, 5.0, 10.0, 20.0, 50.0) if span / w <= 40), 100.0)
    counts: dict = {}
    for v in values:
        edge = math.floor(v / width + 1e-9) * width
        counts[float(edge)] = counts.get(float(edge), 0) + 1
    return dict(sorted(counts.items())), width


def plot_stats(
    directory: str | os.PathLike, out_dir: str | os.PathLike, *, stats: dict | None = None
) -> PlotReport:
    """PNG histograms per split of a dataset: :data:`PLOTS`, as ``{split}_{plot}.png``.

    ``deletable_steps``: deletable steps per perturbable path (Table 2's ``k``);
    ``extra_metres``: extra length of the perturbation-aware path over the original
    (``distance - original_distance``), in 1 m bins; ``extra_steps``: extra viewpoints
    (``len(path) - len(original_path)``). Definitions as :mod:`pp_r2r.stats`.

    Parameters
    ----------
    directory : path
        A dataset directory.
    out_dir : path
        Folder for the PNGs (made if missing). Every figure is drawn before any is written,
        each through a temporary file.
    stats : dict, optional
        :func:`pp_r2r.stats.dataset_stats` of ``directory``, if already computed.

    Returns
    -------
    PlotReport
        Splits without perturbed episodes (a test split) get no plots and are listed as skipped.
    """
    from pp_r2r.io.jsonio import read_entries
    from pp_r2r.stats import dataset_stats

    directory = Path(directory)
    if stats is None:
        stats = dataset_stats(directory)
    matplotlib = require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figures: list[tuple[Path, bytes]] = []
    skipped = []
    out_dir = Path(out_dir)
    for s in stats["splits"]:
        name = s["name"]
        t2 = s["table2"]
        if not t2["paths"]:
            skipped.append(name)
            continue
        episodes = read_entries(directory / s["file"])
        extra = [e["distance"] - e["original_distance"] for e in episodes]
        d = s["detours"]
        metres, width = _metre_bins(extra)
        panels = {
            "deletable_steps": (
                {h["value"]: h["count"] for h in t2["histogram"]}, 1, True,
                f"{name}: deletable steps per perturbable path "
                f"({t2['paths']} paths, mean {t2['deletable_steps']['mean']:.2f})",
                "deletable steps k", "paths", _BLUE,
            ),
            "extra_metres": (
                metres, width, False,
                f"{name}: extra length of the perturbation-aware path "
                f"({len(extra)} episodes, mean {d['extra_metres']['mean']:.2f} m, "
                f"bins of {width:g} m)",
                "distance - original_distance (m)", "episodes", _ORANGE,
            ),
            "extra_steps": (
                {h["value"]: h["count"] for h in d["extra_steps_histogram"]}, 1, True,
                f"{name}: extra viewpoints of the perturbation-aware path "
                f"({d['episodes']} episodes, mean {d['extra_steps']['mean']:.2f})",
                "len(path) - len(original_path)", "episodes", _VERMILLION,
            ),
        }
        for plot in PLOTS:
            counts, bin_width, discrete, title, xlabel, ylabel, color = panels[plot]
            with matplotlib.rc_context(_RC):
                fig = Figure(figsize=(PLOT_SIZE[0] / _DPI, PLOT_SIZE[1] / _DPI), dpi=_DPI,
                             layout="constrained")
                FigureCanvasAgg(fig)
                _bars(fig, counts, bin_width, discrete, title, xlabel, ylabel, color)
                figures.append((out_dir / f"{name}_{plot}.png", _save(fig, "png")))
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create {out_dir}: {err}") from err
    for path, data in figures:
        write_atomic(path, data)
    return PlotReport(out_dir, tuple(p for p, _ in figures), tuple(skipped))
