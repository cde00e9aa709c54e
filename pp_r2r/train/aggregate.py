"""Runs of several seeds: each cell's mean and standard deviation, and each variant against the
baseline of the same seed and starting checkpoint (no torch).

Pinned choices
--------------
* **A configuration** is a run's config less what does not change the experiment - the seed,
  threads, device, how often it saved or validated - and with its ``init`` checkpoint named by
  SHA-256 (so the same file under two paths is one starting point). Runs of one configuration
  are its seeds.
* **The standard deviation** is the sample one (``n - 1`` in the denominator), over the seeds.
* **Pairing.** A variant's run is paired with the ``baseline`` run of the same seed whose
  configuration is the same but for the variant's own knobs (``tau``, the ``lambda``s, the
  warm-up, the pool and perturbation settings): same data, same starting checkpoint, same
  iterations, same schedule.
* **The interval** is the 95% Student t interval of the mean paired difference over the seeds,
  ``mean(d) +- t_{0.975, n-1} sd(d) / sqrt(n)``. The unit of replication is the training run:
  what differs between two seeds is the whole training (initial order, sampled rollouts,
  dropout), while the validation episodes are the same for every run, so a bootstrap over
  episodes would measure only how the fixed validation set scores one pair of agents, not how
  much the comparison moves with the training seed. Pairing by seed removes the part of the
  seed-to-seed variation both variants share. With 3 seeds the interval is wide (``t_{0.975,2}
  = 4.30``) and rests on the differences being roughly normal; a bootstrap over 3 seeds would
  have only 10 distinct resamples and no better footing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

__all__ = ["CELLS", "Group", "group_runs", "mean_sd", "paired", "t_quantile", "t_cdf",
           "betainc"]

SPLITS = ("val_seen", "val_unseen")
SETTINGS = ("per-free", "per-based")
METRICS = ("NE", "SR", "SPL")
CELLS = tuple((sp, st, m) for st in SETTINGS for sp in SPLITS for m in METRICS)
"""``(split, setting, metric)`` of every number a run reports."""
_IGNORED = ("seed", "threads", "device", "save_every", "eval_every", "eval_paths",
            "eval_batch_size", "init")
_VARIANT_KNOBS = ("variant", "tau", "lambda_f", "lambda_p", "contrastive_warmup",
                  "perturb_prob", "pool_batch_size", "max_intra", "gt_policy")


# --- Student's t ---------------------------------------------------------------------------


def _betacf(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz)."""
    tiny, eps = 1e-300, 1e-15
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        m2 = 2 * m
        for aa in (m * (b - m) * x / ((qam + m2) * (a + m2)),
                   -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))):
            d = 1.0 + aa * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + aa / c
            c = c if abs(c) > tiny else tiny
            h *= d * c
        if abs(d * c - 1.0) < eps:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function ``I_x(a, b)``.

    >>> round(betainc(2.0, 3.0, 0.4), 10)  # 1 - (1 - x)^4 - 4 x (1 - x)^3 = 0.5248
    0.5248
    """
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
                     + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """``P(T <= t)`` for Student's t with ``df`` degrees of freedom.

    >>> round(t_cdf(1.0, 1), 10)  # Cauchy: 1/2 + atan(1)/pi
    0.75
    """
    tail = 0.5 * betainc(df / 2.0, 0.5, df / (df + t * t))
    return 1.0 - tail if t > 0 else tail


def t_quantile(p: float, df: float) -> float:
    """The ``p`` quantile of Student's t (bisection on :func:`t_cdf`), ``0.5 < p < 1``.

    >>> [round(t_quantile(0.975, df), 6) for df in (1, 2, 10, 30)]
    [12.706205, 4.302653, 2.228139, 2.042272]
    """
    if not 0.5 < p < 1.0:
        raise ValueError("p must lie in (0.5, 1)")
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if t_cdf(mid, df) < p else (lo, mid)
    return 0.5 * (lo + hi)


# --- groups of runs ------------------------------------------------------------------------


def mean_sd(values: Sequence[float]) -> tuple[float | None, float | None]:
    """The mean and the sample standard deviation (``None`` where undefined).

    >>> mean_sd([1.0, 2.0, 6.0])
    (3.0, 2.6457513110645907)
    >>> mean_sd([4.0])
    (4.0, None)
    """
    n = len(values)
    if n == 0:
        return None, None
    m = math.fsum(values) / n
    if n < 2:
        return m, None
    return m, math.sqrt(math.fsum((v - m) ** 2 for v in values) / (n - 1))


def paired(diffs: Sequence[float], level: float = 0.95) -> dict:
    """Mean of paired differences, its sample sd and the ``level`` t interval.

    >>> r = paired([1.0, 2.0, 6.0])
    >>> r["mean"], round(r["t"], 4), [round(x, 4) for x in r["ci"]]
    (3.0, 4.3027, [-3.5724, 9.5724])
    """
    n = len(diffs)
    m, sd = mean_sd(diffs)
    out = {"n": n, "mean": m, "sd": sd, "level": level, "t": None, "ci": None,
           "diffs": list(diffs)}
    if sd is not None:
        t = t_quantile(0.5 + level / 2.0, n - 1)
        half = t * sd / math.sqrt(n)
        out.update(t=t, ci=[m - half, m + half])
    return out


def metric(run: dict, cell: tuple[str, str, str]) -> float | None:
    split, setting, key = cell
    s = run["eval"].get(split, {}).get(setting)
    return None if s is None else s["metrics"][key]


def _config(run: dict) -> dict:
    cfg = {k: v for k, v in run["config"].items() if k not in _IGNORED}
    init = run.get("init")
    cfg["init"] = None if init is None else init.get("sha256")
    return cfg


def _key(cfg: dict, drop: Sequence[str] = ()) -> tuple:
    return tuple(sorted((k, repr(v)) for k, v in cfg.items() if k not in drop))


@dataclass
class Group:
    """The runs (seeds) of one configuration."""

    label: str
    variant: str
    config: dict
    runs: list
    """Sorted by seed."""

    @property
    def seeds(self) -> list[int]:
        return [r["seed"] for r in self.runs]

    def values(self, cell) -> list[float | None]:
        return [metric(r, cell) for r in self.runs]

    def by_seed(self, cell) -> dict[int, float]:
        return {r["seed"]: v for r in self.runs if (v := metric(r, cell)) is not None}

    def pair_key(self) -> tuple:
        return _key(self.config, _VARIANT_KNOBS)


def _labels(configs: list[dict]) -> list[str]:
    """The variant, and where one variant has several configurations what tells them apart."""
    labels = []
    for cfg in configs:
        same = [c for c in configs if c["variant"] == cfg["variant"]]
        differ = sorted(k for k in cfg if any(c.get(k) != cfg[k] for c in same))
        shown = ", ".join(f"{k}={str(cfg[k])[:8] if k == 'init' else cfg[k]}" for k in differ)
        labels.append(cfg["variant"] + (f" ({shown})" if shown else ""))
    return labels


def group_runs(runs: Sequence[dict]) -> list[Group]:
    """Runs grouped by configuration, in the order of the variants and then of first appearance.

    Raises
    ------
    ValueError
        Two runs of one configuration with the same seed.
    """
    from pp_r2r.train import VARIANTS

    order: dict[tuple, dict] = {}
    members: dict[tuple, list] = {}
    for run in runs:
        cfg = _config(run)
        k = _key(cfg)
        order.setdefault(k, cfg)
        members.setdefault(k, []).append(run)
    keys = sorted(order, key=lambda k: VARIANTS.index(order[k]["variant"]))
    labels = _labels([order[k] for k in keys])
    groups = []
    for k, label in zip(keys, labels):
        rs = sorted(members[k], key=lambda r: r["seed"])
        seeds = [r["seed"] for r in rs]
        if len(set(seeds)) != len(seeds):
            dup = next(s for s in seeds if seeds.count(s) > 1)
            names = [r.get("name", "?") for r in rs if r["seed"] == dup]
            raise ValueError(f"runs {', '.join(names)} have one configuration and the same seed "
                             f"{dup} - pass each run once")
        groups.append(Group(label, order[k]["variant"], order[k], rs))
    return groups


def baseline_of(group: Group, groups: Sequence[Group]) -> Group | None:
    """The baseline group ``group`` is paired with (see the module's pinned choices)."""
    if group.variant == "baseline":
        return None
    return next((g for g in groups if g.variant == "baseline"
                 and g.pair_key() == group.pair_key()), None)


def comparison(group: Group, base: Group, cell) -> dict:
    """:func:`paired` over the seeds both groups have, with the seeds."""
    a, b = group.by_seed(cell), base.by_seed(cell)
    seeds = sorted(set(a) & set(b))
    return dict(paired([a[s] - b[s] for s in seeds]), seeds=seeds)
