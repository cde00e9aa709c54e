"""Score a trajectory on a navigation episode: every metric of :mod:`pp_r2r.core.metrics` at once.

See :mod:`pp_r2r.evaluate` for the pinned choices (agent path, invalid moves, unreachable
viewpoints) that :class:`Scorer` implements.
"""

from __future__ import annotations

import math

import numpy as np

from pp_r2r.core import metrics
from pp_r2r.core.navigation import NavEpisode
from pp_r2r.errors import EvalError

__all__ = ["Scorer"]


class Scorer:
    """Scores trajectories of one episode, sharing the reference's distance rows."""

    def __init__(self, ep: NavEpisode):
        self.ep = ep
        T = self.T = ep.tables
        self.dist = ep.distances
        self.R = [T.index[v] for v in ep.reference]
        self.rows = np.stack([self.dist.row(r) for r in self.R])  # |R| x n
        self.goal_row = self.rows[-1]
        self.start = self.R[0]
        self.shortest = float(self.goal_row[self.start])
        self.ref_length = math.fsum(T.weights[a][b] for a, b in zip(self.R, self.R[1:]))
        self.deleted = frozenset(
            frozenset((T.index[u], T.index[v])) for u, v in ep.original_deleted_edges
        )

    def _euclid(self, a, b) -> float:
        return float(np.linalg.norm(self.T.positions[a] - self.T.positions[b]))

    def score(self, traj: list, where: str) -> dict:
        T, ep = self.T, self.ep
        raw = []
        for k, step in enumerate(traj):
            i = T.index.get(step[0])
            if i is None:
                what = "an excluded" if step[0] in T.G.graph.get("excluded", ()) else "not a"
                raise EvalError(
                    f"{where}: field 'trajectory[{k}]': {step[0]} is {what} viewpoint of scan "
                    f"{ep.scan}"
                )
            raw.append(i)
        if raw[0] != self.start:
            raise EvalError(
                f"{where}: field 'trajectory[0]': {traj[0][0]} is not the episode's start "
                f"{ep.start} - trajectories must include the start viewpoint"
            )
        # Merge stays, remembering at which trajectory step each move arrives.
        P, arrive = [raw[0]], [0]
        for k, i in enumerate(raw[1:], 1):
            if i != P[-1]:
                P.append(i)
                arrive.append(k)
        invalid, deleted_moves = [], 0
        has_edge, weights = self.dist.has_edge, T.weights

        def move_length(a: int, b: int) -> float:
            if has_edge(a, b):
                return weights[a][b]
            d = float(self.dist.row(a)[b])  # a jump: charged its shortest-path distance
            return d if math.isfinite(d) else self._euclid(a, b)

        for n in range(1, len(P)):
            a, b = P[n - 1], P[n]
            along_deleted = frozenset((a, b)) in self.deleted
            deleted_moves += along_deleted
            if not has_edge(a, b):
                invalid.append({
                    "step": arrive[n], "from": T.nodes[a], "to": T.nodes[b],
                    "reason": "deleted_edge" if along_deleted else "not_neighbour",
                })
        tl = metrics.trajectory_length(P, move_length)
        to_goal = self.goal_row[P]
        reachable = np.isfinite(to_goal)
        final_reachable = bool(reachable[-1])
        ne = float(to_goal[-1]) if final_reachable else self._euclid(P[-1], self.R[-1])
        oe = float(to_goal[reachable].min())  # the start always reaches the goal
        succeeded = final_reachable and metrics.success(ne)
        costs = self.rows[:, P].T
        if not np.isfinite(costs).all():
            eu = np.linalg.norm(
                T.positions[P][:, None, :] - T.positions[self.R][None, :, :], axis=2
            )
            costs = np.where(np.isfinite(costs), costs, eu)
        costs = costs.tolist()
        nd = metrics.ndtw(costs)
        return {
            "trajectory_length": tl,
            "nav_error": ne,
            "oracle_error": oe,
            "success": succeeded,
            "oracle_success": metrics.success(oe),
            "spl": metrics.spl(succeeded, self.shortest, tl),
            "spl_gt": metrics.spl(succeeded, self.ref_length, tl),
            "ndtw": nd,
            "sdtw": metrics.sdtw(succeeded, nd),
            "cls": metrics.cls(costs, tl, self.ref_length),
            "shortest_distance": self.shortest,
            "reference_length": self.ref_length,
            "goal_reachable": final_reachable,
            "steps": len(traj) - 1,
            "moves": len(P) - 1,
            "invalid_moves": invalid,
            "num_invalid_moves": len(invalid),
            "deleted_edge_moves": deleted_moves,
        }
