"""The navigation environment of ``pp_r2r.core.navigation`` on the hand-drawn house and on random graphs."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.core.graph import walk_problem
from pp_r2r.core.navigation import NavEnv, ScanTables, heading_elevation

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_scan

# The house of conftest (unit grid, metres):
#
#   a --- b --- c --- d --- t
#   |     |     |
#   e --- f --- g
#
# The PP-R2R episode of path a-b-c-d that deletes step 0, (a, b): its path is a-e-f-b-c-d.
PER_BASED = house_entry(
    1000000001000, ["a", "e", "f", "b", "c", "d"], perturbation={"deleted_edge": ["a", "b"]}
)
PER_FREE = house_entry(1, ["a", "b", "c", "d"])


@pytest.fixture
def env(tmp_path):
    write_scan(tmp_path / "conn", "house", HOUSE, HOUSE_EDGES)
    return NavEnv(ConnectivityStore(tmp_path / "conn"))


class TestHeadingElevation:
    @pytest.mark.parametrize(
        "target, heading",
        [((0, 1, 0), 0.0), ((1, 0, 0), math.pi / 2), ((0, -1, 0), math.pi),
         ((-1, 0, 0), 3 * math.pi / 2), ((1, 1, 0), math.pi / 4)],
    )
    def test_clockwise_from_plus_y(self, target, heading):
        h, e = heading_elevation((0, 0, 0), target)
        assert h == pytest.approx(heading, abs=1e-15) and e == 0.0

    def test_elevation(self):
        _, e = heading_elevation((0, 0, 1), (3, 4, 6))  # 5 m across, 5 m up
        assert e == pytest.approx(math.pi / 4, abs=1e-15)


class TestNeighbours:
    def test_deleted_edge_removed_both_ways(self, env):
        ep = env.episode(PER_BASED)
        assert ep.neighbours("a") == ["e"]
        assert ep.neighbours("b") == ["c", "f"]
        assert not ep.is_navigable("a", "b") and not ep.is_navigable("b", "a")
        assert ep.is_deleted_edge("b", "a")

    def test_per_free_and_full_graph_keep_it(self, env):
        assert env.episode(PER_FREE).neighbours("a") == ["b", "e"]
        full = env.episode(PER_BASED, graph="full")
        assert full.neighbours("a") == ["b", "e"] and full.deleted_edges == ()
        assert full.original_deleted_edges == (("a", "b"),)
        assert full.perturbed and full.is_deleted_edge("a", "b")

    def test_an_episode_is_a_graph_walk_problem_reads(self, env):
        ep = env.episode(PER_BASED)
        assert "a" in ep and "zz" not in ep and ep.has_edge("a", "e")
        assert walk_problem(ep, PER_BASED["path"], "house") is None
        assert walk_problem(ep, ["a", "b"], "house") == (
            1, "b is not a navigable neighbour of a in scan house")
        assert walk_problem(env.episode(PER_FREE), ["a", "b"], "house") is None

    def test_candidates_relative_to_the_agent(self, env):
        ep = env.episode(PER_BASED)
        # From b facing +x (heading pi/2): c straight ahead, f to the right (+pi/2).
        got = {c.viewpoint: c for c in ep.candidates("b", heading=math.pi / 2)}
        assert sorted(got) == ["c", "f"]
        assert got["c"].heading == pytest.approx(0.0, abs=1e-15)
        assert got["f"].heading == pytest.approx(math.pi / 2, abs=1e-15)
        assert got["f"].absolute_heading == pytest.approx(math.pi, abs=1e-15)
        assert got["c"].distance == 1.0 and got["c"].elevation == 0.0

    def test_relative_heading_wraps_to_minus_pi_pi(self, env):
        ep = env.episode(PER_FREE)
        # From b facing -x (3 pi / 2): c is behind, a ahead, f to the left.
        got = {c.viewpoint: c.heading for c in ep.candidates("b", heading=3 * math.pi / 2)}
        assert got["a"] == pytest.approx(0.0, abs=1e-15)
        assert got["c"] == pytest.approx(-math.pi, abs=1e-15)
        assert got["f"] == pytest.approx(-math.pi / 2, abs=1e-15)

    def test_candidate_elevation(self, tmp_path):
        write_scan(tmp_path / "c", "stairs", {"x": (0, 0, 0), "y": (1, 0, 1)}, [("x", "y")])
        ep = NavEnv(ConnectivityStore(tmp_path / "c")).episode({"scan": "stairs", "path": ["x", "y"]})
        (c,) = ep.candidates("x", elevation=0.25)
        assert c.elevation == pytest.approx(math.pi / 4 - 0.25, abs=1e-15)
        assert c.distance == pytest.approx(math.sqrt(2), abs=1e-15)


class TestDistances:
    def test_distances_under_the_perturbation(self, env):
        ep = env.episode(PER_BASED)
        assert ep.distance("a", "b") == 3.0  # a-e-f-b
        assert ep.distance("a", "d") == 5.0
        assert ep.distance_to_goal("g") == 2.0
        full = env.episode(PER_BASED, graph="full")
        assert full.distance("a", "b") == 1.0 and full.distance("a", "d") == 3.0

    def test_shortest_path_and_teacher(self, env):
        ep = env.episode(PER_BASED)
        # Ties: a-e-f-b-c-d and a-e-f-g-c-d are both 5 m; f's first neighbour towards d
        # (adjacency order b, e, g of the file) wins.
        assert ep.shortest_path("a", "d") == ["a", "e", "f", "b", "c", "d"]
        assert ep.teacher("a") == "e" and ep.teacher("b") == "c" and ep.teacher("d") == "d"
        assert env.episode(PER_FREE).teacher("a") == "b"

    def test_unreachable(self, tmp_path):
        write_scan(tmp_path / "c", "two", {"x": (0, 0), "y": (1, 0), "z": (5, 5)}, [("x", "y")])
        ep = NavEnv(ConnectivityStore(tmp_path / "c")).episode({"scan": "two", "path": ["x", "y"]})
        assert ep.distance("x", "z") == math.inf
        assert ep.teacher("z") is None
        with pytest.raises(nx.NetworkXNoPath):
            ep.shortest_path("x", "z")

    def test_unknown_viewpoint(self, env):
        with pytest.raises(nx.NodeNotFound, match="zz is not a viewpoint of scan house"):
            env.episode(PER_FREE).neighbours("zz")

    def test_trajectory_faces_each_next_viewpoint(self, env):
        ep = env.episode(PER_BASED)
        traj = ep.trajectory(["a", "e", "e", "f"])
        assert [s[0] for s in traj] == ["a", "e", "e", "f"]
        assert traj[0][1] == 1.25  # the entry's heading
        assert traj[1][1] == pytest.approx(math.pi, abs=1e-15)  # a -> e is -y
        assert traj[2][1] == traj[1][1]
        assert traj[3][1] == pytest.approx(math.pi / 2, abs=1e-15)


class TestTablesComputedOnce:
    def test_scan_table_and_edge_rows_are_cached(self, env):
        ep1, ep2 = env.episode(PER_BASED), env.episode(dict(PER_BASED, path_id=5))
        assert ep1.tables is ep2.tables
        assert ep1.tables.dist is ep2.tables.dist
        assert ep1.distances is ep2.distances  # the same deleted edge
        assert ep1.distances.row(0) is ep2.distances.row(0)

    def test_bridge_rows(self, env):
        ep = env.episode(dict(PER_BASED, perturbation={"deleted_edge": ["d", "t"]}))
        T = ep.tables
        row = ep.distances.row(T.index["a"])  # d-t is a bridge: t is cut off
        assert row[T.index["t"]] == math.inf and row[T.index["d"]] == 3.0

    def test_a_row_the_edge_cannot_change_is_the_full_row(self, tmp_path):
        # An equilateral triangle x, y, z (1 m sides): no shortest path from x uses y-z.
        tri = {"x": (0, 0), "y": (1, 0), "z": (0.5, math.sqrt(3) / 2)}
        write_scan(tmp_path / "c", "tri", tri, [("x", "y"), ("x", "z"), ("y", "z")])
        ep = NavEnv(ConnectivityStore(tmp_path / "c")).episode(
            {"scan": "tri", "path": ["x", "y"], "perturbation": {"deleted_edge": ["y", "z"]}})
        T = ep.tables
        assert np.shares_memory(ep.distances.row(T.index["x"]), T.dist)  # not recomputed
        assert not np.shares_memory(ep.distances.row(T.index["y"]), T.dist)
        assert ep.distance("y", "z") == pytest.approx(2.0, abs=1e-12)


@st.composite
def weighted_graphs(draw):
    n = draw(st.integers(2, 9))
    edges = draw(st.sets(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), min_size=1,
                         max_size=20))
    G = nx.Graph()
    G.add_nodes_from(range(n))
    for a, b in edges:
        if a != b:
            G.add_edge(a, b, weight=draw(st.sampled_from([0.5, 1.0, 1.5, 2.0, 2.5])))
    if G.number_of_edges() == 0:
        G.add_edge(0, 1, weight=1.0)
    return G


@pytest.mark.slow  # many random graphs against networkx: make test-fast leaves it out
@settings(max_examples=150, deadline=None)
@given(weighted_graphs(), st.data())
def test_edge_deleted_rows_match_networkx(G, data):
    T = ScanTables(G)
    full = dict(nx.all_pairs_dijkstra_path_length(G))
    for s in range(len(T.nodes)):
        for j, v in enumerate(T.nodes):
            assert T.row(s)[j] == pytest.approx(full[T.nodes[s]].get(v, math.inf), abs=1e-9)
    u, v = data.draw(st.sampled_from(sorted(G.edges)))
    H = G.copy()
    H.remove_edge(u, v)
    cut = T.without(T.index[u], T.index[v])
    for s in range(len(T.nodes)):
        expected = nx.single_source_dijkstra_path_length(H, T.nodes[s])
        row = cut.row(s)
        for j, y in enumerate(T.nodes):
            assert row[j] == pytest.approx(expected.get(y, math.inf), abs=1e-9)


def test_env_over_a_connectivity_store(tmp_path):
    write_scan(tmp_path / "conn", "house", HOUSE, HOUSE_EDGES)
    env = NavEnv(ConnectivityStore(tmp_path / "conn"))
    assert env.episode(PER_FREE).distance("e", "t") == 5.0


@pytest.mark.slow  # many random graphs against networkx: make test-fast leaves it out
@settings(max_examples=150, deadline=None)
@given(weighted_graphs(), st.data())
def test_rows_without_several_edges_match_networkx(G, data):
    """Edges removed one after the other give the distances of the graph without all of them."""
    T = ScanTables(G)
    edges = sorted(G.edges)
    cut = data.draw(st.lists(st.sampled_from(edges), min_size=2, max_size=min(3, len(edges)),
                             unique=True)) if len(edges) >= 2 else []
    if not cut:
        return
    H = G.copy()
    H.remove_edges_from(cut)
    tables = T.without_edges([(T.index[u], T.index[v]) for u, v in cut])
    for u, v in cut:
        assert not tables.has_edge(T.index[u], T.index[v])
        assert not tables.has_edge(T.index[v], T.index[u])
    for s in range(len(T.nodes)):
        expected = nx.single_source_dijkstra_path_length(H, T.nodes[s])
        row = tables.row(s)
        for j, y in enumerate(T.nodes):
            assert row[j] == pytest.approx(expected.get(y, math.inf), abs=1e-9)


def test_episode_with_two_deleted_edges(env):
    """House without a-b and f-b: from a, b is reached only by a-e-f-g-c-b (5 m)."""
    entry = house_entry(1, ["a", "e", "f", "g", "c", "b"],
                        perturbation={"deleted_edges": [["a", "b"], ["f", "b"]]})
    ep = env.episode(entry)
    assert ep.distance("a", "b") == 5.0 and ep.neighbours("b") == ["c"]
    assert ep.shortest_path("a", "b") == ["a", "e", "f", "g", "c", "b"]
    assert ep.deleted_edges == (("a", "b"), ("f", "b"))
    assert ep.is_deleted_edge("b", "f") and ep.is_deleted_edge("a", "b")
    assert not ep.is_navigable("b", "a") and not ep.is_navigable("f", "b")
    full = env.episode(entry, graph="full")
    assert full.deleted_edges == () and full.original_deleted_edges == ep.deleted_edges
