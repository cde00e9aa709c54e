"""``pp_r2r.render``, ``pp-r2r render`` and ``pp-r2r stats --plot`` on the house scan of
``conftest.py`` (unit grid, metres), built with ``--radius none`` and ``--deletions K`` for
``K`` = 1 and 2 (one deletion is the case ``K = 1`` of the same code), in the default path view
unless a test says ``--view floor`` (the drawing of the recorded reference outputs)::

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

Path 1 = a b c d. With one deletion, episode 1000000001000 deletes step 0 (a, b): the detour is
a e f b, which rejoins at b (index 1); episode 1000000001001 deletes step 1 (b, c): b f g c to c
(index 2); (c, d) is a bridge. With two deletions its only pair is {0, 1}, the episode
1000001000000 (set rank 0, ``new_id(1, (0, 1))``); without (a, b) and (b, c):

* ``rejoin`` and ``local-detour``: a-e-f-b to b (index 1), then b-f-g-c to c (index 2);
* ``replan``: a-e-f-g-c-d to the goal, one detour.

Path 4 = e f b c has three pairs, {0, 1}, {0, 2}, {1, 2} (ranks 0, 1, 2). For {0, 1}, without
(e, f) and (f, b): ``rejoin`` goes e-a-b to b (index 2), the nearest of f (5 m: e-a-b-c-g-f),
b (2 m) and c (3 m), passing the cut at step 1: one detour. ``local-detour`` must reach f:
e-a-b-c-g-f, then from f must reach b: f-g-c-b; two detours.
"""

from __future__ import annotations

import os
import re
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan
from pp_r2r.cli import cli
from pp_r2r.core.ids import new_id
from pp_r2r.errors import InputError
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.render import draw_episodes, find_episodes, floor_labels
from pp_r2r.render.labels import Box, Disc, place_labels

SVG = "{http://www.w3.org/2000/svg}"
EPISODE = "1000000001000"
BLUE, VERMILLION, ORANGE = (0x00, 0x72, 0xB2), (0xD5, 0x5E, 0x00), (0xE6, 0x9F, 0x00)


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture
def house(tmp_path):
    """``build(deletions=1, policy="rejoin") -> dataset directory``, with ``.conn`` (the
    connectivity folder) and ``.train`` (the R2R train file: paths 1-4; val_seen holds 7)."""
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    train = write_json(tmp_path / "R2R_train.json", [
        house_entry(1, ["a", "b", "c", "d"]),
        house_entry(2, ["e", "f", "g"]),
        house_entry(3, ["d", "t"]),  # only a bridge: not perturbable
        house_entry(4, ["e", "f", "b", "c"]),
    ])
    val = write_json(tmp_path / "R2R_val_seen.json", [house_entry(7, ["f", "b", "c"])])
    built: dict = {}

    def build(deletions: int = 1, policy: str = "rejoin") -> Path:
        if (deletions, policy) not in built:
            out = tmp_path / f"k{deletions}-{policy}"
            r = run("build", "--connectivity", conn, train, val, "--radius", "none",
                    "--deletions", deletions, "--gt-policy", policy, "--out", out, "-q")
            assert r.exit_code == 0, r.output
            built[deletions, policy] = Path(r.stdout.strip())
        return built[deletions, policy]

    build.conn, build.train = conn, train
    return build


def svg_elements(path: Path) -> dict:
    """``{id: element}`` of every element of an SVG file that has an id."""
    root = ET.parse(path).getroot()
    return {e.get("id"): e for e in root.iter() if e.get("id")}


def polyline(group) -> list[tuple[float, float]]:
    """The vertices of the first ``<path>`` of a group (``M x y L x y ...``)."""
    d = group.find(f"{SVG}path").get("d")
    nums = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", d)]
    return list(zip(nums[::2], nums[1::2]))


def marker_positions(group) -> list[tuple[float, float]]:
    return [(float(u.get("x")), float(u.get("y"))) for u in group.iter(f"{SVG}use")]


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def path_box(group) -> tuple[float, float, float, float]:
    """``(x0, y0, x1, y1)`` of every vertex and control point of the first path in a group."""
    d = next(group.iter(f"{SVG}path")).get("d")
    nums = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", d)]
    return min(nums[::2]), min(nums[1::2]), max(nums[::2]), max(nums[1::2])


def axes_box(el: dict) -> tuple[float, float, float, float]:
    """The first axes' rectangle in SVG units."""
    return path_box(el["axes_1"])


def label_boxes(el: dict) -> dict:
    """``{first index: white box}`` of each viewpoint number of the path view."""
    return {int(k.rsplit("-", 1)[1]): path_box(g) for k, g in el.items()
            if re.fullmatch(r"viewpoint-label-\d+", k)}


def assert_apart(labels: dict, vertices, frame) -> None:
    """No two labels meet, none covers a vertex of the path, all lie inside ``frame``."""
    boxes = list(labels.values())
    for i, (a0, b0, a1, b1) in enumerate(boxes):
        for c0, d0, c1, d1 in boxes[i + 1:]:
            assert a1 <= c0 or c1 <= a0 or b1 <= d0 or d1 <= b0, (boxes[i], (c0, d0, c1, d1))
        for x, y in vertices:
            assert not (a0 < x < a1 and b0 < y < b1), ((x, y), boxes[i])
        assert frame[0] <= a0 and a1 <= frame[2] and frame[1] <= b0 and b1 <= frame[3]


def metres_across(el: dict, G, orig: list[str]) -> float:
    """The width of the first axes in metres, by the scale of the original path's vertices."""
    import math

    pts = polyline(el["original-path"])
    svg = math.dist(pts[0], pts[-1])
    metres = math.dist(G.nodes[orig[0]]["position"][:2], G.nodes[orig[-1]]["position"][:2])
    x0, _, x1, _ = axes_box(el)
    return (x1 - x0) * metres / svg


def has_colours(png: Path, *colours) -> None:
    """Each of ``colours`` (RGB bytes) covers more than 20 pixels of ``png``."""
    import matplotlib.image

    rgb = matplotlib.image.imread(png)[..., :3]
    for colour in colours:
        target = [c / 255 for c in colour]
        assert (abs(rgb - target).max(axis=-1) < 0.02).sum() > 20, colour


def mark(base: str, i: int, k: int, panel: str = "") -> str:
    """The SVG id of mark ``i`` of a panel with ``k`` deleted edges (indexed when ``k > 1``)."""
    return f"{base}-{i}{panel}" if k > 1 else f"{base}{panel}"


class Map:
    """Metres to SVG units, fixed by the original path's first two vertices: one scale (equal
    aspect), y pointing down."""

    def __init__(self, orig, first: str, second: str):
        (X0, Y0), (X1, Y1) = orig[0], orig[1]
        (x0, y0), (x1, y1) = HOUSE[first], HOUSE[second]
        self.origin, self.at = (X0, Y0), (x0, y0)
        self.s = (X1 - X0) / (x1 - x0) if x1 != x0 else (Y0 - Y1) / (y1 - y0)
        assert self.s > 0

    def __call__(self, node: str) -> tuple[float, float]:
        x, y = HOUSE[node]
        return (self.origin[0] + self.s * (x - self.at[0]),
                self.origin[1] - self.s * (y - self.at[1]))

    def close(self, points, nodes):
        assert len(points) == len(nodes), (points, nodes)
        for p, n in zip(points, nodes):
            assert p == pytest.approx(self(n), abs=0.01), n

    def midpoint(self, u: str, v: str):
        return tuple((p + q) / 2 for p, q in zip(self(u), self(v)))


# --- every deleted edge, detour and rejoin node at its coordinates -----------------------------

PATH1 = [
    # K, policy, episode, deleted edges, detours, rejoin nodes, title lines
    (1, "rejoin", 1000000001000, ["ab"], ["aefb"], ["b"], [
        "path_id 1000000001000: step 0 deleted (viewpoints 0-1)",
        "perturbation-aware path: 6 viewpoints, 5.00 m (+2.00 m)",
        "detour 3.00 m, rejoins at viewpoint 1"]),
    *((2, policy, new_id(1, (0, 1)), ["ab", "bc"], ["aefb", "bfgc"], ["b", "c"], [
        f"path_id 1000001000000: steps 0, 1 deleted (viewpoints 0-1, 1-2) · K = 2, policy "
        f"{policy}",
        "perturbation-aware path: 8 viewpoints, 7.00 m (+4.00 m)",
        "2 detours (3.00 m, 3.00 m), rejoining at viewpoints 1, 2"])
      for policy in ("rejoin", "local-detour")),
    (2, "replan", new_id(1, (0, 1)), ["ab", "bc"], ["aefgcd"], ["d"], [
        "path_id 1000001000000: steps 0, 1 deleted (viewpoints 0-1, 1-2) · K = 2, policy replan",
        "perturbation-aware path: 6 viewpoints, 5.00 m (+2.00 m)",
        "1 detour (5.00 m), rejoining at viewpoint 3"]),
]


@pytest.mark.parametrize("k, policy, episode, edges, detours, rejoins, lines", PATH1)
def test_svg_holds_every_mark_at_its_coordinates(house, tmp_path, k, policy, episode, edges,
                                                 detours, rejoins, lines):
    dataset = house(k, policy)
    out = tmp_path / "episode.svg"
    result = run("render", dataset, "--id", episode, "-o", out, "--connectivity", house.conn)
    assert result.exit_code == 0, result.output
    assert result.stdout == f"{out}\n"
    assert result.stderr == (
        f"path_id {episode}: episode in split train (R2R_train.json), scan house\n"
    )
    el = svg_elements(out)
    m = Map(polyline(el["original-path"]), "a", "b")
    m.close(polyline(el["original-path"]), "abcd")
    for i, edge in enumerate(edges):
        m.close(polyline(el[mark("deleted-edge", i, k)]), edge)
        (mid,) = marker_positions(el[mark("deleted-edge-marker", i, k)])
        assert mid == pytest.approx(m.midpoint(*edge), abs=0.01)
    for i, (detour, node) in enumerate(zip(detours, rejoins)):
        m.close(polyline(el[mark("detour", i, k)]), detour)
        m.close(marker_positions(el[mark("rejoin-node", i, k)]), node)
    m.close(marker_positions(el["start"]), "a")
    m.close(marker_positions(el["goal"]), "d")
    assert {"navigation-graph", "viewpoints", "scale-bar", "legend"} <= set(el)
    assert "other-floors-viewpoints" not in el  # one floor
    # no mark beyond those: the other form's ids are not used, nor a further index
    assert mark("detour", len(detours), 2) not in el and "deleted-edge-2" not in el
    assert mark("rejoin-node", len(rejoins), 2) not in el
    assert not ({"deleted-edge", "detour", "rejoin-node"} if k > 1 else
                {"deleted-edge-0", "detour-0", "rejoin-node-0"}) & set(el)
    text = out.read_text()
    assert "scan house · split train · original path 1: 4 viewpoints, 3.00 m" in text
    for line in lines:
        assert line in text, line
    if k == 1:
        assert "deleted edges (K" not in text and "detours (policy" not in text
    else:
        assert "deleted edges (K = 2)" in text and f"detours (policy {policy})" in text


@pytest.mark.parametrize("policy, detours, rejoins", [
    ("rejoin", ["eab"], ["b"]),
    ("local-detour", ["eabcgf", "fgcb"], ["f", "b"]),
])
def test_a_detour_that_passes_a_later_cut(house, tmp_path, policy, detours, rejoins):
    out = tmp_path / "p4.svg"
    r = run("render", house(2, policy), "--id", new_id(4, (0, 1)), "-o", out, "--connectivity",
            house.conn)
    assert r.exit_code == 0, r.output
    el = svg_elements(out)
    m = Map(polyline(el["original-path"]), "e", "f")
    m.close(polyline(el["deleted-edge-0"]), "ef")
    m.close(polyline(el["deleted-edge-1"]), "fb")
    for i, (d, node) in enumerate(zip(detours, rejoins)):
        m.close(polyline(el[f"detour-{i}"]), d)
        m.close(marker_positions(el[f"rejoin-node-{i}"]), node)
    assert f"detour-{len(detours)}" not in el


def test_one_deletion_title_names_a_policy_other_than_rejoin(tmp_path):
    """The paper's rejoin goes unsaid (titles as before policies existed); another is named."""
    from pp_r2r.render.marks import check_entry, titles

    write_scan(tmp_path, "house", HOUSE, HOUSE_EDGES)
    G = ConnectivityStore(tmp_path).graph("house")
    base = house_entry(1000000001000, ["a", "e", "f", "b", "c"], original_path=["a", "b", "c"],
                       original_path_id=1, original_distance=2.0)
    pert = {"step": 0, "deleted_edge": ["a", "b"], "rejoin_index": 1, "rejoin_node": "b",
            "detour": ["a", "e", "f", "b"], "detour_length": 3.0, "radius": None,
            "nearest_alternative": 1.0}
    first = {}
    for q in ("rejoin", "local-detour"):
        entry = {**base, "perturbation": {**pert, "policy": q}}
        first[q] = titles("train", [check_entry(entry, "e", G)], G, "path_id")[1][0]
    assert first["rejoin"].split("\n")[0] == (
        "path_id 1000000001000: step 0 deleted (viewpoints 0-1)")
    assert first["local-detour"].split("\n")[0] == (
        "path_id 1000000001000: step 0 deleted (viewpoints 0-1) · policy local-detour")


# --- formats, sizes, determinism -----------------------------------------------------------------


def test_png_has_the_requested_size_and_is_not_blank(house, tmp_path):
    import matplotlib.image

    out = tmp_path / "episode.png"
    result = run("render", house(), "--id", EPISODE, "-o", out, "--connectivity", house.conn,
                 "--size", "640x480")
    assert result.exit_code == 0, result.output
    assert png_size(out.read_bytes()) == (640, 480)
    pixels = matplotlib.image.imread(out)
    assert pixels.shape[:2] == (480, 640)
    assert (pixels[..., :3] < 0.9).any(axis=-1).mean() > 0.01  # a fair share of ink
    has_colours(out, BLUE, VERMILLION)  # the original path and the deleted edge


@pytest.mark.slow  # seconds of drawing: make test-fast leaves it out
@pytest.mark.parametrize("k, episode, size", [(1, EPISODE, "500x400"), (2, "4", "1500x500")])
@pytest.mark.parametrize("suffix", ["png", "svg"])
def test_two_renders_are_byte_identical_and_carry_no_version_or_date(house, tmp_path, k,
                                                                     episode, size, suffix):
    dataset = house(k, "local-detour")
    files = [tmp_path / f"{n}.{suffix}" for n in (1, 2)]
    for f in files:
        assert run("render", dataset, "--id", episode, "-o", f, "--connectivity", house.conn,
                   "--size", size, "-q").exit_code == 0
    a, b = (f.read_bytes() for f in files)
    assert a == b
    assert b"Software" not in a and b"atplotlib v" not in a and b"<dc:date>" not in a
    assert not list(tmp_path.glob(".*incomplete"))


@pytest.mark.slow  # make test-fast leaves it out
def test_renders_in_separate_processes_are_byte_identical(house, tmp_path):
    """No output depends on the process: set order (hash seeds), fonts or time."""
    dataset = house()
    outs = []
    for seed in ("1", "2"):
        out = tmp_path / f"seed{seed}.svg"
        done = subprocess.run(
            [sys.executable, "-m", "pp_r2r", "render", dataset, "--id", "1", "-o", out,
             "--connectivity", house.conn, "-q"],
            capture_output=True, text=True, env={**os.environ, "PYTHONHASHSEED": seed},
            cwd=Path(__file__).resolve().parents[1],
        )
        assert done.returncode == 0, done.stderr
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


@pytest.mark.slow  # seconds of drawing: make test-fast leaves it out
def test_pdf_is_deterministic_and_as_large_as_asked(house, tmp_path):
    files = [tmp_path / f"{n}.pdf" for n in (1, 2)]
    for f in files:
        r = run("render", house(), "--id", EPISODE, "-o", f, "--connectivity", house.conn,
                "--size", "900x1000", "-q")
        assert r.exit_code == 0, r.output
    a, b = (f.read_bytes() for f in files)
    assert a == b and a.startswith(b"%PDF-")
    assert b"/CreationDate" not in a and b"/Producer" not in a and b"atplotlib" not in a
    assert b"/MediaBox [ 0 0 648 720 ]" in a  # 900 x 1000 pixels at 100 per inch, in points
    assert b"/FontFile2" in a  # the font embedded as TrueType (pdf.fonttype 42)


# --- the two views, and the path view's numbers ---------------------------------------------------


@pytest.mark.slow  # seconds of drawing: make test-fast leaves it out
def test_path_view_fits_the_path_and_floor_view_the_floor(tmp_path):
    """A room 50 m away: the floor view spans it, the path view the 3 x 1 m path and 1 m
    more each way."""
    pos = dict(HOUSE, u=(40, 30), w=(50, 40))
    write_scan(tmp_path, "house", pos, [*HOUSE_EDGES, ("t", "u"), ("u", "w")])
    G = ConnectivityStore(tmp_path).graph("house")
    svgs = {}
    for view in ("path", "floor"):
        svgs[view] = tmp_path / f"{view}.svg"
        svgs[view].write_bytes(draw_episodes([ONE], G, fmt="svg", view=view))
    path, floor = svg_elements(svgs["path"]), svg_elements(svgs["floor"])
    assert metres_across(floor, G, ONE["original_path"]) > 50
    # the box -1.5 .. 4.5 by -3.5 .. 2.5 m, its shorter side in the panel widened to fill it:
    # 6 m one way, at least 6 m the other, centred on the paths (1.5 m wide, 0.5 m high)
    m = Map(polyline(path["original-path"]), "a", "b")
    x0, y0, x1, y1 = axes_box(path)
    wide, high = (x1 - x0) / m.s, (y1 - y0) / m.s
    assert min(wide, high) == pytest.approx(6, abs=0.01) and max(wide, high) >= 6
    assert (m("a")[0] + m("d")[0]) / 2 == pytest.approx((x0 + x1) / 2, abs=0.01)
    assert (m("a")[1] + m("e")[1]) / 2 == pytest.approx((y0 + y1) / 2, abs=0.01)
    assert "viewpoint-label-0" in path and "viewpoint-label-0" not in floor
    with pytest.raises(ValueError, match="unknown view 'scan'"):
        draw_episodes([ONE], G, view="scan")


def test_path_view_numbers_every_viewpoint_apart(tmp_path):
    """A path through viewpoints 0.3 m apart that comes back to one: each viewpoint gets one
    number (``1, 3`` for the revisited one), and no number covers another or a viewpoint."""
    pos = {"a": (0, 0), "b": (0.3, 0.1), "c": (0.6, 0), "d": (0.9, 0.1), "e": (1.2, 0),
           "f": (0.3, -0.3), "g": (0.6, -0.3)}
    edges = [("a", "b"), ("b", "c"), ("c", "d"), ("d", "e"), ("b", "f"), ("f", "g"), ("g", "c")]
    write_scan(tmp_path, "tight", pos, edges)
    G = ConnectivityStore(tmp_path).graph("tight")
    entry = {"scan": "tight", "path_id": 1, "path": ["a", "b", "c", "b", "f", "g", "c", "d",
                                                      "e"]}
    svg = tmp_path / "tight.svg"
    svg.write_bytes(draw_episodes([entry], G, fmt="svg", size=(500, 400)))
    el = svg_elements(svg)
    labels = label_boxes(el)
    assert sorted(labels) == [0, 1, 2, 4, 5, 7, 8]  # b at 1 and 3, c at 2 and 6
    text = svg.read_text()
    assert ">1, 3<" in text and ">2, 6<" in text
    assert_apart(labels, polyline(el["original-path"]), axes_box(el))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 9), st.integers(0, 9)), min_size=1, max_size=30,
                unique=True),
       st.lists(st.tuples(st.floats(4, 30), st.floats(4, 12)), min_size=30, max_size=30))
def test_labels_of_viewpoints_far_apart_go_north_east(cells, sizes):
    """Viewpoints 60 pixels apart on a grid, labels at most 30 x 12: each label goes next to
    its viewpoint, north-east, and none meets another or a viewpoint's mark."""
    anchors = [(60.0 * i + 30, 60.0 * j + 30) for i, j in cells]
    marks = [Disc(x, y, 5) for x, y in anchors]
    frame = Box(0, 0, 610, 610)  # room for the last column's labels
    spots = place_labels(anchors, sizes[:len(anchors)], marks, frame)
    for (box, ring), (x, y), (w, h) in zip(spots, anchors, sizes):
        assert ring == 1
        d = 5 / 2 ** 0.5 + 1  # the corner of the box just outside the mark
        assert (box.x0, box.y0) == pytest.approx((x + d, y + d))
        assert (box.x1 - box.x0, box.y1 - box.y0) == pytest.approx((w, h))
        assert box.inside(frame) and not any(m.meets(box) for m in marks)
    boxes = [b for b, _ in spots]
    assert not any(a.meets(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 200), st.floats(0, 200)), min_size=1, max_size=25),
       st.floats(2, 20))
def test_a_label_meets_another_only_where_every_spot_is_taken(anchors, size):
    """However crowded, a label is placed over another label or a mark only when every one of
    its spots is covered or outside the frame (checked against the spots ``place_labels``
    tries, each ring out to the fourth)."""
    from pp_r2r.render.labels import _RINGS, _SPOTS, _spot

    frame = Box(0, 0, 200, 200)
    marks = [Disc(x, y, 3) for x, y in anchors]
    spots = place_labels(anchors, [(size, size)] * len(anchors), marks, frame)
    for i, ((box, ring), (x, y)) in enumerate(zip(spots, anchors)):
        before = [b for b, _ in spots[:i]]

        def clear(b):
            return b.inside(frame) and not any(m.meets(b) for m in marks) and not any(
                p.meets(b) for p in before)

        if not clear(box):
            first = max(4.0, 3 / 2 ** 0.5 + 1)
            assert not any(clear(_spot(x, y, size, size, ux, uy, first + (r - 1) * 7.0))
                           for r in range(1, _RINGS + 1) for ux, uy in _SPOTS)


@pytest.mark.slow  # seconds of drawing: make test-fast leaves it out
def test_several_panels_report_progress_one_step_each_and_one_to_write(house, tmp_path):
    G = ConnectivityStore(house.conn).graph("house")
    seen = []

    def progress(steps, label):
        seen.append((label, list(steps)))
        return iter(seen[-1][1])

    entries = find_episodes(house(), 1).entries
    draw_episodes(entries, G, fmt="svg", progress=progress)
    assert seen == [("drawing", [0, 1, 2])]
    draw_episodes(entries[:1], G, fmt="svg", progress=progress)  # one panel: no bar
    assert len(seen) == 1


@pytest.mark.slow  # a process on a pseudo-terminal: make test-fast leaves it out
@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
@pytest.mark.parametrize("quiet", [False, True])
def test_a_bar_on_a_terminal_unless_quiet(house, tmp_path, quiet):
    import pty

    out = tmp_path / "panels.png"
    master, slave = pty.openpty()
    import fcntl
    import termios

    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # 100 columns
    done = subprocess.run(
        [sys.executable, "-m", "pp_r2r", "render", house(), "--id", "1", "-o", out,
         "--connectivity", house.conn, *(["-q"] if quiet else [])],
        stdout=subprocess.PIPE, stderr=slave, cwd=Path(__file__).resolve().parents[1])
    os.close(slave)
    seen = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:  # the terminal closed
            break
        if not chunk:
            break
        seen += chunk
    os.close(master)
    assert done.returncode == 0
    # tqdm draws the bar when it starts (0/3), then at most every 0.1 s: how far it is seen
    # to get depends on the machine's speed, that it is drawn does not
    assert (b"drawing" in seen and b"/3" in seen) != quiet
    assert (b"2 episodes of path" in seen) != quiet


# --- ids, splits, entries ------------------------------------------------------------------------


PANELS = [
    # K, original id, the panels' (deleted edges, detours), their words
    (1, 1, [(["ab"], ["aefb"]), (["bc"], ["bfgc"])], ["step 0 deleted", "step 1 deleted"]),
    # {0, 1}: e-a-b; {0, 2}: e-a-b to b, then b-f-g-c; {1, 2}: f-g-c to c (the nearest of b,
    # 3 m, and c, 2 m), passing the cut at step 2
    (2, 4, [(["ef", "fb"], ["eab"]), (["ef", "bc"], ["eab", "bfgc"]), (["fb", "bc"], ["fgc"])],
     ["steps 0, 1 deleted", "steps 0, 2 deleted", "steps 1, 2 deleted"]),
]


@pytest.mark.slow  # seconds of drawing: make test-fast leaves it out
@pytest.mark.parametrize("k, original, panels, words", PANELS)
def test_original_id_gives_one_panel_per_perturbation_in_step_order(house, tmp_path, k,
                                                                    original, panels, words):
    dataset = house(k)
    match = find_episodes(dataset, original)
    assert match.by == "original"
    steps = [[0], [1]] if k == 1 else [[0, 1], [0, 2], [1, 2]]
    form = (lambda p: [p["step"]]) if k == 1 else (lambda p: p["steps"])
    assert [form(e["perturbation"]) for e in match.entries] == steps
    out = tmp_path / "panels.svg"
    r = run("render", dataset, "--id", original, "-o", out, "--connectivity", house.conn)
    assert r.exit_code == 0, r.output
    assert r.stderr == (f"path_id {original}: {len(panels)} episodes of path in split train "
                        "(R2R_train.json), scan house\n")
    el = svg_elements(out)
    # the index of the edge (several deleted edges), then the panel's number:
    # deleted-edge-1-3 is edge 1 of panel 3
    orig = "abcd" if original == 1 else "efbc"
    for n, (edges, detours) in enumerate(panels, 1):
        m = Map(polyline(el[f"original-path-{n}"]), orig[0], orig[1])
        for i, edge in enumerate(edges):
            m.close(polyline(el[mark("deleted-edge", i, k, f"-{n}")]), edge)
        for i, d in enumerate(detours):
            m.close(polyline(el[mark("detour", i, k, f"-{n}")]), d)
        assert mark("detour", len(detours), 2, f"-{n}") not in el
    assert mark("deleted-edge", 0, k, f"-{len(panels) + 1}") not in el
    assert mark("deleted-edge", 0, 3 - k) not in el and "deleted-edge" not in el
    text = out.read_text()
    for w in words:
        assert w in text


@pytest.mark.slow  # seconds of drawing: make test-fast leaves it out
@pytest.mark.parametrize("view, size", [
    # two panels side by side, each 900 wide and as high as the house's 5.5 x 2.5 m floor view
    # (with 0.75 m of padding) asks, plus 160 pixels: 900 * 2.5 / 5.5 + 160 = 569
    ("floor", (1800, 569)),
    # the path view of both panels' paths (a b c d, a e f b, b f g c: 3 x 1 m) is 6 x 6 m
    ("path", (1800, 1000)),
])
def test_panels_tile_and_size_follows_the_view(house, tmp_path, view, size):
    png = tmp_path / "path1.png"
    assert run("render", house(), "--id", "1", "-o", png, "--connectivity", house.conn,
               "--view", view).exit_code == 0
    assert png_size(png.read_bytes()) == size


def test_find_episodes_by_id_and_by_original_id(house):
    dataset = house()
    m = find_episodes(dataset, EPISODE)
    assert (m.split, m.by, [e["path_id"] for e in m.entries]) == ("train", "id", [1000000001000])
    m = find_episodes(dataset, 2)
    assert m.by == "original"
    assert [e["perturbation"]["step"] for e in m.entries] == [0, 1]
    m = find_episodes(dataset, "7", split="val_seen")
    assert m.split == "val_seen" and m.file.name == "R2R_val_seen.json"


def test_plain_r2r_entry_renders_from_a_split_file(house, tmp_path):
    out = tmp_path / "plain.svg"
    result = run("render", house.train, "--id", "1", "-o", out, "--connectivity", house.conn)
    assert result.exit_code == 0, result.output
    el = svg_elements(out)
    assert len(polyline(el["original-path"])) == 4
    assert not {"deleted-edge", "detour", "rejoin-node", "deleted-edge-0"} & set(el)
    assert "R2R, no perturbation" in out.read_text()


def test_default_output_name_is_the_id(house, tmp_path, monkeypatch):
    dataset = house()
    monkeypatch.chdir(tmp_path)
    result = run("render", dataset, "--id", EPISODE, "--connectivity", house.conn, "-q")
    assert result.exit_code == 0 and result.stderr == ""
    assert result.stdout == f"{EPISODE}.png\n"
    # the path view of a b c d and its detour a e f b, 3 x 1 m: at least 4 m a side, plus
    # max(1 m, 15 % of 4 m) each way, 6 x 6 m: as high as wide, within 400-1000 pixels
    assert png_size((tmp_path / f"{EPISODE}.png").read_bytes()) == (900, 1000)


def test_demo_dataset_needs_no_connectivity(tmp_path):
    result = run("build", "--out", tmp_path, "-q")
    dataset = result.stdout.strip()
    out = tmp_path / "demo.png"
    result = run("render", dataset, "--id", "1000000006000", "-o", out)
    assert result.exit_code == 0, result.output
    assert "scan demoOffice3" in result.stderr and out.is_file()


# --- errors ---------------------------------------------------------------------------------------


def test_unknown_id_is_exit_1_naming_what_was_searched(house, tmp_path):
    dataset = house()
    result = run("render", dataset, "--id", "999", "-o", tmp_path / "x.png",
                 "--connectivity", house.conn)
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {dataset}: no entry has path_id or original_path_id 999 "
        "(searched R2R_train.json, R2R_val_seen.json)\n"
    )
    assert not list(tmp_path.glob("x.png*")) and not list(tmp_path.glob(".x.png*"))


@pytest.mark.parametrize("k", [1, 2])
def test_path_without_deletable_step_says_why(house, tmp_path, k):
    dataset = house(k)
    result = run("render", dataset, "--id", "3", "-o", tmp_path / "x.png", "--connectivity",
                 house.conn)
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {dataset}: path 3 of split train has no deletable step (goal_unreachable; "
        "see deletable_edges/R2R_train.json), so the dataset holds no episode of it - render "
        "it from the input R2R file instead\n"
    )


@pytest.mark.slow  # seconds of drawing: make test-fast leaves it out
def test_id_in_several_splits_needs_split(tmp_path):
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    files = [write_json(tmp_path / f"R2R_{s}.json", [house_entry(1, ["a", "b", "c", "d"])])
             for s in ("train", "val_seen")]
    dataset = run("build", "--connectivity", conn, *files, "--radius", "none", "--out",
                  tmp_path / "out", "-q").stdout.strip()
    result = run("render", dataset, "--id", "1", "-o", tmp_path / "x.png", "--connectivity", conn)
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {dataset}: path_id 1 is in several splits (train (R2R_train.json), "
        "val_seen (R2R_val_seen.json)) - pass --split NAME\n"
    )
    result = run("render", dataset, "--id", "1", "-o", tmp_path / "x.png", "--connectivity", conn,
                 "--split", "val_seen", "-q")
    assert result.exit_code == 0, result.output


def test_connectivity_of_another_build_is_refused(house, tmp_path):
    dataset = house()
    other = tmp_path / "other"
    write_scan(other, "house", dict(HOUSE, t=(4, 0.5)), HOUSE_EDGES)
    result = run("render", dataset, "--id", EPISODE, "-o", tmp_path / "x.png",
                 "--connectivity", other)
    assert result.exit_code == 1
    assert result.stderr.startswith(
        f"Error: {other / 'house_connectivity.json'}: differs from the connectivity file the "
        "dataset was built with"
    )


@pytest.mark.parametrize(
    "args, message",
    [
        (["--size", "640"], "Invalid value for '--size': '640' is not WIDTHxHEIGHT in pixels"),
        (["--size", "50x50"], "Invalid value for '--size': '50x50': width and height must lie"),
        (["-o", "x.jpg"], "Invalid value for '-o' / '--out': 'x.jpg': the file name must end "
         "in .png, .svg or .pdf"),
        (["--view", "scan"], "Invalid value for '--view': 'scan' is not one of 'path', 'floor'"),
    ],
)
def test_bad_options_are_usage_errors(house, args, message):
    result = run("render", house(), "--id", EPISODE, "--connectivity", house.conn, *args)
    assert result.exit_code == 2
    assert message in result.stderr


def test_connectivity_is_found_or_required(house, tmp_path):
    """Without --connectivity the folder the build read is found by its SHA-256; moved away,
    one error says where it was looked for and what to do."""
    dataset = house()
    result = run("render", dataset, "--id", EPISODE, "-o", tmp_path / "found.svg", "-q")
    assert result.exit_code == 0, result.output
    Path(house.conn).rename(tmp_path / "moved")
    result = run("render", dataset, "--id", EPISODE)
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {dataset}: the connectivity graphs it was built from were not found (looked "
        "by SHA-256 in $PP_R2R_CONNECTIVITY, not set, in the folder the build recorded in its "
        "manifest and in the demo sample) - pass --connectivity DIR, or set "
        "PP_R2R_CONNECTIVITY=DIR\n"
    )


def test_missing_matplotlib_names_the_extra(house, tmp_path, monkeypatch):
    dataset = house()
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    result = run("render", dataset, "--id", EPISODE, "-o", tmp_path / "x.png",
                 "--connectivity", house.conn)
    assert result.exit_code == 1
    assert result.stderr == (
        "Error: figures need matplotlib, which is not installed - pip install -e '.[viz]' in "
        "the pp-r2r repository folder\n"
    )
    result = run("stats", dataset, "--plot", tmp_path / "plots")
    assert result.exit_code == 1 and "pip install -e '.[viz]'" in result.stderr
    assert result.stdout == "" and not (tmp_path / "plots").exists()


def test_the_package_imports_without_matplotlib():
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "import pp_r2r, pp_r2r.cli, pp_r2r.render, pp_r2r.stats, pp_r2r.builder\n"
        "print('ok')"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1])
    assert done.stdout == "ok\n", done.stderr


# Well-formed entries of both forms (they pass the entry schema and draw), and what breaking
# one field of each says: the schema's words for a type, a walk's for a viewpoint.
ONE = house_entry(
    1000000001000, ["a", "e", "f", "b", "c", "d"], original_path=["a", "b", "c", "d"],
    original_path_id=1, original_distance=3.0,
    perturbation={"step": 0, "deleted_edge": ["a", "b"], "rejoin_index": 1, "rejoin_node": "b",
                  "detour": ["a", "e", "f", "b"], "detour_length": 3.0, "radius": None,
                  "nearest_alternative": 1.0},
)
TWO = house_entry(
    1000001000000, ["a", "e", "f", "b", "f", "g", "c", "d"], original_path=["a", "b", "c", "d"],
    original_path_id=1, original_distance=3.0,
    perturbation={"steps": [0, 1], "deleted_edges": [["a", "b"], ["b", "c"]],
                  "nearest_alternatives": [1.0, 1.0], "radius": None, "policy": "rejoin",
                  "detours": [{"step": 0, "rejoin_index": 1, "rejoin_node": "b",
                               "path": ["a", "e", "f", "b"], "length": 3.0},
                              {"step": 1, "rejoin_index": 2, "rejoin_node": "c",
                               "path": ["b", "f", "g", "c"], "length": 3.0}]},
)
SCHEMA = r" \(see schemas/entry\.schema\.json; pp-r2r validate lists every problem\)$"
GRAPH = r" - pass the --connectivity folder the dataset was built from$"
TWO_DETOURS = TWO["perturbation"]["detours"]


@pytest.mark.parametrize("entry, change, message", [
    (ONE, {"deleted_edge": ["a", "zz"]},
     r"field 'perturbation\.deleted_edge\[1\]': zz is not a viewpoint of scan house" + GRAPH),
    (ONE, {"deleted_edge": ["a"]},
     r"field 'perturbation\.deleted_edge': \[\"a\"\] has less than 2 items"
     + SCHEMA),
    (ONE, {"detour": "aefb"}, r"field 'perturbation\.detour': \"aefb\" is not of type \"array\""
     + SCHEMA),
    (ONE, {"detour": ["a", "f", "b"]},
     r"field 'perturbation\.detour\[1\]': f is not a navigable neighbour of a in scan house"
     + GRAPH),
    (ONE, {"rejoin_node": "q"},
     r"field 'perturbation\.rejoin_node': q is not a viewpoint of scan house" + GRAPH),
    (ONE, {"rejoin_node": None}, r"field 'perturbation\.rejoin_node': null is not of type "
     r'"string"' + SCHEMA),
    (TWO, {"deleted_edges": [["a", "b"], ["b", "zz"]]},
     r"field 'perturbation\.deleted_edges\[1\]\[1\]': zz is not a viewpoint of scan house"
     + GRAPH),
    (TWO, {"deleted_edges": [["a", "b"], ["b", "c", "d"]]},
     r"field 'perturbation\.deleted_edges\[1\]': \[\"b\",\"c\",\"d\"\] has more than 2 items"
     + SCHEMA),
    (TWO, {"deleted_edges": []},
     r"field 'perturbation\.deleted_edges': \[\] has less than 2 items"
     + SCHEMA),
    (TWO, {"detours": [{"path": ["a", "e", "f", "b"]}]},
     r"field 'perturbation\.detours\[0\]': \"step\" is a required property" + SCHEMA),
    (TWO, {"detours": [TWO_DETOURS[0], dict(TWO_DETOURS[1], path=["b", "q"])]},
     r"field 'perturbation\.detours\[1\]\.path\[1\]': q is not a viewpoint of scan house"
     + GRAPH),
    (TWO, {"detours": [TWO_DETOURS[0], dict(TWO_DETOURS[1], rejoin_node="q")]},
     r"field 'perturbation\.detours\[1\]\.rejoin_node': q is not a viewpoint of scan house"
     + GRAPH),
])
def test_bad_entry_names_the_field(entry, change, message, tmp_path):
    write_scan(tmp_path, "house", HOUSE, HOUSE_EDGES)
    G = ConnectivityStore(tmp_path).graph("house")
    draw_episodes([entry], G, fmt="svg", size=(400, 300))  # the entry itself is fine
    bad = dict(entry, perturbation=dict(entry["perturbation"], **change))
    with pytest.raises(InputError, match=rf"^entry {entry['path_id']}: {message}"):
        draw_episodes([bad], G)


@pytest.mark.parametrize("entry, message", [
    ({"scan": "house", "path_id": 5, "path": ["a", "zz"]},
     r"^entry 5: field 'path\[1\]': zz is not a viewpoint of scan house" + GRAPH),
    ({"scan": "house", "path_id": 5, "path": ["a", "c"]},
     r"^entry 5: field 'path\[1\]': c is not a navigable neighbour of a in scan house" + GRAPH),
    ({"path_id": 5, "path": ["a", "b"]}, r"^entry 5: field 'scan' is missing or not a string$"),
    ({"scan": "house", "path_id": 5, "path": "ab"},
     r"^entry 5: field 'path' is missing or not a list of viewpoint ids$"),
    ({k: v for k, v in ONE.items() if k != "scan"},
     r"^entry 1000000001000: \"scan\" is a required property" + SCHEMA),
    (dict(ONE, original_path=["a", "c", "d"]),
     r"^entry 1000000001000: field 'original_path\[1\]': c is not a navigable neighbour of a"),
])
def test_bad_entry_outside_the_perturbation_names_the_field(entry, message, tmp_path):
    write_scan(tmp_path, "house", HOUSE, HOUSE_EDGES)
    G = ConnectivityStore(tmp_path).graph("house")
    with pytest.raises(InputError, match=message):
        draw_episodes([entry], G)


# --- floors ---------------------------------------------------------------------------------------


def test_floor_rule_on_a_staircase():
    # floor 0 around 1.5 m (with a sunken room at 1.1 m), three stair viewpoints, floor 1 at 4.5 m
    z = [1.5] * 6 + [1.1] * 3 + [2.3, 3.0, 3.7] + [4.5] * 6
    assert floor_labels(z) == [0] * 9 + [0, 0, 1] + [1] * 6
    assert floor_labels([]) == [] and floor_labels([2.0]) == [0]


def test_other_floors_are_faded(tmp_path):
    conn = tmp_path / "connectivity"
    pos = {"a": (0, 0, 1.5), "b": (1, 0, 1.5), "c": (2, 0, 1.5), "d": (2, 1, 1.6),
           "s": (2, 2, 3.0), "A": (0, 0, 4.5), "B": (1, 0, 4.5), "C": (2, 2, 4.5),
           "D": (0, 1, 4.4)}
    edges = [("a", "b"), ("b", "c"), ("c", "d"), ("d", "s"), ("s", "C"), ("C", "B"),
             ("B", "A"), ("A", "D")]
    write_scan(conn, "two", pos, edges)
    G = ConnectivityStore(conn).graph("two")
    svg = tmp_path / "f.svg"
    svg.write_bytes(draw_episodes([{"scan": "two", "path_id": 1, "path": ["a", "b", "c"]}],
                                  G, fmt="svg", size=(500, 400)))
    el = svg_elements(svg)
    assert {"other-floors-viewpoints", "other-floors-graph"} <= set(el)
    assert len(marker_positions(el["other-floors-viewpoints"])) == 4  # A, B, C, D
    assert len(marker_positions(el["viewpoints"])) == 5  # a, b, c, d and the stair s
    assert "the others faded" in svg.read_text()


# --- stats --plot ---------------------------------------------------------------------------------


@pytest.mark.slow  # seconds of drawing: make test-fast leaves it out
@pytest.mark.parametrize("k", [1, 2])
def test_stats_plot_writes_histograms_per_split(house, tmp_path, k):
    import matplotlib.image

    dataset = house(k)
    plots = tmp_path / "plots"
    result = run("stats", dataset, "--plot", plots, "--table", "2")
    assert result.exit_code == 0, result.output
    assert "Wrote 6 plots to" in result.stderr
    names = sorted(p.name for p in plots.iterdir())
    assert names == sorted(f"{s}_{p}.png" for s in ("train", "val_seen")
                           for p in ("deletable_steps", "extra_metres", "extra_steps"))
    for p in plots.iterdir():
        assert png_size(p.read_bytes()) == (800, 500)
        assert (matplotlib.image.imread(p)[..., :3] < 0.9).any(axis=-1).mean() > 0.005
    first = (plots / "train_extra_steps.png").read_bytes()
    again = run("stats", dataset, "--plot", plots, "-q")
    assert (again.exit_code, again.stderr) == (
        1, f"Error: {plots} already exists - pass --force to replace it\n")
    assert run("stats", dataset, "--plot", plots, "-q", "--force").exit_code == 0
    assert (plots / "train_extra_steps.png").read_bytes() == first


def test_stats_plot_needs_a_dataset_directory(house, tmp_path):
    result = run("stats", "--connectivity", house.conn, house.train, "--plot", tmp_path / "plots")
    assert result.exit_code == 2
    assert "--plot needs a dataset directory" in result.stderr


# --- real data ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def real_builds(real_data, tmp_path_factory):
    """``build(split, K) -> dataset directory`` of one real split, ``--radius none``."""
    from pp_r2r.builder import build_dataset
    from pp_r2r.io.annotations import parse_annotation_arg

    built: dict = {}

    def build(split: str, k: int) -> Path:
        if (split, k) not in built:
            src = parse_annotation_arg(str(real_data / "R2R" / f"R2R_{split}.json"))
            built[split, k] = build_dataset(real_data / "connectivity", [src],
                                            tmp_path_factory.mktemp(f"k{k}"), radius="none",
                                            deletions=k).directory
        return built[split, k]

    return build


@pytest.mark.realdata
@pytest.mark.parametrize("split, k, detours, episode, floors", [
    ("val_unseen", 1, 1, 1000000057001, True),  # a 7 m path on a 41 x 23 m floor, of two
    ("val_seen", 2, 1, None, False),
    ("val_seen", 2, 2, None, False),
])
def test_real_episode_renders(real_data, real_builds, tmp_path, split, k, detours, episode,
                              floors):
    from pp_r2r.core.entry import cuts_of
    import orjson

    dataset = real_builds(split, k)
    entries = orjson.loads((dataset / f"R2R_{split}.json").read_bytes())
    e = next(x for x in entries if (x["path_id"] == episode if episode else
                                    len(cuts_of(x["perturbation"]).detours) == detours))
    conn = real_data / "connectivity"
    svg = tmp_path / "real.svg"
    r = run("render", dataset, "--id", e["path_id"], "-o", svg, "--connectivity", conn)
    assert r.exit_code == 0, r.output
    el = svg_elements(svg)
    want = {"original-path", "start", "goal", "legend"}
    want |= {mark(b, i, k) for b in ("deleted-edge", "deleted-edge-marker") for i in range(k)}
    want |= {mark(b, i, k) for b in ("detour", "rejoin-node") for i in range(detours)}
    if floors:
        want.add("other-floors-viewpoints")
    assert want <= set(el)
    assert mark("detour", detours, 2) not in el and f"deleted-edge-{k}" not in el
    for i, d in enumerate(cuts_of(e["perturbation"]).detours):
        assert len(polyline(el[mark("detour", i, k)])) == len(d.path)  # every viewpoint a vertex
    assert (f"K = {k}, policy rejoin" in svg.read_text()) == (k > 1)
    labels = label_boxes(el)
    assert len(labels) == len(set(e["original_path"]))
    assert_apart(labels, polyline(el["original-path"]), axes_box(el))
    if episode == 1000000057001:  # the path view spans metres, not the whole floor
        G = ConnectivityStore(conn).graph(e["scan"])
        assert metres_across(el, G, e["original_path"]) < 12
        floor = tmp_path / "floor.svg"
        assert run("render", dataset, "--id", episode, "-o", floor, "--connectivity", conn,
                   "--view", "floor", "-q").exit_code == 0
        assert metres_across(svg_elements(floor), G, e["original_path"]) > 40
    png = tmp_path / "real.png"
    r = run("render", dataset, "--id", e["path_id"], "-o", png, "--connectivity", conn, "-q")
    assert r.exit_code == 0, r.output
    has_colours(png, BLUE, VERMILLION, ORANGE)
