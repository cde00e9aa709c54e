"""Progressive perturbed-trajectory augmentation (Algorithm 2; no torch).

At each training iteration ``n`` the agent's sampled rollouts on R2R instructions are matched
against their ground truth; a trajectory that has followed the ground truth up to ``c_t`` and
chooses ``c_{t+1}`` at a step ``t`` that Algorithm 1 and the radius rule allow is *perturbed*
there (the edge is cut, see :mod:`pp_r2r.train.env`), and the perturbed trajectory - the
instruction, the deleted edge and the perturbation-aware ground truth of Eq. 2-3 - joins
``M_n^p``. After the iteration ``M_n^p`` is added to the pool ``M_{n-1}^p``, which later
iterations train on (:class:`PerturbedPool`). The pool therefore grows only with the trajectories
the agent already follows, and with more of them as it learns.

Pinned choices
--------------
* **match**: a sampled trajectory matches its ground truth ``p`` at step ``t`` when its first
  ``t + 1`` viewpoints are ``p[0..t]`` and its action at ``c_t`` is ``p[t + 1]``
  (:func:`gt_matched`): a partial overlap of the ground truth from its start.
* **which step**: each R2R item of a batch is planned one step ``t``, with probability
  ``perturb_prob``, uniformly among the deletable steps of its path (:func:`plan_perturbations`),
  so that perturbations fall at the beginning, middle and end of paths alike; an item is cut at
  most once per rollout.
* **perturbed entries** are the PP-R2R entries ``pp-r2r build --gt-policy POLICY`` writes for
  the same step (:func:`perturbed_entry`: same ``path_id``, ``path``, ``perturbation``), so a
  pool item is an episode of the benchmark's train split. The ground-truth policy
  (:data:`pp_r2r.core.perturb.POLICIES`) is the table's (:class:`PerturbationTable`); the training
  loop takes the dataset's (its manifest's ``config.gt_policy``) unless told otherwise.
* **one cut per rollout**: an online cut deletes one edge, as in the paper, whatever the
  dataset's ``--deletions K``. ``K`` only shapes the PP-R2R episodes the agent trains on (the
  ``non-progressive`` variant's pool is the dataset's train split) and is evaluated on; a pool
  item of Algorithm 2 is always a one-deletion (``K = 1``) entry of the same policy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np

from pp_r2r.core.entry import episode_entry
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.core.perturb import Perturbation, Perturber, check_policy, scan_radius
from pp_r2r.train.data import Item

__all__ = [
    "PerturbationTable",
    "cut_entry",
    "perturbed_entry",
    "perturbed_item",
    "gt_matched",
    "plan_perturbations",
    "PoolRecord",
    "PerturbedPool",
]


class PerturbationTable:
    """Algorithm 1 with the radius rule on R2R paths: every deletable step and its
    perturbation-aware path, computed once per path.

    Parameters
    ----------
    connectivity : path or ConnectivityStore
    radius : mapping or str or float or None
        ``r`` per scan (a manifest's ``radius_per_scan``), or a setting for
        :func:`~pp_r2r.core.perturb.scan_radius` (``"mean"``, metres, ``None``).
    policy : {"rejoin", "local-detour", "replan"}
        The ground-truth policy of the perturbation-aware paths (``pp-r2r build
        --gt-policy``).

    Raises
    ------
    ValueError
        An unknown policy.
    """

    def __init__(self, connectivity, radius: Mapping | str | float | None = "mean",
                 policy: str = "rejoin"):
        self.store = (connectivity if isinstance(connectivity, ConnectivityStore)
                      else ConnectivityStore(connectivity))
        self.policy = check_policy(policy)
        self._radius = radius
        self._perturbers: dict[str, Perturber] = {}
        self._radii: dict[str, float | None] = {}
        self._paths: dict[tuple, tuple[Perturbation, ...]] = {}

    def radius(self, scan: str) -> float | None:
        if scan not in self._radii:
            r = self._radius
            if isinstance(r, Mapping):
                if scan not in r:
                    raise KeyError(f"no radius recorded for scan {scan}")
                self._radii[scan] = r[scan]
            else:
                self._radii[scan] = scan_radius(self.store.scan(scan), r)
        return self._radii[scan]

    def perturber(self, scan: str) -> Perturber:
        p = self._perturbers.get(scan)
        if p is None:
            p = self._perturbers[scan] = Perturber.from_scan(self.store.scan(scan),
                                                              self.radius(scan), self.policy)
        return p

    def of(self, entry: Mapping) -> tuple[Perturbation, ...]:
        """The perturbations of every deletable step of ``entry["path"]``, in step order."""
        key = (entry["scan"], tuple(entry["path"]))
        hit = self._paths.get(key)
        if hit is None:
            rows = self.perturber(entry["scan"]).evaluate_path(entry["path"])
            hit = self._paths[key] = tuple(p for _, p in rows if p is not None)
        return hit

    def step(self, entry: Mapping, step: int) -> Perturbation | None:
        """The perturbation of ``step``, or ``None`` if the step is not deletable."""
        return next((p for p in self.of(entry) if p.step == step), None)

    def item(self, item: Item, p: Perturbation) -> Item:
        """:func:`perturbed_item` with the scan's radius and the table's policy."""
        scan = item.entry["scan"]
        return perturbed_item(item, p, self.radius(scan), self.policy,
                              self.perturber(scan).length(item.entry["path"]))


def cut_entry(entry: Mapping, p: Perturbation) -> dict:
    """``entry`` with step ``p.step`` deleted: the perturbation-aware path as its ``path`` and
    ``perturbation.deleted_edge``; what :class:`~pp_r2r.core.navigation.NavEnv` needs to run it."""
    out = dict(entry)
    out["path"] = list(p.path)
    out["perturbation"] = {"step": p.step, "deleted_edge": list(p.deleted_edge)}
    out["original_path_id"] = entry.get("original_path_id", entry["path_id"])
    return out


def perturbed_entry(entry: Mapping, p: Perturbation, radius: float | None,
                    policy: str = "rejoin", original_length: float | None = None) -> dict:
    """The PP-R2R entry of ``entry`` with step ``p.step`` deleted, as ``pp-r2r build
    --gt-policy policy`` writes it (:func:`pp_r2r.core.entry.episode_entry`).

    ``p`` must come from a :class:`~pp_r2r.core.perturb.Perturber` of the same ``policy`` (as
    :meth:`PerturbationTable.of` of a table with that policy gives it): the policy shapes
    ``p.path``, and ``policy`` is recorded in ``perturbation.policy``. ``original_length`` is
    the length of ``entry["path"]``, the ``original_distance`` of an entry without a
    ``distance`` (as the build measures it).
    """
    return episode_entry(dict(entry), "path_id", p.step, p, original_length, radius,
                         check_policy(policy))


def perturbed_item(item: Item, p: Perturbation, radius: float | None,
                   policy: str = "rejoin", original_length: float | None = None) -> Item:
    """The per-based item of a per-free ``item`` with step ``p.step`` deleted (see
    :func:`perturbed_entry`)."""
    if item.perturbed:
        raise ValueError(f"{item.instr_id} is perturbed already")
    entry = perturbed_entry(item.entry, p, radius, policy, original_length)
    k = item.instr_id.rsplit("_", 1)[1]
    return Item(f"{entry['path_id']}_{k}", entry, item.instruction, item.group, p.step)


def gt_matched(path: Sequence[str], reference: Sequence[str], step: int, chosen: str) -> bool:
    """Whether a trajectory at ``path[-1]`` that chooses ``chosen`` matches the ground truth
    ``reference`` at ``step``: ``path == reference[:step + 1]``, ``chosen == reference[step + 1]``.

    >>> ref = ["a", "b", "c"]
    >>> gt_matched(["a", "b"], ref, 1, "c"), gt_matched(["a", "e"], ref, 1, "c")
    (True, False)
    """
    return (0 <= step < len(reference) - 1 and list(path) == list(reference[: step + 1])
            and chosen == reference[step + 1])


def plan_perturbations(items: Sequence[Item], table: PerturbationTable,
                       rng: np.random.Generator, prob: float) -> list[Perturbation | None]:
    """One planned perturbation (or ``None``) per item (see the module's pinned choices).

    Every item draws from ``rng`` the same number of times whatever its path, so a run's random
    stream does not depend on which paths have deletable steps.
    """
    out = []
    for it in items:
        u, v = rng.random(2)
        options = () if it.perturbed else table.of(it.entry)
        out.append(options[int(v * len(options))] if options and u < prob else None)
    return out


@dataclass(frozen=True)
class PoolRecord:
    """How a pool item came in: at which iteration, from which GT-matched trajectory."""

    iteration: int
    instr_id: str
    """The per-free instruction whose rollout was perturbed."""
    path: tuple[str, ...]
    """The rollout's viewpoints up to ``c_t``, which match the ground truth."""
    chosen: str
    """``c_{t+1}``: the viewpoint the agent chose there."""


class PerturbedPool:
    """The growing pool ``M^p`` of perturbed trajectories (Algorithm 2).

    Items found during iteration ``n`` are :meth:`offer`-ed; :meth:`commit` adds them after the
    update of iteration ``n``, so they are trained on from iteration ``n + 1``. An item (one
    instruction with one deleted step) enters once.
    """

    def __init__(self, items: Iterable[Item] = ()):
        self.items: list[Item] = []
        self.records: list[PoolRecord | None] = []
        self._keys: set = set()
        self._pending: list[tuple[Item, PoolRecord]] = []
        for it in items:
            self._add(it, None)

    def __len__(self) -> int:
        return len(self.items)

    def _add(self, item: Item, record: PoolRecord | None) -> bool:
        if not item.perturbed:
            raise ValueError(f"{item.instr_id}: only perturbed items join the pool")
        if item.key in self._keys:
            return False
        self._keys.add(item.key)
        self.items.append(item)
        self.records.append(record)
        return True

    def __contains__(self, item: Item) -> bool:
        return item.key in self._keys

    def offer(self, item: Item, record: PoolRecord) -> None:
        """Queue a perturbed trajectory of the current iteration (``M_t^p``): one cut step."""
        if isinstance(item.step, tuple):
            raise ValueError(f"{item.instr_id}: an online cut deletes one step, not "
                             f"{len(item.step)}")
        if not gt_matched(record.path, item.entry["original_path"], item.step, record.chosen):
            raise ValueError(f"{item.instr_id}: the trajectory does not match its ground truth")
        self._pending.append((item, record))

    def commit(self) -> int:
        """``M_{n-1}^p <- M_{n-1}^p U M_n^p``; the number of new items."""
        added = sum(self._add(it, rec) for it, rec in self._pending)
        self._pending = []
        return added

    def sample(self, rng: np.random.Generator, k: int) -> list[Item]:
        """Up to ``k`` distinct items, uniformly (none while the pool is empty)."""
        k = min(k, len(self.items))
        if k <= 0:
            return []
        return [self.items[i] for i in rng.choice(len(self.items), size=k, replace=False)]
