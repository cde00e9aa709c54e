"""``pp-r2r render`` of entries with several deleted edges (``--deletions 2``), on the house of
``conftest.py`` (unit grid, metres) built with ``--radius none``::

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

Path 1 = a b c d: its only pair of deletable steps is {0, 1} (step 2, (c, d), is a bridge), the
episode 1000001000000 (set rank 0, ``new_id(1, (0, 1))``). Without (a, b) and (b, c):

* ``rejoin`` and ``local-detour``: a-e-f-b to b (index 1), then b-f-g-c to c (index 2);
* ``replan``: a-e-f-g-c-d to the goal, one detour.

Path 4 = e f b c has three pairs, {0, 1}, {0, 2}, {1, 2} (ranks 0, 1, 2). For {0, 1}, without
(e, f) and (f, b): ``rejoin`` goes e-a-b to b (index 2), the nearest of f (5 m: e-a-b-c-g-f),
b (2 m) and c (3 m), passing the cut at step 1: one detour. ``local-detour`` must reach f:
e-a-b-c-g-f, then from f must reach b: f-g-c-b; two detours.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan
from test_render import marker_positions, polyline, svg_elements
from pp_r2r.core.ids import new_id
from pp_r2r.cli import cli
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.errors import InputError
from pp_r2r.render import draw_episodes, find_episodes


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture
def k2(tmp_path):
    """``build(policy) -> dataset directory``: the house, paths 1 and 4, ``--deletions 2``."""
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    train = write_json(tmp_path / "R2R_train.json", [
        house_entry(1, ["a", "b", "c", "d"]), house_entry(4, ["e", "f", "b", "c"])])

    def build(policy: str) -> Path:
        r = run("build", "--connectivity", conn, train, "--radius", "none", "--deletions", "2",
                "--gt-policy", policy, "--out", tmp_path / policy, "-q")
        assert r.exit_code == 0, r.output
        return Path(r.stdout.strip())

    return build, conn


class Map:
    """Metres to SVG units, fixed by the original path's first two vertices (a and b for
    path 1, e and f for path 4): one scale, y pointing down."""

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


@pytest.mark.parametrize("policy", ["rejoin", "local-detour", "replan"])
def test_every_deleted_edge_and_detour_is_drawn(k2, tmp_path, policy):
    build, conn = k2
    dataset = build(policy)
    out = tmp_path / "k2.svg"
    r = run("render", dataset, "--id", new_id(1, (0, 1)), "-o", out, "--connectivity", conn)
    assert r.exit_code == 0, r.output
    el = svg_elements(out)
    m = Map(polyline(el["original-path"]), "a", "b")
    m.close(polyline(el["original-path"]), "abcd")
    m.close(polyline(el["deleted-edge-0"]), "ab")
    m.close(polyline(el["deleted-edge-1"]), "bc")
    assert marker_positions(el["deleted-edge-marker-0"])[0] == pytest.approx(m.midpoint("a", "b"),
                                                                              abs=0.01)
    assert marker_positions(el["deleted-edge-marker-1"])[0] == pytest.approx(m.midpoint("b", "c"),
                                                                              abs=0.01)
    if policy == "replan":
        m.close(polyline(el["detour-0"]), "aefgcd")
        m.close(marker_positions(el["rejoin-node-0"]), "d")
        assert "detour-1" not in el and "rejoin-node-1" not in el
    else:
        m.close(polyline(el["detour-0"]), "aefb")
        m.close(polyline(el["detour-1"]), "bfgc")
        m.close(marker_positions(el["rejoin-node-0"]), "b")
        m.close(marker_positions(el["rejoin-node-1"]), "c")
        assert "detour-2" not in el
    m.close(marker_positions(el["start"]), "a")
    m.close(marker_positions(el["goal"]), "d")
    # the one-deletion ids are not used, nor a third edge
    assert not {"deleted-edge", "detour", "rejoin-node", "deleted-edge-2"} & set(el)
    text = out.read_text()
    assert f"steps 0, 1 deleted (viewpoints 0-1, 1-2) · K = 2, policy {policy}" in text
    assert "deleted edges (K = 2)" in text and f"detours (policy {policy})" in text
    if policy == "replan":
        assert "perturbation-aware path: 6 viewpoints, 5.00 m (+2.00 m)" in text
        assert "1 detour (5.00 m), rejoining at viewpoint 3" in text
    else:
        assert "perturbation-aware path: 8 viewpoints, 7.00 m (+4.00 m)" in text
        assert "2 detours (3.00 m, 3.00 m), rejoining at viewpoints 1, 2" in text


@pytest.mark.parametrize("policy, detours, rejoins", [
    ("rejoin", ["eab"], ["b"]),
    ("local-detour", ["eabcgf", "fgcb"], ["f", "b"]),
])
def test_a_detour_that_passes_a_later_cut(k2, tmp_path, policy, detours, rejoins):
    build, conn = k2
    out = tmp_path / "p4.svg"
    r = run("render", build(policy), "--id", new_id(4, (0, 1)), "-o", out, "--connectivity", conn)
    assert r.exit_code == 0, r.output
    el = svg_elements(out)
    m = Map(polyline(el["original-path"]), "e", "f")
    m.close(polyline(el["deleted-edge-0"]), "ef")
    m.close(polyline(el["deleted-edge-1"]), "fb")
    for i, (d, node) in enumerate(zip(detours, rejoins)):
        m.close(polyline(el[f"detour-{i}"]), d)
        m.close(marker_positions(el[f"rejoin-node-{i}"]), node)
    assert f"detour-{len(detours)}" not in el


def test_original_id_gives_one_panel_per_set_in_step_order(k2, tmp_path):
    build, conn = k2
    dataset = build("rejoin")
    m = find_episodes(dataset, 4)
    assert m.by == "original"
    assert [e["perturbation"]["steps"] for e in m.entries] == [[0, 1], [0, 2], [1, 2]]
    out = tmp_path / "p4.svg"
    r = run("render", dataset, "--id", "4", "-o", out, "--connectivity", conn)
    assert r.exit_code == 0, r.output
    assert r.stderr == "path_id 4: 3 episodes of path in split train (R2R_train.json), scan house\n"
    el = svg_elements(out)
    # the index of the edge, then the panel's number: deleted-edge-1-3 is edge 1 of panel 3
    panel = {k: Map(polyline(el[f"original-path-{k}"]), "e", "f") for k in (1, 2, 3)}
    panel[1].close(polyline(el["deleted-edge-0-1"]), "ef")
    panel[1].close(polyline(el["deleted-edge-1-1"]), "fb")
    panel[2].close(polyline(el["deleted-edge-0-2"]), "ef")
    panel[2].close(polyline(el["deleted-edge-1-2"]), "bc")
    panel[3].close(polyline(el["deleted-edge-0-3"]), "fb")
    panel[3].close(polyline(el["deleted-edge-1-3"]), "bc")
    # {0, 1}: e-a-b; {0, 2}: e-a-b to b, then b-f-g-c; {1, 2}: f-g-c to c (the nearest of b,
    # 3 m, and c, 2 m), passing the cut at step 2
    panel[1].close(polyline(el["detour-0-1"]), "eab")
    panel[2].close(polyline(el["detour-0-2"]), "eab")
    panel[2].close(polyline(el["detour-1-2"]), "bfgc")
    panel[3].close(polyline(el["detour-0-3"]), "fgc")
    assert "detour-1-1" not in el
    assert "detour-1-3" not in el and "deleted-edge-0-4" not in el
    text = out.read_text()
    for steps in ("steps 0, 1 deleted", "steps 0, 2 deleted", "steps 1, 2 deleted"):
        assert steps in text


def test_two_renders_are_byte_identical(k2, tmp_path):
    build, conn = k2
    dataset = build("local-detour")
    for fmt in ("svg", "png"):
        files = [tmp_path / f"{k}.{fmt}" for k in (1, 2)]
        for f in files:
            assert run("render", dataset, "--id", "4", "-o", f, "--connectivity", conn,
                       "-q").exit_code == 0
        assert files[0].read_bytes() == files[1].read_bytes()


PLURAL = house_entry(
    9, ["a", "e", "f", "b", "f", "g", "c", "d"], original_path=["a", "b", "c", "d"],
    perturbation={"steps": [0, 1], "deleted_edges": [["a", "b"], ["b", "c"]],
                  "nearest_alternatives": [1.0, 1.0], "radius": None, "policy": "rejoin",
                  "detours": [{"step": 0, "rejoin_index": 1, "rejoin_node": "b",
                               "path": ["a", "e", "f", "b"], "length": 3.0},
                              {"step": 1, "rejoin_index": 2, "rejoin_node": "c",
                               "path": ["b", "f", "g", "c"], "length": 3.0}]},
)


@pytest.mark.parametrize("change, message", [
    ({"deleted_edges": [["a", "b"], ["b", "zz"]]},
     r"entry 9: field 'perturbation\.deleted_edges\[1\]\[1\]': viewpoint zz is not an included"),
    ({"deleted_edges": [["a", "b"], ["b", "c", "d"]]},
     r"entry 9: field 'perturbation\.deleted_edges\[1\]' is not two viewpoint ids"),
    ({"deleted_edges": []},
     r"entry 9: field 'perturbation\.deleted_edges' is missing or not a non-empty list"),
    ({"detours": [{"path": ["a", "e", "f", "b"]}]},
     r"entry 9: field 'perturbation\.detours\[0\]\.rejoin_node' is missing or not a string"),
    ({"detours": [PLURAL["perturbation"]["detours"][0], dict(
        PLURAL["perturbation"]["detours"][1], path=["b", "q"])]},
     r"entry 9: field 'perturbation\.detours\[1\]\.path\[1\]': viewpoint q is not an included"),
])
def test_bad_plural_entry_names_the_field(k2, change, message):
    _, conn = k2
    G = ConnectivityStore(conn).graph("house")
    draw_episodes([PLURAL], G, fmt="svg", size=(400, 300))  # the entry itself is fine
    entry = dict(PLURAL, perturbation=dict(PLURAL["perturbation"], **change))
    with pytest.raises(InputError, match=message):
        draw_episodes([entry], G)


# --- real data ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def real_k2(real_data, tmp_path_factory):
    from pp_r2r.build import build_dataset
    from pp_r2r.io.annotations import parse_annotation_arg

    src = parse_annotation_arg(str(real_data / "R2R" / "R2R_val_seen.json"))
    return build_dataset(real_data / "connectivity", [src], tmp_path_factory.mktemp("k2"),
                         radius="none", deletions=2).directory


@pytest.mark.realdata
@pytest.mark.parametrize("detours", [1, 2])
def test_real_k2_val_seen_episode_renders(real_data, real_k2, tmp_path, detours):
    import matplotlib.image
    import orjson

    entries = orjson.loads((real_k2 / "R2R_val_seen.json").read_bytes())
    e = next(x for x in entries if len(x["perturbation"]["detours"]) == detours)
    conn = real_data / "connectivity"
    svg = tmp_path / "real.svg"
    r = run("render", real_k2, "--id", e["path_id"], "-o", svg, "--connectivity", conn)
    assert r.exit_code == 0, r.output
    el = svg_elements(svg)
    want = {"original-path", "deleted-edge-0", "deleted-edge-1", "deleted-edge-marker-0",
            "deleted-edge-marker-1", "start", "goal", "legend"}
    want |= {f"detour-{i}" for i in range(detours)} | {f"rejoin-node-{i}" for i in range(detours)}
    assert want <= set(el)
    assert f"detour-{detours}" not in el and "deleted-edge-2" not in el
    for i, d in enumerate(e["perturbation"]["detours"]):
        assert len(polyline(el[f"detour-{i}"])) == len(d["path"])  # every viewpoint a vertex
    assert "K = 2, policy rejoin" in svg.read_text()
    png = tmp_path / "real.png"
    r = run("render", real_k2, "--id", e["path_id"], "-o", png, "--connectivity", conn, "-q")
    assert r.exit_code == 0, r.output
    rgb = matplotlib.image.imread(png)[..., :3]
    for colour in ((0x00, 0x72, 0xB2), (0xD5, 0x5E, 0x00), (0xE6, 0x9F, 0x00)):
        target = [c / 255 for c in colour]
        assert (abs(rgb - target).max(axis=-1) < 0.02).sum() > 20, colour
