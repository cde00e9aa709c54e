"""``pp-r2r render`` on NDH entries: a PP-NDH dataset and CVDN's plain split file, on the
hand-drawn house of ``conftest.py`` (unit grid, metres)::

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

Entry 108 (of test_ndh_build's file): planner_path a b c d, player_path a e f b c d c, goal region {d, t}. Built on
``planner_path`` with ``--radius none``, episode 1000000108000 deletes step 0 (a, b): the
planner_path becomes a e f b c d (detour a e f b, rejoining at b); episode 1000000108001
deletes step 1 (b, c): detour b f g c; (c, d) is a bridge.
"""

from __future__ import annotations

import orjson
import pytest

from conftest import HOUSE, HOUSE_EDGES, write_json, write_scan
from test_ndh_build import ndh_entry, ndh_inputs  # noqa: F401 (a fixture)
from test_render import Map, marker_positions, polyline, run, svg_elements

EPISODE = 1000000108000


@pytest.fixture
def ndh(ndh_inputs, tmp_path):
    """``(connectivity folder, NDH split file, PP-NDH dataset directory on planner_path)``:
    test_ndh_build's entries 108 (above) and 7 (planner_path e f g c)."""
    conn, val = ndh_inputs
    r = run("build", "--connectivity", conn, val, "--radius", "none", "--out",
            tmp_path / "out", "-q")
    assert r.exit_code == 0, r.output
    return conn, val, r.stdout.strip()


def _render(source, conn, out, *args):
    r = run("render", source, "-o", out, "--connectivity", conn, *args)
    assert r.exit_code == 0, r.output
    return svg_elements(out), out.read_text(), r.stderr


def test_pp_ndh_episode_draws_its_cut_field_the_original_and_the_goal_region(ndh, tmp_path):
    conn, _, dataset = ndh
    el, text, stderr = _render(dataset, conn, tmp_path / "e.svg", "--id", EPISODE)
    at = Map(polyline(el["original-path"]), "a", "b")
    at.close(polyline(el["original-path"]), "abcd")      # original_planner_path
    at.close(polyline(el["detour"]), "aefb")
    at.close(polyline(el["deleted-edge"]), "ab")
    at.close(marker_positions(el["rejoin-node"]), "b")
    at.close(marker_positions(el["goal-region"]), "dt")  # end_panos, one square each
    at.close(marker_positions(el["start"]), "a")
    at.close(marker_positions(el["goal"]), "d")           # the cut field's last viewpoint
    for words in ("original planner_path of inst_idx 108: 4 viewpoints, 3.00 m",
                  "inst_idx 1000000108000: step 0 deleted (viewpoints 0-1)",
                  "perturbation-aware planner_path: 6 viewpoints, 5.00 m (+2.00 m)",
                  "goal region (end_panos): 2 viewpoints, planner_path ends inside it",
                  "original planner_path (0 = start)", "end of planner_path"):
        assert words in text, words
    assert stderr == f"inst_idx {EPISODE}: episode in split val_seen (val_seen.json), scan house\n"


@pytest.mark.slow  # seconds of drawing: make test-fast leaves it out
def test_original_inst_idx_gives_one_panel_per_perturbation(ndh, tmp_path):
    conn, _, dataset = ndh
    el, _, stderr = _render(dataset, conn, tmp_path / "o.svg", "--id", "108")
    for panel, detour in ((1, "aefb"), (2, "bfgc")):  # step 0 first, then step 1
        at = Map(polyline(el[f"original-path-{panel}"]), "a", "b")
        at.close(polyline(el[f"detour-{panel}"]), detour)
        at.close(marker_positions(el[f"goal-region-{panel}"]), "dt")
    assert "goal-region-3" not in el and "goal-region" not in el
    assert stderr.startswith("inst_idx 108: 2 episodes of path in split val_seen")


@pytest.mark.parametrize("args, drawn, ends", [
    ((), "abcd", "planner_path ends inside it"),
    (("--path-field", "player_path"), "aefbcdc", "player_path ends outside it"),
    # CVDN's trusted_path: the player's walk reaches the planner's goal d after its start
    (("--path-field", "trusted_path"), "aefbcdc", "player_path ends outside it"),
])
def test_plain_ndh_file_draws_the_chosen_path_and_the_goal_region(ndh, tmp_path, args, drawn,
                                                                  ends):
    conn, val, _ = ndh
    el, text, stderr = _render(val, conn, tmp_path / "p.svg", "--id", "108", *args)
    at = Map(polyline(el["original-path"]), drawn[0], drawn[1])
    at.close(polyline(el["original-path"]), drawn)
    at.close(marker_positions(el["goal-region"]), "dt")
    assert not {"detour", "deleted-edge", "rejoin-node"} & set(el)
    field = ends.split()[0]
    assert f"({'NDH ' + field}, no perturbation)" in text and ends in text
    assert stderr == "inst_idx 108: episode in split val_seen (val_seen.json), scan house\n"


def test_unknown_id_in_an_ndh_file_names_inst_idx(ndh, tmp_path):
    conn, val, _ = ndh
    r = run("render", val, "--id", "999", "-o", tmp_path / "x.png", "--connectivity", conn)
    assert r.exit_code == 1
    assert r.stderr == (f"Error: {val}: no entry has inst_idx or original_inst_idx 999 "
                        "(searched val_seen.json)\n")


@pytest.mark.parametrize("change, message", [
    ({"end_panos": ["d", "nowhere"]},
     "field 'end_panos[1]': nowhere is not a viewpoint of scan house"),
    ({"end_panos": "d"}, "field 'end_panos' is not a list of viewpoint ids"),
    ({"planner_path": []}, "field 'planner_path' is missing or not a list of viewpoint ids"),
])
def test_bad_ndh_entry_names_the_field(tmp_path, change, message):
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    val = write_json(tmp_path / "val_seen.json",
                     [ndh_entry(5, ["a", "b"], ["a", "b"]) | change])
    out = tmp_path / "x.svg"
    r = run("render", val, "--id", "5", "-o", out, "--connectivity", conn)
    assert r.exit_code == 1, r.output
    assert r.stderr.startswith(f"Error: {val}: entry 5: ") and message in r.stderr, r.stderr
    assert not out.exists()


@pytest.mark.realdata
def test_real_ndh_renders(real_data, tmp_path):
    """A PP-NDH episode of val_seen, every perturbation of its entry, and the plain entry."""
    conn = real_data / "connectivity"
    plain = real_data / "NDH" / "val_seen.json"
    r = run("build", "--connectivity", conn, plain, "--radius", "none", "--out", tmp_path, "-q")
    assert r.exit_code == 0, r.output
    dataset = r.stdout.strip()
    episodes = orjson.loads((tmp_path / "pp_r2r" / "1.0.0" / "val_seen.json").read_bytes())
    per = {}
    for x in episodes:
        per[x["original_inst_idx"]] = per.get(x["original_inst_idx"], 0) + 1
    e = next(x for x in episodes
             if len(set(x["end_panos"])) > 2 and per[x["original_inst_idx"]] > 1)
    n = per[e["original_inst_idx"]]
    el, _, _ = _render(dataset, conn, tmp_path / "e.svg", "--id", e["inst_idx"])
    assert {"original-path", "detour", "deleted-edge", "goal-region", "start", "goal"} <= set(el)
    assert len(marker_positions(el["goal-region"])) == len(set(e["end_panos"]))
    assert len(polyline(el["original-path"])) == len(e["original_planner_path"])
    el, _, _ = _render(dataset, conn, tmp_path / "o.svg", "--id", e["original_inst_idx"])
    assert f"goal-region-{n}" in el and f"goal-region-{n + 1}" not in el
    el, _, _ = _render(plain, conn, tmp_path / "p.svg", "--id", e["original_inst_idx"])
    assert len(polyline(el["original-path"])) == len(e["original_planner_path"])
    assert "detour" not in el and "goal-region" in el
