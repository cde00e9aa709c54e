"""Navigation metrics of one episode: TL, NE, SR, OSR, SPL, nDTW, SDTW and CLS.

Every function is small and pure. Distances come in as a callable ``distance(a, b)`` (the
shortest-path length on the episode's graph, in metres) or, for the path-alignment metrics, as
a cost matrix ``costs[i][j] = distance(prediction[i], reference[j])`` (see
:func:`cost_matrix`), so that a caller with a distance table pays for each distance once.

Definitions
-----------
With ``P = (p_0, ..., p_n)`` the agent's path (its trajectory's viewpoints, consecutive repeats
merged: see :func:`collapse_stays`), ``R = (r_0, ..., r_m)`` the reference path, ``g = r_m`` the
goal, ``d`` the shortest-path distance and ``d_th = 3`` m:

* **TL** (trajectory length): ``sum_i d(p_i, p_{i+1})``, the path's length
  (:func:`pp_r2r.core.graph.path_length` with ``d`` as the length of a step). On a valid trajectory every term is
  an edge length; a jump is charged its shortest-path distance, as the Matterport3D evaluator
  (``tasks/R2R/eval.py``) does.
* **NE** (navigation error): ``d(p_n, g)``.
* **SR** (success): ``NE < d_th``, strictly, as in the Matterport3D evaluator.
* **OSR** (oracle success): ``min_i d(p_i, g) < d_th``.
* **SPL**: ``SR * L / max(TL, L)`` (Anderson et al., 2018). Two reference lengths ``L`` are in
  use: the shortest start-goal distance ``d(r_0, g)`` (Matterport3D, EnvDrop,
  Recurrent-VLN-BERT: ``SPL``) and the reference path's length (HAMT, DUET: ``SPL_gt``).
* **nDTW**: ``exp(-DTW(P, R) / (d_th |R|))``, DTW the dynamic-time-warping cost with ``d`` as
  the cost of matching two nodes (Ilharco et al., 2019). **SDTW** = ``SR * nDTW``.
* **CLS** (Jain et al., 2019): path coverage ``PC = mean_{r in R} exp(-d(r, P) / d_th)`` with
  ``d(r, P) = min_i d(r, p_i)``; expected length ``EPL = PC * PL(R)``; length score
  ``LS = EPL / (EPL + |EPL - PL(P)|)``; ``CLS = PC * LS``.

Pinned choices
--------------
* A ratio whose denominator is 0 takes its limit for a perfect agent: ``SPL`` is ``SR`` when
  ``TL = L = 0`` and ``LS`` is 1 when ``EPL = PL(P) = 0``. Neither happens on R2R, whose goals
  differ from their starts.
* SDTW uses the strict ``SR`` above; r4r's ``dtw.py`` counts ``d(p_n, g) <= d_th`` as success.
  The two differ only for an agent that stops exactly 3 m from the goal.

References
----------
.. [1] P. Anderson et al., "On Evaluation of Embodied Navigation Agents", 2018 (SPL).
.. [2] G. Ilharco et al., "General Evaluation for Instruction Conditioned Navigation using
   Dynamic Time Warping", 2019 (nDTW, SDTW).
.. [3] V. Jain et al., "Stay on the Path: Instruction Fidelity in Vision-and-Language
   Navigation", ACL 2019 (CLS).

Examples
--------
On a path graph 0-1-2-3-4 with 1 m edges, an agent that stops one node short of the goal:

>>> import networkx as nx
>>> from pp_r2r.core.graph import path_length
>>> G = nx.path_graph(5)
>>> table = dict(nx.all_pairs_shortest_path_length(G))
>>> d = lambda a, b: float(table[a][b])
>>> P, R = [0, 1, 2, 3], [0, 1, 2, 3, 4]
>>> path_length(d, P), navigation_error(P, 4, d), success(navigation_error(P, 4, d))
(3.0, 1.0, True)
>>> spl(True, d(0, 4), path_length(d, P))
1.0
>>> C = cost_matrix(P, R, d)
>>> dtw(C), round(ndtw(C), 6)
(1.0, 0.935507)
>>> round(cls(C, path_length(d, P), 4.0), 6)
0.782876
"""

import math
from typing import Callable, Hashable, List, Sequence

__all__ = [
    "SUCCESS_DISTANCE",
    "collapse_stays",
    "navigation_error",
    "oracle_error",
    "success",
    "spl",
    "cost_matrix",
    "dtw",
    "ndtw",
    "sdtw",
    "coverage",
    "length_score",
    "cls",
]

SUCCESS_DISTANCE = 3.0
"""``d_th``: success radius of SR, OSR and SDTW, and the CLS/nDTW threshold, in metres."""

Distance = Callable[[Hashable, Hashable], float]


def collapse_stays(path: Sequence) -> list:
    """``path`` with consecutive repeats merged: the sequence of viewpoints visited.

    A submission trajectory repeats a viewpoint when the agent turns in place; the path it
    walked does not.

    >>> collapse_stays(["a", "a", "b", "b", "b", "a"])
    ['a', 'b', 'a']
    """
    out = []
    for v in path:
        if not out or out[-1] != v:
            out.append(v)
    return out


def navigation_error(path: Sequence, goal: Hashable, distance: Distance) -> float:
    """NE: the distance from the last viewpoint of ``path`` to ``goal``.

    >>> navigation_error([0, 3, 5], 7, lambda a, b: float(abs(a - b)))
    2.0
    """
    return distance(path[-1], goal)


def oracle_error(path: Sequence, goal: Hashable, distance: Distance) -> float:
    """The smallest distance to ``goal`` along ``path`` (its stop-at-best error).

    >>> oracle_error([0, 6, 5], 7, lambda a, b: float(abs(a - b)))
    1.0
    """
    return min(distance(v, goal) for v in path)


def success(error: float, threshold: float = SUCCESS_DISTANCE) -> bool:
    """``error < threshold``, strictly (SR from NE, OSR from the oracle error).

    >>> success(2.99), success(3.0)
    (True, False)
    """
    return error < threshold


def spl(succeeded: bool, reference_length: float, length: float) -> float:
    """Success weighted by path length: ``S * L / max(TL, L)``.

    ``reference_length`` is ``L`` (the shortest start-goal distance for ``SPL``, the reference
    path's length for ``SPL_gt``), ``length`` the trajectory length TL. With ``TL = L = 0`` the
    ratio is taken as 1.

    >>> spl(True, 10.0, 12.5), spl(True, 10.0, 8.0), spl(False, 10.0, 10.0)
    (0.8, 1.0, 0.0)
    """
    if not succeeded:
        return 0.0
    denominator = max(length, reference_length)
    return 1.0 if denominator == 0 else reference_length / denominator


def cost_matrix(prediction: Sequence, reference: Sequence, distance: Distance) -> List[List[float]]:
    """``costs[i][j] = distance(prediction[i], reference[j])``.

    >>> cost_matrix([0, 2], [0, 1, 2], lambda a, b: float(abs(a - b)))
    [[0.0, 1.0, 2.0], [2.0, 1.0, 0.0]]
    """
    return [[distance(p, r) for r in reference] for p in prediction]


def dtw(costs: Sequence[Sequence[float]]) -> float:
    """Dynamic-time-warping cost of aligning the rows (prediction) with the columns (reference).

    ``DTW[i][j] = costs[i][j] + min(DTW[i-1][j], DTW[i][j-1], DTW[i-1][j-1])``, the first cell
    its own cost; the result is the last cell. Both paths are matched from start to end.

    >>> dtw([[0.0, 1.0, 2.0], [2.0, 1.0, 0.0]])  # 0-2 against 0-1-2: node 1 is 1 m off either
    1.0

    Notes
    -----
    ``O(|P| |R|)`` time, ``O(|R|)`` memory.
    """
    inf = math.inf
    prev = [inf] * (len(costs[0]) + 1)
    prev[0] = 0.0
    for row in costs:
        cur = [inf]
        left = inf
        for j, c in enumerate(row):
            diag, up = prev[j], prev[j + 1]
            best = diag if diag < up else up
            if left < best:
                best = left
            left = c + best
            cur.append(left)
        prev = cur
    return prev[-1]


def ndtw(costs: Sequence[Sequence[float]], threshold: float = SUCCESS_DISTANCE) -> float:
    """Normalised DTW: ``exp(-DTW / (threshold * |R|))``, ``|R|`` the number of columns.

    >>> ndtw([[0.0, 1.0, 2.0], [2.0, 1.0, 0.0]]) == math.exp(-1 / 9)
    True
    """
    return math.exp(-dtw(costs) / (threshold * len(costs[0])))


def sdtw(succeeded: bool, ndtw_value: float) -> float:
    """Success weighted by normalised DTW: ``SR * nDTW``.

    >>> sdtw(True, 0.75), sdtw(False, 0.75)
    (0.75, 0.0)
    """
    return ndtw_value if succeeded else 0.0


def coverage(costs: Sequence[Sequence[float]], threshold: float = SUCCESS_DISTANCE) -> float:
    """Path coverage ``PC``: mean over reference nodes ``r`` of ``exp(-d(r, P) / threshold)``.

    ``d(r, P)`` is the smallest cost in ``r``'s column.

    >>> coverage([[0.0, 3.0]]) == (1 + math.exp(-1)) / 2
    True
    """
    columns = range(len(costs[0]))
    return math.fsum(
        math.exp(-min(row[j] for row in costs) / threshold) for j in columns
    ) / len(costs[0])


def length_score(path_coverage: float, length: float, reference_length: float) -> float:
    """CLS's length score ``LS = EPL / (EPL + |EPL - PL|)``, ``EPL = PC * PL(R)``.

    ``length`` is ``PL(P)``, ``reference_length`` ``PL(R)``; 1 when ``EPL = PL = 0``.

    >>> length_score(1.0, 10.0, 10.0), length_score(0.5, 10.0, 10.0)
    (1.0, 0.5)
    """
    expected = path_coverage * reference_length
    denominator = expected + abs(expected - length)
    return 1.0 if denominator == 0 else expected / denominator


def cls(
    costs: Sequence[Sequence[float]],
    length: float,
    reference_length: float,
    threshold: float = SUCCESS_DISTANCE,
) -> float:
    """Coverage weighted by length score: ``CLS = PC * LS`` (Jain et al., 2019).

    Parameters
    ----------
    costs : matrix
        ``costs[i][j] = d(p_i, r_j)`` (see :func:`cost_matrix`).
    length, reference_length : float
        ``PL(P)`` (the trajectory length) and ``PL(R)`` (the reference path's length).
    threshold : float
        ``d_th`` in metres.

    Examples
    --------
    The reference itself scores 1; half of it, walked exactly, scores less:

    >>> C = [[0.0, 1.0, 2.0], [1.0, 0.0, 1.0], [2.0, 1.0, 0.0]]  # 0-1-2 on a line, 1 m apart
    >>> cls(C, 2.0, 2.0)
    1.0
    >>> round(cls(C[:2], 1.0, 2.0), 6)
    0.625428
    """
    pc = coverage(costs, threshold)
    return pc * length_score(pc, length, reference_length)
