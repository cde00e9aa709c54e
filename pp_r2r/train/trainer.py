"""One run's state and one iteration of training (see :mod:`pp_r2r.train.loop` for the steps).

Randomness comes from three generators, all seeded from ``config.seed`` and all saved in a
checkpoint (:mod:`pp_r2r.train.checkpoint`): the loop's numpy generator (which pool items,
which planned perturbations, which intra-negatives), the torch generator of the sampled
rollouts, and torch's global generator (dropout). The order of the R2R instructions is a
function of the seed and the number of instructions drawn so far (:class:`Epochs`), so it needs
no saved state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pp_r2r.core.metrics import SUCCESS_DISTANCE
from pp_r2r.errors import TrainError
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.proper.items import Item, make_items
from pp_r2r.proper.pool import (PerturbationTable, PoolRecord, ProgressivePool, intra_items,
                                plan_perturbations)
from pp_r2r.proper.weights import ProperWeights
from pp_r2r.train import require_torch
from pp_r2r.train.checkpoint import Init, save_checkpoint, vocab_problem
from pp_r2r.train.config import TrainConfig
from pp_r2r.train.data import EVAL_SPLITS, Sources, read_items

__all__ = ["Epochs", "Trainer"]


class Epochs:
    """Shuffled passes over ``n`` items: the ``k``-th item drawn is the ``k % n``-th of the
    permutation of epoch ``k // n``, drawn from ``(seed, epoch)``.

    >>> e = Epochs(3, seed=0)
    >>> order = e.take(0, 6)
    >>> sorted(order[:3]) == sorted(order[3:]) == [0, 1, 2]
    True
    >>> e.take(4, 2) == order[4:6]
    True
    """

    def __init__(self, n: int, seed: int):
        self.n, self.seed = n, seed
        self._perms: dict[int, list[int]] = {}

    def _perm(self, epoch: int) -> list[int]:
        p = self._perms.get(epoch)
        if p is None:
            self._perms = {epoch: np.random.default_rng([self.seed, epoch]).permutation(
                self.n).tolist()}
            p = self._perms[epoch]
        return p

    def take(self, start: int, count: int) -> list[int]:
        """Items ``start .. start + count - 1`` of the stream."""
        return [self._perm(k // self.n)[k % self.n] for k in range(start, start + count)]


@dataclass
class _Draw:
    """What one iteration trains on."""

    r2r: list[Item]
    pool: list[Item]
    plans: list
    intra_f: list[list[Item]]
    intra_p: list[list[Item]]
    main: list[Item] = field(init=False)
    extra: list[Item] = field(init=False)

    def __post_init__(self):
        self.main = self.r2r + self.pool
        self.extra = [x for group in self.intra_f + self.intra_p for x in group]


def _device(torch, name: str):
    if name == "cuda" and not torch.cuda.is_available():
        raise TrainError("--device cuda: CUDA is not available here - use --device cpu")
    if name not in ("cpu", "cuda"):
        raise TrainError(f"unknown device {name!r}: use cpu or cuda")
    return torch.device(name)


class Trainer:
    """The agent, its optimizer, the pool and the generators of one run."""

    def __init__(self, config: TrainConfig, sources: Sources, run_dir: Path,
                 init: Init | None = None):
        torch = self.torch = require_torch()
        from pp_r2r.train.env import TrainEnv
        from pp_r2r.train.rollout import InstructionEncoder
        from pp_r2r.train.vocab import Vocab

        self.config, self.sources, self.run_dir = config, sources, run_dir
        self.device = _device(torch, config.device)
        torch.set_num_threads(config.threads)
        torch.manual_seed(config.seed)
        # Deterministic kernels everywhere they are cheap; on CUDA some LSTM kernels have none.
        torch.use_deterministic_algorithms(True, warn_only=self.device.type != "cpu")
        self.rng = np.random.default_rng(config.seed)
        self.generator = torch.Generator().manual_seed(config.seed + 1)
        self.train_items = read_items(sources.r2r["train"])
        self.by_instr = {it.instr_id: it for it in self.train_items}
        self.vocab = Vocab.build((it.instruction for it in self.train_items), config.min_count)
        self.vocab.save(run_dir / "vocab.json")
        store = ConnectivityStore(sources.connectivity)
        self.env = TrainEnv(store, self._features())
        self.table = PerturbationTable(store, sources.radius_per_scan,
                                       config.gt_policy or sources.gt_policy)
        self.pool = ProgressivePool(make_items(sources.entries("train"),
                                             str(sources.pp_r2r_file("train")))
                                  if config.variant == "non-progressive" else ())
        self.order = Epochs(len(self.train_items), config.seed)
        self.encoder = InstructionEncoder(self.vocab, self.device)
        self._model(init)
        self.done, self.seconds = 0, 0.0

    def _features(self):
        if self.config.features is None:
            return None
        from pp_r2r.train.features import read_features

        scans = {it.entry["scan"] for it in self.train_items}
        for split in EVAL_SPLITS:
            if split in self.sources.r2r:
                scans |= {e["scan"] for e in self.sources.entries(split, "per-free")}
            scans |= {e["scan"] for e in self.sources.entries(split)}
        return read_features(self.config.features, scans)

    def _model(self, init: Init | None) -> None:
        from pp_r2r.train.model import AgentConfig, Seq2SeqAgent

        cfg = self.config
        self.agent_config = AgentConfig(len(self.vocab), self.env.feature_dim, cfg.embed,
                                        cfg.hidden, cfg.dropout)
        self.model = Seq2SeqAgent(self.agent_config).to(self.device)
        self.optimizer = self.torch.optim.Adam(self.model.parameters(), lr=cfg.lr)
        if init is not None:
            self._start_from(init)

    def _start_from(self, init: Init) -> None:
        """The weights (and with ``init_optimizer`` Adam's state) of ``init``."""
        problem = vocab_problem(init.state.get("vocab"), self.vocab.itos)
        if problem:
            raise TrainError(
                f"{init.path}: the checkpoint's vocabulary differs from this run's ({problem}) "
                "- fine-tune on the training split the checkpoint was trained on, with its "
                "--min-count"
            )
        theirs, ours = init.state["agent"], self.agent_config.to_json()
        for name, option in (("feature_dim", "--features"), ("embed", "--embed"),
                             ("hidden", "--hidden")):
            if theirs.get(name) != ours[name]:
                raise TrainError(f"{init.path}: the checkpoint's agent has {name} "
                                 f"{theirs.get(name)}, this run {ours[name]} - pass the "
                                 f"{option} it was trained with")
        self.model.load_state_dict(init.state["model"])
        if self.config.init_optimizer:
            if "optimizer" not in init.state:
                raise TrainError(f"{init.path}: the checkpoint has no optimizer state - drop "
                                 "--init-optimizer")
            self.optimizer.load_state_dict(init.state["optimizer"])
            for group in self.optimizer.param_groups:
                group["lr"] = self.config.lr

    # --- one iteration -----------------------------------------------------------------

    def _draw(self, n: int) -> _Draw:
        cfg = self.config
        r2r = [self.train_items[i]
               for i in self.order.take((n - 1) * cfg.batch_size, cfg.batch_size)]
        pool = self.pool.sample(self.rng, cfg.pool_batch_size) if cfg.uses_pool else []
        plans = (plan_perturbations(r2r, self.table, self.rng, cfg.perturb_prob)
                 if cfg.progressive else [None] * len(r2r))
        contrast = cfg.contrastive_at(n)
        k = cfg.max_intra
        intra_f = intra_items(r2r, self.table, self.rng, k) if contrast else [[] for _ in r2r]
        intra_p = intra_items(pool, self.table, self.rng, k) if contrast else [[] for _ in pool]
        return _Draw(r2r, pool, plans, intra_f, intra_p)

    def _rollouts(self, d: _Draw):
        """Teacher-forced rollouts of every sequence, sampled rollouts of the main items."""
        from pp_r2r.train.rollout import sample_rollout, teacher_rollout

        seqs = d.main + d.extra
        texts = [it.instruction for it in seqs]
        encoded = self.encoder(self.model, texts)
        teach = teacher_rollout(self.model, self.env.batch(seqs),
                                self.encoder.take(encoded, texts))
        sbatch = self.env.batch(d.main, list(d.plans) + [None] * len(d.pool))
        sample = sample_rollout(self.model, sbatch,
                                self.encoder.take(encoded, texts[: len(d.main)]),
                                self.generator, self.config.max_steps)
        success = [sbatch.goal_distance(b) < SUCCESS_DISTANCE for b in range(len(d.r2r))]
        return teach, sample, success

    def _offer_cuts(self, d: _Draw, sample, n: int) -> tuple[set[int], int, int]:
        """Offer each GT-matched, cut rollout to the pool (Algorithm 2, lines 5-7); the rows
        cut, and the planned and blocked choices."""
        cut_rows, planned, blocked = set(), 0, 0
        for ev, path in zip(sample.events, sample.paths):
            if ev.planned:
                planned += 1
                cut_rows.add(ev.index)
                it = d.main[ev.index]
                self.pool.offer(self.table.item(it, ev.perturbation),
                                PoolRecord(n, it.instr_id, tuple(path), ev.edge[1]))
            else:
                blocked += 1
        return cut_rows, planned, blocked

    def _contrast(self, d: _Draw, teach, sample, cut_rows: set[int]):
        """``L_f`` over the uncut R2R rollouts, ``L_p`` over the pool's (Eq. 4-5); the rows of
        each part are :func:`~pp_r2r.proper.selection.select_samples`'s."""
        from pp_r2r.proper.losses import contrastive_free, contrastive_perturbed, gather_negatives
        from pp_r2r.proper.selection import select_samples

        torch, tau = self.torch, self.config.tau
        s = select_samples(d.main + d.extra, len(d.main), cut_rows)
        losses = []
        for part, loss in ((s.free, contrastive_free), (s.perturbed, contrastive_perturbed)):
            if not part.anchors:
                losses.append(torch.zeros((), device=self.device))
                continue
            neg, mask = gather_negatives(teach.encodings, part.intra)
            groups = torch.tensor(part.groups, device=self.device)
            losses.append(loss(sample.encodings[part.anchors],
                               teach.encodings[part.positives], neg, mask, groups, tau))
        return losses[0], losses[1]

    def iteration(self, n: int) -> dict:
        """Train iteration ``n`` (from 1); the log record."""
        from pp_r2r.proper.losses import proper_objective
        from pp_r2r.train.losses import a2c_loss, il_loss

        torch, cfg = self.torch, self.config
        self.model.train()
        d = self._draw(n)
        teach, sample, success = self._rollouts(d)
        il_mask = teach.mask.clone()
        il_mask[:, len(d.main):] = False
        l_il = il_loss(teach.logits, teach.targets, il_mask)
        rl = a2c_loss(sample.log_probs, sample.entropies, sample.values, sample.rewards,
                      sample.mask, sample.last_value, sample.unfinished, cfg.gamma)
        cut_rows, planned, blocked = self._offer_cuts(d, sample, n)
        zero = torch.zeros((), device=self.device)
        l_f, l_p = (self._contrast(d, teach, sample, cut_rows) if cfg.contrastive_at(n)
                    else (zero, zero))
        loss = proper_objective(rl["loss"], l_il, l_f, l_p,
                                ProperWeights(cfg.lambda_il, cfg.lambda_f, cfg.lambda_p))
        self.optimizer.zero_grad()
        loss.backward()
        grad = torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.optimizer.step()
        added = self.pool.commit() if cfg.progressive else 0
        self.done = n
        return {
            "iter": n,
            "loss": loss.item(), "il": l_il.item(), "rl": rl["loss"].item(),
            "policy": rl["policy"].item(), "critic": rl["critic"].item(),
            "entropy": rl["entropy"].item(), "lf": l_f.item(), "lp": l_p.item(),
            "grad_norm": grad.item(),
            "r2r": len(d.r2r), "perturbed": len(d.pool), "intra": len(d.extra),
            "planned_cuts": planned, "blocked": blocked, "pool": len(self.pool),
            "pool_added": added, "sample_sr": sum(success) / len(success),
        }

    # --- checkpoints ---------------------------------------------------------------------

    def share(self) -> float:
        """The share of perturbed items in the training data now: ``|pool| / (|pool| + R2R
        train instructions)`` (0 for ``baseline``), the pool's
        :meth:`~pp_r2r.proper.pool.ProgressivePool.share`."""
        return self.pool.share(len(self.train_items))

    def checkpoint(self) -> Path:
        """Save ``checkpoints/last.pt`` (see :mod:`pp_r2r.train.checkpoint`)."""
        torch = self.torch
        return save_checkpoint(torch, self.run_dir / "checkpoints" / "last.pt", {
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "iteration": self.done,
            "agent": self.agent_config.to_json(),
            "vocab": list(self.vocab.itos),
            "config": self.config.to_json(),
            "state": {
                "rng": self.rng.bit_generator.state,
                "generator": self.generator.get_state(),
                "torch": torch.get_rng_state(),
                "cuda": (torch.cuda.get_rng_state(self.device)
                         if self.device.type == "cuda" else None),
                "pool": self.pool.rows() if self.config.progressive else None,
                "seconds": self.seconds,
            },
        })

    def restore(self, state: dict) -> None:
        """Continue from a checkpoint of this run (:meth:`checkpoint`)."""
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        s = state["state"]
        self.rng.bit_generator.state = s["rng"]
        self.generator.set_state(s["generator"].cpu())
        self.torch.set_rng_state(s["torch"].cpu())
        if s.get("cuda") is not None and self.device.type == "cuda":
            self.torch.cuda.set_rng_state(s["cuda"].cpu(), self.device)
        if s["pool"] is not None:
            self.pool = ProgressivePool(table=self.table)
            self.pool.restore_rows(s["pool"], self.by_instr)
        self.done, self.seconds = int(state["iteration"]), float(s["seconds"])
