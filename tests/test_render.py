"""``pp_r2r.render``, ``pp-r2r render`` and ``pp-r2r stats --plot`` on the house scan of
``conftest.py`` (built with ``--radius none``):

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

Episode 1000000001000 deletes step 0 (a, b) of path 1 = a b c d: the detour is a e f b, which
rejoins at b (index 1). Path 1's other episode deletes step 1 (b, c); (c, d) is a bridge.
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

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan
from pp_r2r.cli import cli
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.errors import InputError
from pp_r2r.render import draw_episodes, find_episodes, floor_labels

SVG = "{http://www.w3.org/2000/svg}"
XLINK = "{http://www.w3.org/1999/xlink}"
EPISODE = "1000000001000"


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture
def house(tmp_path, house_inputs):
    """``(dataset directory, connectivity folder, R2R train file)`` of the house scan."""
    conn, (train, val) = house_inputs
    result = run("build", "--connectivity", conn, train, val, "--radius", "none",
                 "--out", tmp_path / "out", "-q")
    assert result.exit_code == 0, result.output
    return Path(result.stdout.strip()), conn, train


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


# --- the acceptance tests -------------------------------------------------------------------------


def test_svg_holds_named_elements_at_the_right_coordinates(house, tmp_path):
    dataset, conn, _ = house
    out = tmp_path / "episode.svg"
    result = run("render", dataset, "--id", EPISODE, "-o", out, "--connectivity", conn)
    assert result.exit_code == 0, result.output
    assert result.stdout == f"{out}\n"
    assert result.stderr == (
        f"path_id {EPISODE}: episode in split train (R2R_train.json), scan house\n"
    )
    el = svg_elements(out)
    # The original path a b c d fixes the map from metres to SVG units: one scale (equal
    # aspect), y pointing down.
    orig = polyline(el["original-path"])
    assert len(orig) == 4
    (X0, Y0), (X1, _) = orig[0], orig[1]
    s = (X1 - X0) / (HOUSE["b"][0] - HOUSE["a"][0])
    assert s > 0

    def svg(node):
        x, y = HOUSE[node]
        return (X0 + s * (x - HOUSE["a"][0]), Y0 - s * (y - HOUSE["a"][1]))

    def close(points, nodes):
        assert len(points) == len(nodes)
        for p, n in zip(points, nodes):
            assert p == pytest.approx(svg(n), abs=0.01), n

    close(orig, "abcd")
    close(polyline(el["deleted-edge"]), "ab")
    close(polyline(el["detour"]), "aefb")
    close(marker_positions(el["start"]), "a")
    close(marker_positions(el["goal"]), "d")
    close(marker_positions(el["rejoin-node"]), "b")
    (mid,) = marker_positions(el["deleted-edge-marker"])
    assert mid == pytest.approx(tuple((p + q) / 2 for p, q in zip(svg("a"), svg("b"))), abs=0.01)
    assert "navigation-graph" in el and "scale-bar" in el and "legend" in el
    assert "other-floors-viewpoints" not in el  # one floor
    assert "scan house · split train · original path 1: 4 viewpoints, 3.00 m" in out.read_text()


def test_png_has_the_requested_size_and_is_not_blank(house, tmp_path):
    import matplotlib.image

    dataset, conn, _ = house
    out = tmp_path / "episode.png"
    result = run("render", dataset, "--id", EPISODE, "-o", out, "--connectivity", conn,
                 "--size", "640x480")
    assert result.exit_code == 0, result.output
    data = out.read_bytes()
    assert png_size(data) == (640, 480)
    pixels = matplotlib.image.imread(out)
    assert pixels.shape[:2] == (480, 640)
    rgb = pixels[..., :3]
    assert (rgb < 0.9).any(axis=-1).mean() > 0.01  # a fair share of ink
    # the original path's blue (#0072B2) and the deleted edge's vermillion (#D55E00) are there
    for colour in ((0x00, 0x72, 0xB2), (0xD5, 0x5E, 0x00)):
        target = [c / 255 for c in colour]
        assert (abs(rgb - target).max(axis=-1) < 0.02).sum() > 20, colour


@pytest.mark.parametrize("suffix", ["png", "svg"])
def test_two_renders_are_byte_identical_and_carry_no_version_or_date(house, tmp_path, suffix):
    dataset, conn, _ = house
    files = [tmp_path / f"{k}.{suffix}" for k in (1, 2)]
    for f in files:
        assert run("render", dataset, "--id", EPISODE, "-o", f, "--connectivity", conn,
                   "--size", "500x400").exit_code == 0
    a, b = (f.read_bytes() for f in files)
    assert a == b
    assert b"Software" not in a and b"atplotlib v" not in a and b"<dc:date>" not in a
    assert not list(tmp_path.glob(".*incomplete"))


def test_renders_in_separate_processes_are_byte_identical(house, tmp_path):
    """No output depends on the process: set order (hash seeds), fonts or time."""
    dataset, conn, _ = house
    outs = []
    for seed in ("1", "2"):
        out = tmp_path / f"seed{seed}.svg"
        done = subprocess.run(
            [sys.executable, "-m", "pp_r2r", "render", dataset, "--id", "1", "-o", out,
             "--connectivity", conn, "-q"],
            capture_output=True, text=True, env={**os.environ, "PYTHONHASHSEED": seed},
            cwd=Path(__file__).resolve().parents[1],
        )
        assert done.returncode == 0, done.stderr
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


# --- ids, splits, entries ------------------------------------------------------------------------


def test_original_id_gives_one_panel_per_perturbation(house, tmp_path):
    dataset, conn, _ = house
    out = tmp_path / "path1.svg"
    result = run("render", dataset, "--id", "1", "-o", out, "--connectivity", conn)
    assert result.exit_code == 0, result.output
    assert result.stderr == (
        "path_id 1: 2 episodes of path in split train (R2R_train.json), scan house\n"
    )
    el = svg_elements(out)
    assert {"deleted-edge-1", "deleted-edge-2", "detour-1", "detour-2"} <= set(el)
    assert "deleted-edge" not in el and "deleted-edge-3" not in el
    assert "step 0 deleted" in out.read_text() and "step 1 deleted" in out.read_text()
    # by default two panels side by side, each 900 wide and as high as the house's 5.5 x 2.5 m
    # view (with 0.75 m of padding) asks, plus 160 pixels: 900 * 2.5 / 5.5 + 160 = 569
    png = tmp_path / "path1.png"
    assert run("render", dataset, "--id", "1", "-o", png, "--connectivity", conn).exit_code == 0
    assert png_size(png.read_bytes()) == (1800, 569)


def test_find_episodes_by_id_and_by_original_id(house):
    dataset, _, _ = house
    m = find_episodes(dataset, EPISODE)
    assert (m.split, m.by, [e["path_id"] for e in m.entries]) == ("train", "id", [1000000001000])
    m = find_episodes(dataset, 2)
    assert m.by == "original"
    assert [e["perturbation"]["step"] for e in m.entries] == [0, 1]
    m = find_episodes(dataset, "7", split="val_seen")
    assert m.split == "val_seen" and m.file.name == "R2R_val_seen.json"


def test_plain_r2r_entry_renders_from_a_split_file(house, tmp_path):
    _, conn, train = house
    out = tmp_path / "plain.svg"
    result = run("render", train, "--id", "1", "-o", out, "--connectivity", conn)
    assert result.exit_code == 0, result.output
    el = svg_elements(out)
    assert len(polyline(el["original-path"])) == 4
    assert not {"deleted-edge", "detour", "rejoin-node"} & set(el)
    assert "R2R, no perturbation" in out.read_text()


def test_default_output_name_is_the_id(house, tmp_path, monkeypatch):
    dataset, conn, _ = house
    monkeypatch.chdir(tmp_path)
    result = run("render", dataset, "--id", EPISODE, "--connectivity", conn, "-q")
    assert result.exit_code == 0 and result.stderr == ""
    assert result.stdout == f"{EPISODE}.png\n"
    assert png_size((tmp_path / f"{EPISODE}.png").read_bytes()) == (900, 569)


def test_demo_dataset_needs_no_connectivity(tmp_path):
    result = run("build", "--out", tmp_path, "-q")
    dataset = result.stdout.strip()
    out = tmp_path / "demo.png"
    result = run("render", dataset, "--id", "1000000006000", "-o", out)
    assert result.exit_code == 0, result.output
    assert "scan demoOffice3" in result.stderr and out.is_file()


# --- errors ---------------------------------------------------------------------------------------


def test_unknown_id_is_exit_1_naming_what_was_searched(house, tmp_path):
    dataset, conn, _ = house
    result = run("render", dataset, "--id", "999", "-o", tmp_path / "x.png",
                 "--connectivity", conn)
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {dataset}: no entry has path_id or original_path_id 999 "
        "(searched R2R_train.json, R2R_val_seen.json)\n"
    )
    assert not list(tmp_path.glob("x.png*")) and not list(tmp_path.glob(".x.png*"))


def test_path_without_deletable_step_says_why(house, tmp_path):
    dataset, conn, _ = house
    result = run("render", dataset, "--id", "3", "-o", tmp_path / "x.png", "--connectivity", conn)
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {dataset}: path 3 of split train has no deletable step (goal_unreachable; "
        "see deletable_edges/R2R_train.json), so the dataset holds no episode of it - render "
        "it from the input R2R file instead\n"
    )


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
    dataset, _, _ = house
    other = tmp_path / "other"
    moved = dict(HOUSE, t=(4, 0.5))
    write_scan(other, "house", moved, HOUSE_EDGES)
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
        (["-o", "x.pdf"], "Invalid value for '-o' / '--out': 'x.pdf': the file name must end"),
    ],
)
def test_bad_options_are_usage_errors(house, args, message):
    dataset, conn, _ = house
    result = run("render", dataset, "--id", EPISODE, "--connectivity", conn, *args)
    assert result.exit_code == 2
    assert message in result.stderr


def test_connectivity_is_required_outside_the_demo(house):
    dataset, _, _ = house
    result = run("render", dataset, "--id", EPISODE)
    assert result.exit_code == 2
    assert "Missing option '--connectivity'" in result.stderr


def test_missing_matplotlib_names_the_extra(house, tmp_path, monkeypatch):
    dataset, conn, _ = house
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    result = run("render", dataset, "--id", EPISODE, "-o", tmp_path / "x.png",
                 "--connectivity", conn)
    assert result.exit_code == 1
    assert result.stderr == (
        "Error: figures need matplotlib, which is not installed - pip install 'pp-r2r[viz]'\n"
    )
    result = run("stats", dataset, "--plot", tmp_path / "plots")
    assert result.exit_code == 1 and "pip install 'pp-r2r[viz]'" in result.stderr
    assert result.stdout == "" and not (tmp_path / "plots").exists()


def test_the_package_imports_without_matplotlib():
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "import pp_r2r, pp_r2r.cli, pp_r2r.render, pp_r2r.stats, pp_r2r.build\n"
        "print('ok')"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1])
    assert done.stdout == "ok\n", done.stderr


def test_bad_entry_names_the_field(house):
    _, conn, _ = house
    G = ConnectivityStore(conn).graph("house")
    entry = {"scan": "house", "path_id": 5, "path": ["a", "zz"]}
    with pytest.raises(InputError, match=r"entry 5: field 'path\[1\]': viewpoint zz is not"):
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


def test_stats_plot_writes_histograms_per_split(house, tmp_path):
    import matplotlib.image

    dataset, _, _ = house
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
    assert run("stats", dataset, "--plot", plots, "-q").exit_code == 0
    assert (plots / "train_extra_steps.png").read_bytes() == first


def test_stats_plot_needs_a_dataset_directory(house_inputs, tmp_path):
    conn, (train, _) = house_inputs
    result = run("stats", "--connectivity", conn, train, "--plot", tmp_path / "plots")
    assert result.exit_code == 2
    assert "--plot needs a dataset directory" in result.stderr


# --- real data ------------------------------------------------------------------------------------


@pytest.mark.realdata
def test_real_val_unseen_episode_renders(real_data, tmp_path):
    from pp_r2r.build import build_dataset
    from pp_r2r.io.annotations import parse_annotation_arg

    conn = real_data / "connectivity"
    src = parse_annotation_arg(str(real_data / "R2R" / "R2R_val_unseen.json"))
    dataset = build_dataset(conn, [src], tmp_path / "out", radius="none").directory
    out = tmp_path / "real.svg"
    result = run("render", dataset, "--id", "1000006966001", "-o", out, "--connectivity", conn)
    assert result.exit_code == 0, result.output
    el = svg_elements(out)
    assert {"original-path", "detour", "deleted-edge", "other-floors-viewpoints"} <= set(el)


def test_one_deletion_title_names_a_policy_other_than_rejoin(tmp_path):
    """The paper's rejoin goes unsaid (titles as before); another policy is named."""
    from pp_r2r.render import _titles

    write_scan(tmp_path, "house", HOUSE, HOUSE_EDGES)
    G = ConnectivityStore(tmp_path).graph("house")
    base = house_entry(1000000001000, ["a", "e", "f", "b", "c"], original_path=["a", "b", "c"],
                       original_distance=2.0)
    pert = {"step": 0, "deleted_edge": ["a", "b"], "rejoin_index": 1, "rejoin_node": "b",
            "detour": ["a", "e", "f", "b"], "detour_length": 3.0}
    titles = {q: _titles("train", [{**base, "perturbation": {**pert, "policy": q}}], G,
                         "path_id")[1][0] for q in ("rejoin", "local-detour")}
    assert titles["rejoin"].split("\n")[0] == "path_id 1000000001000: step 0 deleted (viewpoints 0-1)"
    assert titles["local-detour"].split("\n")[0] == (
        "path_id 1000000001000: step 0 deleted (viewpoints 0-1) · policy local-detour")
