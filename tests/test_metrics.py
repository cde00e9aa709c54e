"""The metric functions of ``pp_r2r.core.metrics`` on hand-worked numbers."""

from __future__ import annotations

import math

import networkx as nx
import pytest

from pp_r2r.core import metrics as M
from pp_r2r.core.graph import path_length


def line(n):
    """Viewpoints 0..n-1 on a line, 1 m apart: ``d(a, b) = |a - b|``."""
    return lambda a, b: float(abs(a - b))


class TestCollapseStays:
    def test_merges_consecutive_repeats_only(self):
        assert M.collapse_stays([1, 1, 2, 1, 1]) == [1, 2, 1]

    def test_single_viewpoint(self):
        assert M.collapse_stays(["a", "a"]) == ["a"]


class TestLengthsAndErrors:
    def test_the_trajectory_length_sums_distances(self):
        assert path_length(line(6), [0, 2, 2, 5]) == 5.0

    def test_trajectory_length_of_a_stop(self):
        assert path_length(line(6), [3]) == 0.0

    def test_navigation_error_is_the_last_viewpoint_s(self):
        assert M.navigation_error([0, 4, 1], 5, line(6)) == 4.0

    def test_oracle_error_is_the_best_along_the_way(self):
        assert M.oracle_error([0, 4, 1], 5, line(6)) == 1.0


class TestSuccess:
    @pytest.mark.parametrize(
        "error, expected", [(0.0, True), (2.999, True), (3.0, False), (7, False)]
    )
    def test_strictly_below_three_metres(self, error, expected):
        assert M.success(error) is expected

    def test_threshold_parameter(self):
        assert M.success(1.5, threshold=1.0) is False


class TestSPL:
    def test_longer_than_reference(self):
        assert M.spl(True, 6.0, 8.0) == 0.75

    def test_shorter_than_reference_is_capped_at_one(self):
        assert M.spl(True, 6.0, 4.0) == 1.0

    def test_failure_scores_zero(self):
        assert M.spl(False, 6.0, 6.0) == 0.0

    def test_zero_lengths_take_the_limit(self):
        assert M.spl(True, 0.0, 0.0) == 1.0


class TestDTW:
    def test_identical_paths(self):
        C = M.cost_matrix([0, 1, 2], [0, 1, 2], line(3))
        assert M.dtw(C) == 0.0 and M.ndtw(C) == 1.0

    def test_hand_worked_alignment(self):
        # P = 0-1-3 against R = 0-1-2-3: the cells (0,0) (1,1) then 1->2 (1 m) or 3->2 (1 m),
        # then (3,3): DTW = 1.
        C = M.cost_matrix([0, 1, 3], [0, 1, 2, 3], line(4))
        assert M.dtw(C) == 1.0
        assert M.ndtw(C) == pytest.approx(math.exp(-1 / 12), abs=1e-15)

    def test_a_stop_against_a_path(self):
        # The start is matched with every reference node: 0 + 1 + 2 = 3.
        C = M.cost_matrix([0], [0, 1, 2], line(3))
        assert M.dtw(C) == 3.0
        assert M.ndtw(C) == pytest.approx(math.exp(-3 / 9), abs=1e-15)

    def test_sdtw(self):
        assert M.sdtw(True, 0.5) == 0.5 and M.sdtw(False, 0.5) == 0.0

    def test_r4r_published_example(self):
        # The doctest of r4r's dtw.py (Ilharco et al.'s reference code): 3.0 and 0.7788...
        G = nx.grid_graph([3, 4])
        table = dict(nx.all_pairs_shortest_path_length(G))
        d = lambda a, b: float(table[a][b])  # noqa: E731
        prediction = [(0, 0), (1, 0), (2, 0), (3, 0)]
        reference = [(0, 0), (1, 0), (2, 1), (3, 2)]
        C = M.cost_matrix(prediction, reference, d)
        assert M.dtw(C) == 3.0
        assert M.ndtw(C) == pytest.approx(0.77880078307140488, abs=1e-12)


class TestCLS:
    def test_coverage_hand_worked(self):
        # P = 0-1 against R = 0-1-2-3: nodes 2, 3 are 1 m and 2 m off.
        C = M.cost_matrix([0, 1], [0, 1, 2, 3], line(4))
        assert M.coverage(C) == pytest.approx(
            (2 + math.exp(-1 / 3) + math.exp(-2 / 3)) / 4, abs=1e-15
        )

    def test_length_score(self):
        assert M.length_score(1.0, 3.0, 3.0) == 1.0
        # EPL = 0.5 * 4 = 2, PL = 3: 2 / (2 + 1)
        assert M.length_score(0.5, 3.0, 4.0) == pytest.approx(2 / 3, abs=1e-15)

    def test_length_score_zero_lengths(self):
        assert M.length_score(1.0, 0.0, 0.0) == 1.0
        assert M.length_score(1.0, 2.0, 0.0) == 0.0

    def test_cls_hand_worked(self):
        C = M.cost_matrix([0, 1], [0, 1, 2, 3], line(4))
        pc = (2 + math.exp(-1 / 3) + math.exp(-2 / 3)) / 4
        epl = pc * 3
        assert M.cls(C, 1.0, 3.0) == pytest.approx(pc * epl / (epl + abs(epl - 1)), abs=1e-15)

    def test_cls_of_the_reference_is_one(self):
        C = M.cost_matrix([0, 1, 2], [0, 1, 2], line(3))
        assert M.cls(C, 2.0, 2.0) == 1.0

    @pytest.mark.parametrize(
        "prediction, expected",
        [
            ([(0, 0), (0, 1), (1, 1), (2, 1), (3, 1), (3, 2)], 0.81994915125863865),
            ([(0, 1), (1, 1), (2, 1), (3, 1)], 0.44197196102702557),
        ],
    )
    def test_r4r_published_examples(self, prediction, expected):
        # The doctest of r4r's cls.py (Jain et al.'s reference code). It calls
        # cls(reference, prediction) on a __call__(prediction, reference): its numbers score the
        # doctest's "reference" as the agent's path. (The first pair is symmetric.)
        G = nx.grid_graph([3, 4])
        table = dict(nx.all_pairs_shortest_path_length(G))
        d = lambda a, b: float(table[a][b])  # noqa: E731
        reference = [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2), (3, 2)]
        agent, ref = reference, prediction
        C = M.cost_matrix(agent, ref, d)
        value = M.cls(C, path_length(d, agent), path_length(d, ref))
        assert value == pytest.approx(expected, abs=1e-12)

    def test_cls_is_not_symmetric(self):
        G = nx.grid_graph([3, 4])
        table = dict(nx.all_pairs_shortest_path_length(G))
        d = lambda a, b: float(table[a][b])  # noqa: E731
        P = [(0, 1), (1, 1), (2, 1), (3, 1)]
        R = [(0, 0), (1, 0), (1, 1), (2, 1), (2, 2), (3, 2)]
        # PC = (e^-1/3 + e^-1/3 + 1 + 1 + e^-1/3 + e^-1/3) / 6, EPL = 5 PC, PL = 3
        pc = (2 + 4 * math.exp(-1 / 3)) / 6
        epl = 5 * pc
        expected = pc * epl / (epl + abs(epl - 3))
        assert M.cls(M.cost_matrix(P, R, d), 3.0, 5.0) == pytest.approx(expected, abs=1e-15)
