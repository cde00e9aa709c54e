"""Progressive perturbed-trajectory augmentation (Algorithm 2; no torch; Python 3.6+).

At each training iteration ``n`` the agent's sampled rollouts on R2R instructions are matched
against their ground truth; a trajectory that has followed the ground truth up to ``c_t`` and
chooses ``c_{t+1}`` at a step ``t`` that Algorithm 1 and the radius rule allow is *perturbed*
there, and the perturbed trajectory - the instruction, the deleted edge and the
perturbation-aware ground truth of Eq. 2-3 - joins ``M_n^p``. After the iteration ``M_n^p`` is
added to the pool ``M_{n-1}^p``, which later iterations train on (:class:`ProgressivePool`).
The pool therefore grows only with the trajectories the agent already follows, and with more
of them as it learns.

Pinned choices
--------------
* **match**: a sampled trajectory matches its ground truth ``p`` at step ``t`` when its first
  ``t + 1`` viewpoints are ``p[0..t]`` and its action at ``c_t`` is ``p[t + 1]``
  (:func:`gt_matched`): a partial overlap of the ground truth from its start.
* **which step**: each R2R item of a batch is planned one step ``t``, with probability
  ``prob``, uniformly among the deletable steps of its path (:func:`plan_perturbations`), so
  that perturbations fall at the beginning, middle and end of paths alike; an item is cut at
  most once per rollout.
* **perturbed entries** are the PP-R2R entries ``pp-r2r build --gt-policy POLICY`` writes for
  the same step (:func:`perturbed_entry`: same ``path_id``, ``path``, ``perturbation``), so a
  pool item is an episode of the benchmark's train split, perturbed by Algorithm 1 of
  :mod:`pp_r2r.core.perturb` (the one implementation). The ground-truth policy
  (:data:`pp_r2r.core.perturb.POLICIES`) is the table's (:class:`PerturbationTable`).
* **one cut per rollout**: an online cut deletes one edge, as in the paper; a pool item of
  Algorithm 2 is always a one-deletion entry of the table's policy.
"""

from typing import Dict, Iterable, List, Mapping, NamedTuple, Optional, Sequence, Tuple, Union

import numpy as np

from pp_r2r.core.entry import episode_entry
from pp_r2r.core.ids import parse_instr_id
from pp_r2r.core.perturb import Perturber, check_policy
from pp_r2r.core.radius import scan_radius
from pp_r2r.core.records import Perturbation
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.proper.items import Item, r2r_item

__all__ = [
    "PerturbationTable",
    "cut_entry",
    "perturbed_entry",
    "perturbed_item",
    "gt_matched",
    "matched_steps",
    "viewpoints",
    "plan_perturbations",
    "intra_items",
    "PoolRecord",
    "ProgressivePool",
]

Radius = Union[Mapping, str, float, None]


class PerturbationTable:
    """Algorithm 1 with the radius rule on R2R paths: every deletable step and its
    perturbation-aware path, computed once per path.

    Parameters
    ----------
    connectivity : path or ConnectivityStore
        The folder of ``{scan}_connectivity.json`` files.
    radius : mapping or str or float or None
        ``r`` per scan (a manifest's ``radius_per_scan``), or a setting for
        :func:`~pp_r2r.core.radius.scan_radius` (``"mean"``, metres, ``None``).
    policy : {"rejoin", "local-detour", "replan"}
        The ground-truth policy of the perturbation-aware paths (``pp-r2r build
        --gt-policy``).

    Raises
    ------
    ValueError
        An unknown policy.
    """

    def __init__(self, connectivity, radius: Radius = "mean", policy: str = "rejoin"):
        self.store = (connectivity if isinstance(connectivity, ConnectivityStore)
                      else ConnectivityStore(connectivity))
        self.policy = check_policy(policy)
        self._radius = radius
        self._perturbers = {}  # type: Dict[str, Perturber]
        self._radii = {}  # type: Dict[str, Optional[float]]
        self._paths = {}  # type: Dict[tuple, Tuple[Perturbation, ...]]

    def radius(self, scan: str) -> Optional[float]:
        """``r`` of ``scan`` (``None``: no radius rule)."""
        if scan not in self._radii:
            r = self._radius
            if isinstance(r, Mapping):
                if scan not in r:
                    raise KeyError("no radius recorded for scan {}".format(scan))
                self._radii[scan] = r[scan]
            else:
                self._radii[scan] = scan_radius(self.store.scan(scan), r)
        return self._radii[scan]

    def perturber(self, scan: str) -> Perturber:
        """Algorithm 1 on ``scan``'s graph, with its radius and the table's policy."""
        p = self._perturbers.get(scan)
        if p is None:
            p = self._perturbers[scan] = Perturber.from_scan(self.store.scan(scan),
                                                              self.radius(scan), self.policy)
        return p

    def of(self, entry: Mapping) -> Tuple[Perturbation, ...]:
        """The perturbations of every deletable step of ``entry["path"]``, in step order."""
        key = (entry["scan"], tuple(entry["path"]))
        hit = self._paths.get(key)
        if hit is None:
            rows = self.perturber(entry["scan"]).evaluate_path(entry["path"])
            hit = self._paths[key] = tuple(p for _, p in rows if p is not None)
        return hit

    def step(self, entry: Mapping, step: int) -> Optional[Perturbation]:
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


def perturbed_entry(entry: Mapping, p: Perturbation, radius: Optional[float],
                    policy: str = "rejoin", original_length: Optional[float] = None) -> dict:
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


def perturbed_item(item: Item, p: Perturbation, radius: Optional[float],
                   policy: str = "rejoin", original_length: Optional[float] = None) -> Item:
    """The per-based item of a per-free ``item`` with step ``p.step`` deleted (see
    :func:`perturbed_entry`)."""
    if item.perturbed:
        raise ValueError("{} is perturbed already".format(item.instr_id))
    entry = perturbed_entry(item.entry, p, radius, policy, original_length)
    k = parse_instr_id(item.instr_id)[1]
    return Item("{}_{}".format(entry["path_id"], k), entry, item.instruction, item.group,
                p.step)


def gt_matched(path: Sequence[str], reference: Sequence[str], step: int, chosen: str) -> bool:
    """Whether a trajectory at ``path[-1]`` that chooses ``chosen`` matches the ground truth
    ``reference`` at ``step``: ``path == reference[:step + 1]``, ``chosen == reference[step + 1]``.

    >>> ref = ["a", "b", "c"]
    >>> gt_matched(["a", "b"], ref, 1, "c"), gt_matched(["a", "e"], ref, 1, "c")
    (True, False)
    """
    return (0 <= step < len(reference) - 1 and list(path) == list(reference[: step + 1])
            and chosen == reference[step + 1])


def viewpoints(trajectory: Sequence) -> List[str]:
    """The viewpoints a trajectory moved through: each element a viewpoint id or a record
    whose first field is one (``(viewpoint, heading, elevation)``, as the R2R codebases keep
    ``traj["path"]``), consecutive repeats (turns in place) counted once.

    >>> viewpoints([("a", 0.0, 0.0), ("a", 0.5, 0.0), ("b", 0.5, 0.0), "c"])
    ['a', 'b', 'c']
    """
    out = []  # type: List[str]
    for x in trajectory:
        v = x if isinstance(x, str) else x[0]
        if not out or out[-1] != v:
            out.append(v)
    return out


def matched_steps(trajectory: Sequence, reference: Sequence[str]) -> int:
    """How many leading steps of ``reference`` a finished ``trajectory`` walked: the largest
    ``s`` with ``viewpoints(trajectory)[:s + 1] == reference[:s + 1]`` (0 if it left at once
    or started elsewhere); the trajectory is GT-matched (:func:`gt_matched`) at every step
    ``t < s``. ``trajectory`` is read by :func:`viewpoints`.

    >>> matched_steps(["a", "b", "c", "x"], ["a", "b", "c", "d"]), matched_steps(["a"], ["a", "b"])
    (2, 0)
    """
    walk = viewpoints(trajectory)
    if not walk or not reference or walk[0] != reference[0]:
        return 0
    s, n = 0, min(len(walk), len(reference))
    while s + 1 < n and walk[s + 1] == reference[s + 1]:
        s += 1
    return s


def plan_perturbations(items: Sequence[Item], table: PerturbationTable,
                       rng: np.random.Generator, prob: float) -> List[Optional[Perturbation]]:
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


def intra_items(items: Sequence[Item], table: PerturbationTable, rng: np.random.Generator,
                limit: int) -> List[List[Item]]:
    """The perturbation-aware ground truths of each item's trajectory, to teacher-force as its
    intra-negatives: every deletable step of its R2R path (``e_og`` of an R2R item), less the
    item's own deleted steps (``e_og'`` of a per-based one), at most ``limit`` of them drawn
    without replacement (kept in step order). ``rng`` is drawn from only where there are more
    than ``limit``.
    """
    out = []
    for it in items:
        base = r2r_item(it)
        per = [p for p in table.of(base.entry) if p.step not in it.steps]
        if len(per) > limit:
            pick = sorted(rng.choice(len(per), size=limit, replace=False).tolist())
            per = [per[i] for i in pick]
        out.append([table.item(base, p) for p in per])
    return out


class PoolRecord(NamedTuple):
    """How a pool item came in: at which iteration, from which GT-matched trajectory."""

    iteration: int
    instr_id: str
    """The per-free instruction whose rollout was perturbed."""
    path: Tuple[str, ...]
    """The rollout's viewpoints up to ``c_t``, which match the ground truth."""
    chosen: str
    """``c_{t+1}``: the viewpoint the agent chose there."""


class ProgressivePool:
    """The growing pool ``M^p`` of perturbed trajectories (Algorithm 2).

    Items found during iteration ``n`` are :meth:`offer`-ed (or :meth:`collect`-ed from a
    finished rollout); :meth:`commit` adds them after the update of iteration ``n``, so they
    are trained on from iteration ``n + 1``. An item (one instruction with one deleted step)
    enters once. With a ``table`` the pool perturbs the matched trajectories itself
    (:meth:`collect`); ``rng`` (or ``seed``) drives :meth:`plan` and :meth:`sample`.
    """

    def __init__(self, items: Iterable[Item] = (), table: Optional[PerturbationTable] = None,
                 rng: Optional[np.random.Generator] = None, seed: int = 0):
        self.table = table
        self.rng = rng if rng is not None else np.random.default_rng(seed)
        self.items = []  # type: List[Item]
        self.records = []  # type: List[Optional[PoolRecord]]
        self._keys = set()  # type: set
        self._pending = []  # type: List[Tuple[Item, PoolRecord]]
        for it in items:
            self._add(it, None)

    def __len__(self) -> int:
        return len(self.items)

    @property
    def size(self) -> int:
        """``|M^p|``: the committed items."""
        return len(self.items)

    @property
    def pending(self) -> int:
        """Items offered this iteration, not yet committed (duplicates included)."""
        return len(self._pending)

    def share(self, free_items: int) -> float:
        """The perturbed share of the training data: ``size / (size + free_items)``, with
        ``free_items`` the R2R instructions trained on beside the pool (0 if both are 0)."""
        total = self.size + free_items
        return self.size / total if total else 0.0

    def _add(self, item: Item, record: Optional[PoolRecord]) -> bool:
        if not item.perturbed:
            raise ValueError("{}: only perturbed items join the pool".format(item.instr_id))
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
            raise ValueError("{}: an online cut deletes one step, not {}".format(
                item.instr_id, len(item.step)))
        if not gt_matched(record.path, item.entry["original_path"], item.step, record.chosen):
            raise ValueError(
                "{}: the trajectory does not match its ground truth".format(item.instr_id))
        self._pending.append((item, record))

    def _need_table(self) -> PerturbationTable:
        if self.table is None:
            raise ValueError("this pool has no PerturbationTable: pass table=")
        return self.table

    def plan(self, items: Sequence[Item], prob: float = 1.0) -> List[Optional[Perturbation]]:
        """:func:`plan_perturbations` with the pool's table and generator."""
        return plan_perturbations(items, self._need_table(), self.rng, prob)

    def intra(self, items: Sequence[Item], limit: int = 4) -> List[List[Item]]:
        """:func:`intra_items` with the pool's table and generator."""
        return intra_items(items, self._need_table(), self.rng, limit)

    def collect(self, item: Item, trajectory: Sequence, iteration: int,
                plan: Optional[Perturbation]) -> bool:
        """Algorithm 2, lines 4-6, for one finished rollout of a per-free ``item``: if the
        ``trajectory`` (read by :func:`viewpoints`) followed the ground truth through the
        planned step ``plan.step`` and on to ``c_{t+1}``, perturb it there by Algorithm 1 and
        offer it. Whether it was offered.

        This is the way for a loop that does not cut the edge during the rollout: the
        trajectory is matched once it ends, and its perturbation trains from the next
        iteration. A loop that cuts the planned edge when the agent reaches it (as
        :mod:`pp_r2r.train` does) calls :meth:`offer` with the rollout's record instead."""
        if plan is None or item.perturbed:
            return False
        reference = item.entry["path"]
        if matched_steps(trajectory, reference) <= plan.step:
            return False
        new = self._need_table().item(item, plan)
        path = tuple(reference[: plan.step + 1])
        self.offer(new, PoolRecord(iteration, item.instr_id, path, reference[plan.step + 1]))
        return True

    def commit(self) -> int:
        """``M_{n-1}^p <- M_{n-1}^p U M_n^p``; the number of new items."""
        added = sum(self._add(it, rec) for it, rec in self._pending)
        self._pending = []
        return added

    def rows(self) -> List[list]:
        """The committed items as JSON-able rows ``[R2R instr_id, step, record]`` (``record``
        ``[iteration, instr_id, path, chosen]``, or ``None``), in the order they came in: what
        a checkpoint keeps of the pool (:meth:`restore_rows` reads it back)."""
        return [[r2r_item(it).instr_id, it.step, None if rec is None else
                 [rec.iteration, rec.instr_id, list(rec.path), rec.chosen]]
                for it, rec in zip(self.items, self.records)]

    def restore_rows(self, rows: Iterable[Sequence], by_instr: Mapping[str, Item]) -> None:
        """Add the items of :meth:`rows` again, in their order, each perturbed anew by the
        table (``by_instr``: the R2R items by ``instr_id``).

        Raises
        ------
        KeyError
            A row's instruction is not in ``by_instr``.
        ValueError
            A row's step is not deletable with this table, or its record does not match.
        """
        table = self._need_table()
        for instr_id, step, rec in rows:
            base = by_instr[instr_id]
            p = table.step(base.entry, step)
            if p is None:
                raise ValueError("{}: step {} is not deletable here".format(instr_id, step))
            record = None if rec is None else PoolRecord(int(rec[0]), str(rec[1]),
                                                         tuple(rec[2]), str(rec[3]))
            if record is not None and not gt_matched(record.path, base.entry["path"], step,
                                                     record.chosen):
                raise ValueError("{}: the record does not match its ground truth".format(
                    instr_id))
            self._add(table.item(base, p), record)

    def state(self) -> dict:
        """The pool and its generator, JSON-able, for an agent's checkpoint
        (:meth:`load_state`)."""
        return {"items": self.rows(), "rng": self.rng.bit_generator.state}

    def load_state(self, state: Mapping, by_instr: Mapping[str, Item]) -> None:
        """Continue from :meth:`state` on an empty pool (see :meth:`restore_rows`)."""
        if self.items or self._pending:
            raise ValueError("load_state needs an empty pool")
        self.restore_rows(state["items"], by_instr)
        if state.get("rng") is not None:
            self.rng.bit_generator.state = state["rng"]

    def sample(self, rng: Optional[np.random.Generator] = None, k: int = 0) -> List[Item]:
        """Up to ``k`` distinct items, uniformly (none while the pool is empty), drawn with
        ``rng`` (the pool's generator if ``None``)."""
        k = min(k, len(self.items))
        if k <= 0:
            return []
        g = self.rng if rng is None else rng
        return [self.items[i] for i in g.choice(len(self.items), size=k, replace=False)]

    def log(self, free_items: int) -> Dict[str, float]:
        """What to log after :meth:`commit`: ``pool`` (the size) and ``pool_share``."""
        return {"pool": self.size, "pool_share": self.share(free_items)}
