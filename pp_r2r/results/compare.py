"""Two predictions files on the same instructions: every metric's difference with a paired
bootstrap interval (``pp-r2r eval --against``).

For each metric, ``d_i = a_i - b_i`` is instruction ``i``'s value under predictions A minus
its value under B (TL and NE in metres, the rates in percent: a success is 100). The
difference reported is ``mean(A) - mean(B)``. The interval is the percentile bootstrap:
a :func:`numpy.random.default_rng` Generator seeded with ``seed`` draws, for each of
``resamples`` resamples in turn, ``n`` instruction indices with ``rng.integers(0, n, size=n)``
(the same indices for every metric: the pairing), and the interval is
``numpy.percentile(means, [2.5, 97.5])`` of the resampled means of ``d`` (numpy's default,
linear, interpolation) for the 95 % level. ``differ`` is the share of instructions (percent)
whose value of the metric is not the same under A and B.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from pp_r2r.core.scoring import METRICS, metric_means

__all__ = ["SEED", "RESAMPLES", "LEVEL", "values", "bootstrap_interval", "paired_comparison"]

SEED = 0
"""The default seed of the bootstrap's Generator."""
RESAMPLES = 1000
"""The default number of bootstrap resamples."""
LEVEL = 95.0
"""The interval's level, percent."""


def values(records: Sequence[dict]) -> np.ndarray:
    """One row per record, one column per metric of :data:`METRICS`, in the summary's units
    (:func:`pp_r2r.core.scoring.metric_means` of the record alone)."""
    rows = (metric_means([r]) for r in records)
    return np.array([[row[m] for m in METRICS] for row in rows], dtype=float)


def bootstrap_interval(d: np.ndarray, *, resamples: int = RESAMPLES, seed: int = SEED,
                       level: float = LEVEL) -> np.ndarray:
    """The percentile bootstrap interval of the mean of each column of ``d`` (``n`` rows),
    drawn as the module's docstring says: a ``(2, columns)`` array, low row then high.

    >>> bootstrap_interval(np.array([[1.0], [1.0], [1.0]]), resamples=10).tolist()
    [[1.0], [1.0]]
    """
    if resamples < 1:
        raise ValueError("resamples must be at least 1")
    rng = np.random.default_rng(seed)
    n = len(d)
    means = np.empty((resamples, d.shape[1]))
    for r in range(resamples):
        # the mean of d over the drawn indices, as counts (a copy of d per resample is slower)
        means[r] = np.bincount(rng.integers(0, n, size=n), minlength=n) @ d / n
    tail = (100.0 - level) / 2
    return np.percentile(means, [tail, 100.0 - tail], axis=0)


def paired_comparison(a: Sequence[dict], b: Sequence[dict], *, resamples: int = RESAMPLES,
                      seed: int = SEED) -> dict:
    """The ``comparison`` of two lists of records of the same instructions, in the same order.

    Raises ``ValueError`` if the two lists do not name the same instructions in order.
    """
    if [r["instr_id"] for r in a] != [r["instr_id"] for r in b] or not a:
        raise ValueError("the two record lists must score the same instructions in order")
    va, vb = values(a), values(b)
    low, high = bootstrap_interval(va - vb, resamples=resamples, seed=seed)
    ma, mb = metric_means(a), metric_means(b)
    out = {}
    for j, m in enumerate(METRICS):
        out[m] = {"A": ma[m], "B": mb[m], "difference": ma[m] - mb[m],
                  "interval": [float(low[j]), float(high[j])],
                  "differ": 100.0 * float(np.mean(va[:, j] != vb[:, j]))}
    return {"metrics": out, "bootstrap": {"resamples": resamples, "seed": seed, "level": LEVEL,
                                          "method": "percentile"}}
