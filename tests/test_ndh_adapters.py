"""``pp_r2r.adapters`` on NDH items (CVDN's entries: PP-NDH episodes and plain entries), on the
hand-drawn house of ``conftest.py`` (unit grid, metres, every edge 1 m)::

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g
"""

from __future__ import annotations

import pytest

from pp_r2r.adapters import EpisodeGraphs, deleted_edges, filter_candidates, is_blocked, item_path
from test_adapters import house
from test_ndh_build import ndh_entry

CUT_AB = {"step": 0, "deleted_edge": ["a", "b"], "rejoin_index": 1, "rejoin_node": "b",
          "detour": ["a", "e", "f", "b"], "detour_length": 3.0, "radius": None,
          "nearest_alternative": 1.0}
# planner_path a b c d cut at step 0 (a, b): the planner_path goes round by e and f
PLANNER = ndh_entry(10**12 + 108_000, ["a", "e", "f", "b", "c", "d"], ["a", "b", "c"],
                    original_planner_path=["a", "b", "c", "d"], original_inst_idx=108,
                    distance=5.0, original_distance=3.0, perturbation=CUT_AB)
# player_path a b f b c cut at step 0 (a, b): a e f b f b c, a walk that revisits f and b;
# its planner_path a b c d is the input's, and still walks the deleted edge
PLAYER = ndh_entry(10**12 + 109_000, ["a", "b", "c", "d"], ["a", "e", "f", "b", "f", "b", "c"],
                   original_player_path=["a", "b", "f", "b", "c"], original_inst_idx=109,
                   distance=6.0, original_distance=4.0, perturbation=CUT_AB)
PLAIN = ndh_entry(108, ["a", "b", "c", "d"], ["a", "e", "f", "g", "c"])
CANDS = [{"viewpointId": v, "idx": i} for i, v in enumerate("be")]


def test_a_pp_ndh_episode_blocks_its_deleted_edge_and_a_plain_entry_nothing():
    for item in (PLANNER, PLAYER):
        assert deleted_edges(item) == (("a", "b"),)
        assert is_blocked(item, "b", "a") and not is_blocked(item, "a", "e")
        assert filter_candidates(item, "a", CANDS) == [CANDS[1]]
    assert deleted_edges(PLAIN) == () and not is_blocked(PLAIN, "a", "b")
    assert filter_candidates(PLAIN, "a", CANDS) == CANDS


@pytest.mark.parametrize("path_field", ["planner_path", "player_path", "trusted_path"])
def test_a_pp_ndh_episode_is_walked_on_its_cut_field_whatever_the_choice(path_field):
    assert item_path(PLANNER, path_field) == ["a", "e", "f", "b", "c", "d"]
    assert item_path(PLAYER, path_field) == ["a", "e", "f", "b", "f", "b", "c"]
    graphs = EpisodeGraphs({"house": house()}, path_field=path_field)
    # by step index along the revisiting walk: at b after 3 moves on to f, after 5 on to c
    assert [graphs.teacher(PLAYER, v, t=t) for t, v in enumerate(PLAYER["player_path"])] == \
        ["e", "f", "b", "f", "b", "c", "c"]


def test_plain_ndh_entry_is_walked_on_the_chosen_field():
    assert item_path(PLAIN) == ["a", "b", "c", "d"]
    assert item_path(PLAIN, "player_path") == ["a", "e", "f", "g", "c"]
    # CVDN's trusted_path: the player never reaches the planner's goal d
    assert item_path(PLAIN, "trusted_path") == ["a", "b", "c", "d"]
    assert EpisodeGraphs({"house": house()}).teacher(PLAIN, "a", t=0) == "b"
    assert EpisodeGraphs({"house": house()}, "player_path").teacher(PLAIN, "a", t=0) == "e"


def test_distances_and_paths_are_the_episodes_graph():
    graphs = EpisodeGraphs({"house": house()})
    # without (a, b): a-e-f-b, 3 m; the plain entry keeps the scan's whole graph
    assert graphs.distances(PLANNER)["a"]["b"] == 3.0
    assert graphs.paths(PLANNER)["a"]["b"] == ["a", "e", "f", "b"]
    assert graphs.distances(PLAIN)["a"]["b"] == 1.0
    assert graphs.distances(PLAIN)["a"]["d"] == 3.0 and graphs.distances(PLANNER)["a"]["d"] == 5.0


def test_off_the_path_the_teacher_goes_to_the_paths_end():
    graphs = EpisodeGraphs({"house": house()})
    # from g the planner_path's end d is 2 m by c; at a without a step count, a's way to d
    # without (a, b) is a-e-f-(b|g)-c-d
    assert graphs.teacher(PLANNER, "g") == "c" and graphs.teacher(PLANNER, "a") == "e"
    assert graphs.teacher(PLAIN, "a") == "b"
    # the player-cut episode's end is c: from d, back to c
    assert graphs.teacher(PLAYER, "d") == "c" and graphs.teacher(PLAYER, "c", t=6) == "c"


def test_an_unknown_path_field_is_refused():
    with pytest.raises(ValueError, match="path_field must be one of"):
        EpisodeGraphs({"house": house()}, path_field="path")
