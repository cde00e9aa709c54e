"""A batched training environment on :mod:`pp_r2r.core.navigation`, with perturbations that
block (no torch).

Each episode of a :class:`NavBatch` is an :class:`~pp_r2r.proper.items.Item` on the library's
:class:`~pp_r2r.core.navigation.NavEpisode`: its graph is the scan's less the deleted edges of a
per-based entry (one for the paper's PP-R2R, ``K`` for a ``pp-r2r build --deletions K``
dataset), and its distances (rewards, success) are shortest paths in that graph.

Observation
-----------
Action 0 is *stop*; actions ``1..n`` are the viewpoint's neighbours in the scan graph, in
adjacency order. A candidate's features (:data:`GEO_DIM` of them) are ``sin``/``cos`` of its
heading relative to the agent's, ``sin``/``cos`` of its elevation, its distance over
:data:`DIST_SCALE` and a stop flag (set only on action 0); with a
:class:`~pp_r2r.train.features.FeatureStore` the image feature of the current viewpoint's view
that points at the candidate follows. The agent faces the episode's ``heading`` at the start and
the direction of its last move after it (elevation 0), as :meth:`NavEpisode.trajectory` reports.

Perturbation (Section C.2)
--------------------------
A perturbation cuts the edge between the agent's viewpoint ``c_t`` and the viewpoint ``c_{t+1}``
it chose, and the agent must take an alternative action ``a'_t``. The agent cannot see a cut
before it tries the edge: every deleted edge of a per-based episode stays among the candidates
and is flagged in :attr:`Observation.blocked` (a viewpoint at the end of two deleted edges has
two blocked moves); the rollout masks every blocked move - it never samples one as ``a'_t`` -
and, when the agent picks one, samples ``a'_t`` from the rest of its distribution
(:mod:`pp_r2r.train.rollout`). A **planned**
perturbation of a per-free episode (Algorithm 2: a step ``t`` of the ground truth that Algorithm 1
and the radius rule allow) is flagged in :attr:`Observation.trigger` while the agent has followed
the ground truth up to ``c_t``; choosing ``c_{t+1}`` there cuts the edge (:meth:`NavBatch.cut`):
the episode becomes per-based, with the perturbation-aware path as its reference, for the rest of
the rollout. A planned cut deletes one edge (Algorithm 2 cuts once per rollout, as the paper);
several deleted edges come only from the episodes of a ``--deletions K`` dataset. A move along
a deleted edge raises :class:`RuntimeError`: it never happens.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from pp_r2r.core.navigation import NavEnv, NavEpisode, ScanTables, heading_elevation
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.core.metrics import SUCCESS_DISTANCE
from pp_r2r.core.records import Perturbation
from pp_r2r.proper.items import Item
from pp_r2r.proper.pool import cut_entry
from pp_r2r.train.features import FeatureStore, view_index

__all__ = [
    "GEO_DIM",
    "DIST_SCALE",
    "STOP",
    "Observation",
    "CutEvent",
    "TrainEnv",
    "NavBatch",
]

GEO_DIM = 6
DIST_SCALE = 3.0
"""Candidate distances are divided by this (metres) in the features."""
STOP = 0
SUCCESS_REWARD = 2.0


@dataclass(frozen=True)
class Observation:
    """One step of a batch: candidates, padded to ``C`` (action 0 is stop)."""

    features: np.ndarray
    """``B x C x F`` float32."""
    valid: np.ndarray
    """``B x C`` bool: a real action (stop is always valid)."""
    blocked: np.ndarray
    """``B x C`` bool: a move along one of the episode's deleted edges (masked)."""
    trigger: np.ndarray
    """``B x C`` bool: a move that cuts a planned perturbation when chosen."""
    active: np.ndarray
    """``B`` bool: the episode has not ended."""


@dataclass(frozen=True)
class CutEvent:
    """The agent chose a move along a deleted (or just cut) edge and was blocked."""

    index: int
    """Position of the episode in the batch."""
    decision: int
    """The agent's decision step ``t`` (0 for its first action)."""
    edge: tuple[str, str]
    """``(c_t, c_{t+1})``."""
    planned: bool
    """A planned perturbation of a per-free episode was cut (Algorithm 2), rather than a
    deleted edge of a per-based one hit."""
    perturbation: Perturbation | None = None
    """For a planned cut: Algorithm 1's perturbation, with the perturbation-aware path."""


class _Geometry:
    """Neighbours of one viewpoint with their absolute direction, length and view feature."""

    __slots__ = ("nodes", "heading", "elev_sin", "elev_cos", "dist", "image")

    def __init__(self, T: ScanTables, i: int, features: FeatureStore | None):
        nbrs = T.neighbours[i]
        here = T.positions[i]
        he = [heading_elevation(here, T.positions[j]) for j in nbrs]
        self.nodes = np.array(nbrs, dtype=np.int64)
        self.heading = np.array([h for h, _ in he], dtype=np.float64)
        e = np.array([x for _, x in he], dtype=np.float64)
        self.elev_sin, self.elev_cos = np.sin(e), np.cos(e)
        self.dist = np.array([T.weights[i][j] for j in nbrs], dtype=np.float64) / DIST_SCALE
        self.image = None
        if features is not None:
            pano = features.panorama(T.scan, T.nodes[i])
            self.image = np.stack([pano[view_index(h, x)] for h, x in he]) if he else None


class TrainEnv:
    """Batches of episodes over a connectivity folder (or :class:`~pp_r2r.core.navigation.NavEnv`).

    Parameters
    ----------
    graphs : path, ConnectivityStore, mapping or NavEnv
        Where the scan graphs come from (see :class:`~pp_r2r.core.navigation.NavEnv`).
    features : FeatureStore, optional
        Image features; without them the candidates have geometric features only.
    """

    def __init__(self, graphs, features: FeatureStore | None = None):
        if isinstance(graphs, (str, os.PathLike)):
            graphs = ConnectivityStore(graphs)
        self.nav = graphs if isinstance(graphs, NavEnv) else NavEnv(graphs)
        self.features = features
        self._geometry: dict[tuple[str, int], _Geometry] = {}

    @property
    def feature_dim(self) -> int:
        return GEO_DIM + (self.features.dim if self.features is not None else 0)

    def geometry(self, T: ScanTables, i: int) -> _Geometry:
        key = (T.scan, i)
        g = self._geometry.get(key)
        if g is None:
            g = self._geometry[key] = _Geometry(T, i, self.features)
        return g

    def batch(self, items: Sequence[Item], plans: Sequence[Perturbation | None] | None = None
              ) -> NavBatch:
        """Start ``items`` at their start viewpoints; ``plans`` gives per-free items a planned
        perturbation (or ``None``)."""
        return NavBatch(self, items, plans)


class _Episode:
    __slots__ = ("item", "entry", "nav", "T", "pos", "heading", "path", "ended", "blocked",
                 "plan", "ref", "on_ref", "goal_row", "goal", "cuts")

    def __init__(self, env: TrainEnv, item: Item, plan: Perturbation | None):
        self.item = item
        self.entry = item.entry
        self.T = env.nav.tables(item.entry["scan"])
        self._set_graph(env.nav.episode(item.entry))
        self.pos = self.T.index[self.nav.start]
        self.heading = self.nav.heading
        self.path = [self.pos]
        self.ended = False
        self.plan = plan if (plan is not None and not item.perturbed) else None
        self.on_ref = True
        self.cuts = 0

    def _set_graph(self, nav: NavEpisode) -> None:
        T = self.T
        self.nav = nav
        # viewpoint -> the viewpoints a deleted edge joins it to (every deleted edge, both ways)
        blocked: dict[int, set[int]] = {}
        for u, v in nav.deleted_edges:
            i, j = T.index[u], T.index[v]
            blocked.setdefault(i, set()).add(j)
            blocked.setdefault(j, set()).add(i)
        self.blocked = {i: frozenset(js) for i, js in blocked.items()}
        self.ref = [T.index[v] for v in nav.reference]
        self.goal = T.index[nav.goal]
        self.goal_row = nav.distances.row(self.goal)

    def blocked_nodes(self) -> frozenset[int]:
        """The neighbours of the agent's viewpoint that a deleted edge leads to."""
        return self.blocked.get(self.pos, frozenset())

    def trigger_node(self) -> int | None:
        p = self.plan
        if p is None or not self.on_ref or len(self.path) != p.step + 1:
            return None
        return self.ref[p.step + 1]


class NavBatch:
    """A batch of running episodes (see the module docstring)."""

    def __init__(self, env: TrainEnv, items: Sequence[Item],
                 plans: Sequence[Perturbation | None] | None = None):
        if plans is None:
            plans = [None] * len(items)
        if len(plans) != len(items):
            raise ValueError("one plan (or None) per item")
        self.env = env
        self.items = list(items)
        self.episodes = [_Episode(env, it, p) for it, p in zip(items, plans)]
        self._cands: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self.episodes)

    @property
    def done(self) -> bool:
        return all(e.ended for e in self.episodes)

    def observe(self) -> Observation:
        """Candidates of every episode (an ended one has only a valid stop)."""
        env, eps = self.env, self.episodes
        geos = [None if e.ended else env.geometry(e.T, e.pos) for e in eps]
        C = 1 + max((len(g.nodes) for g in geos if g is not None), default=0)
        B, F = len(eps), env.feature_dim
        feats = np.zeros((B, C, F), dtype=np.float32)
        feats[:, 0, GEO_DIM - 1] = 1.0
        valid = np.zeros((B, C), dtype=bool)
        valid[:, 0] = True
        blocked = np.zeros((B, C), dtype=bool)
        trigger = np.zeros((B, C), dtype=bool)
        active = np.zeros(B, dtype=bool)
        cands = []
        for b, (e, g) in enumerate(zip(eps, geos)):
            if g is None:
                cands.append(np.zeros(0, dtype=np.int64))
                continue
            active[b] = True
            n = len(g.nodes)
            rel = g.heading - e.heading
            f = feats[b, 1 : n + 1]
            f[:, 0] = np.sin(rel)
            f[:, 1] = np.cos(rel)
            f[:, 2] = g.elev_sin
            f[:, 3] = g.elev_cos
            f[:, 4] = g.dist
            if g.image is not None:
                f[:, GEO_DIM:] = g.image
            valid[b, 1 : n + 1] = True
            cands.append(g.nodes)
            xs = e.blocked_nodes()
            if xs:
                blocked[b, 1 : n + 1] = np.isin(g.nodes, list(xs))
            y = e.trigger_node()
            if y is not None:
                trigger[b, 1 + int(np.flatnonzero(g.nodes == y)[0])] = True
        self._cands = cands
        return Observation(feats, valid, blocked, trigger, active)

    def _action_of(self, b: int, node: int) -> int:
        hit = np.flatnonzero(self._cands[b] == node)
        if not len(hit):
            e = self.episodes[b]
            raise RuntimeError(
                f"{e.item.instr_id}: {e.T.nodes[node]} is not a neighbour of {e.T.nodes[e.pos]}"
            )
        return 1 + int(hit[0])

    def teacher(self) -> np.ndarray:
        """The teacher's action of each episode: the next viewpoint of its reference path (the
        perturbation-aware path of a per-based episode), stop at its end; ``-1`` for an ended
        episode. Only defined while the episode has followed its reference (teacher forcing).
        """
        out = np.full(len(self.episodes), -1, dtype=np.int64)
        for b, e in enumerate(self.episodes):
            if e.ended:
                continue
            if not e.on_ref:
                raise RuntimeError(f"{e.item.instr_id}: the agent left its reference path")
            k = len(e.path)
            out[b] = STOP if k >= len(e.ref) else self._action_of(b, e.ref[k])
        return out

    def cut(self, b: int, action: int) -> CutEvent:
        """The agent of episode ``b`` chose ``action`` along a deleted edge (any of them) or a
        planned cut: record the event and, for a planned cut, delete the edge for the rest of
        the episode."""
        e = self.episodes[b]
        node = int(self._cands[b][action - 1])
        edge = (e.T.nodes[e.pos], e.T.nodes[node])
        if node in e.blocked_nodes():
            e.cuts += 1
            return CutEvent(b, len(e.path) - 1, edge, False)
        if e.trigger_node() != node:
            raise ValueError(f"{e.item.instr_id}: action {action} cuts nothing")
        p = e.plan
        e.plan = None
        e.entry = cut_entry(e.item.entry, p)
        e._set_graph(self.env.nav.episode(e.entry))
        e.cuts += 1
        return CutEvent(b, len(e.path) - 1, edge, True, p)

    def step(self, actions: Sequence[int]) -> np.ndarray:
        """Take one action per episode (ignored for ended ones); return the rewards.

        The reward (EnvDrop's) of a move is +1 when it brings the agent closer to the goal in
        the episode's graph, -1 when farther, 0 otherwise; of stop +2 within
        :data:`~pp_r2r.core.metrics.SUCCESS_DISTANCE` of the goal, else -2; 0 once ended.
        """
        rewards = np.zeros(len(self.episodes), dtype=np.float32)
        for b, e in enumerate(self.episodes):
            if e.ended:
                continue
            a = int(actions[b])
            if a == STOP:
                e.ended = True
                rewards[b] = SUCCESS_REWARD if self.goal_distance(b) < SUCCESS_DISTANCE \
                    else -SUCCESS_REWARD
                continue
            if not 1 <= a <= len(self._cands[b]):
                raise ValueError(f"{e.item.instr_id}: action {a} is not a candidate")
            node = int(self._cands[b][a - 1])
            if node in e.blocked_nodes():
                raise RuntimeError(
                    f"{e.item.instr_id}: a move along a deleted edge "
                    f"({e.T.nodes[e.pos]}, {e.T.nodes[node]})"
                )
            before = e.goal_row[e.pos]
            g = self.env.geometry(e.T, e.pos)
            e.heading = float(g.heading[a - 1])
            e.pos = node
            e.path.append(node)
            if e.on_ref:
                k = len(e.path) - 1
                e.on_ref = k < len(e.ref) and e.ref[k] == node
            after = e.goal_row[node]
            rewards[b] = 1.0 if after < before else -1.0 if after > before else 0.0
        return rewards

    def end(self) -> None:
        """End every episode where it stands (the step limit)."""
        for e in self.episodes:
            e.ended = True

    def goal_distance(self, b: int) -> float:
        """Shortest-path distance from episode ``b``'s viewpoint to its goal (its graph)."""
        e = self.episodes[b]
        d = float(e.goal_row[e.pos])
        return d if math.isfinite(d) else math.inf

    def candidates(self, b: int) -> list[str]:
        """The viewpoints of actions ``1..n`` of episode ``b`` at the last :meth:`observe`."""
        T = self.episodes[b].T
        return [T.nodes[int(i)] for i in self._cands[b]]

    def path(self, b: int) -> list[str]:
        """The viewpoints episode ``b`` visited, start first."""
        e = self.episodes[b]
        return [e.T.nodes[i] for i in e.path]

    def trajectory(self, b: int) -> list[list]:
        """Episode ``b``'s path in the R2R submission format."""
        return self.episodes[b].nav.trajectory(self.path(b))

    def entry(self, b: int) -> Mapping:
        """The episode's current entry (a per-free entry becomes per-based when cut)."""
        return self.episodes[b].entry
