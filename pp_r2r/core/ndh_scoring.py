"""Scoring NDH episodes: Goal Progress and HAMT's success in the goal region on top of
:class:`~pp_r2r.core.scoring.Scorer` (the fields of an NDH entry: :mod:`pp_r2r.core.ndh`)."""

import math
from typing import List, Mapping, Sequence

import numpy as np

from pp_r2r.core.ndh import goal_progress
from pp_r2r.core.scoring import Scorer, _mean

__all__ = ["NDH_METRICS", "NDHScorer", "ndh_means"]

NDH_METRICS = ("GP", "SR_region", "OSR_region", "SPL_region")
"""What an NDH summary adds: Goal Progress (m, CVDN), and success in the goal region (%, HAMT's
CVDN code: the final / any viewpoint in ``end_panos``, SPL against ``min_e d(start, e)``)."""
_RECORD = {"GP": "goal_progress", "SR_region": "region_success",
           "OSR_region": "region_oracle_success", "SPL_region": "region_spl"}


class NDHScorer(Scorer):
    """:class:`~pp_r2r.core.scoring.Scorer` for an NDH episode whose reference is the chosen
    path, adding Goal Progress and HAMT's success in the goal region to every record.

    Every distance is on the episode's scoring graph (the scan's without the deleted edges, or
    the whole scan's with ``graph="full"``), as the other metrics are. A region viewpoint that
    the graph cannot reach from a viewpoint is, as the goal is in
    :mod:`pp_r2r.core.scoring`, that far in a straight line, so GP stays finite.

    Parameters
    ----------
    ep, cuts, invalid_moves
        As for :class:`~pp_r2r.core.scoring.Scorer`.
    end_panos : sequence of str
        The goal region (viewpoints that are not the scan's are left out).
    """

    def __init__(self, ep, end_panos: Sequence[str], cuts=None, invalid_moves: str = "refuse"):
        super().__init__(ep, cuts, invalid_moves)
        T = self.T
        self.region = sorted({T.index[e] for e in end_panos if e in T.index})
        if not self.region:
            raise ValueError(f"no viewpoint of end_panos is one of scan {ep.scan}")
        rows = np.stack([self.dist.row(e) for e in self.region])  # |E| x n
        eu = np.linalg.norm(T.positions[None, :, :] - T.positions[self.region][:, None, :],
                            axis=2)
        self.to_region = np.where(np.isfinite(rows), rows, eu).min(axis=0)  # n
        self.region_reachable = bool(np.isfinite(rows[:, self.start]).any())

    def _path_scores(self, P: List[int]) -> dict:
        out = super()._path_scores(P)
        start_d = float(self.to_region[self.start])
        region = set(self.region)
        succeeded = P[-1] in region
        out["goal_progress"] = goal_progress(start_d, float(self.to_region[P[-1]]))
        out["region_distance"] = start_d
        out["region_success"] = succeeded
        out["region_oracle_success"] = any(i in region for i in P)
        tl = out["trajectory_length"]
        out["region_spl"] = float(succeeded) * start_d / max(tl, start_d, 0.01)
        out["region_reachable"] = self.region_reachable
        return out


def ndh_means(records: Sequence[Mapping]) -> dict:
    """:data:`NDH_METRICS` over NDH records: GP's mean in metres, the rates in percent.

    >>> ndh_means([{"goal_progress": 4.0, "region_success": True,
    ...             "region_oracle_success": True, "region_spl": 0.5},
    ...            {"goal_progress": -1.0, "region_success": False,
    ...             "region_oracle_success": True, "region_spl": 0.0}])
    {'GP': 1.5, 'SR_region': 50.0, 'OSR_region': 100.0, 'SPL_region': 25.0}
    """
    out = {"GP": _mean(r["goal_progress"] for r in records)}
    for key in NDH_METRICS[1:]:
        out[key] = 100.0 * _mean(float(r[_RECORD[key]]) for r in records)
    if not all(map(math.isfinite, out.values())):  # pragma: no cover - finite by construction
        raise ValueError("an NDH mean is not finite")
    return out
