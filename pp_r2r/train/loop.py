"""The training loop of the four variants, checkpoints, the log and the final evaluation.

One **iteration** is one update on a minibatch:

1. ``batch_size`` R2R instructions (shuffled epochs), and - except for ``baseline`` - up to
   ``pool_batch_size`` perturbed items from the pool: every PP-R2R train episode from the start
   (``non-progressive``; with every deleted edge of an episode of a ``--deletions K``
   dataset), or the growing pool of Algorithm 2 (``progressive``, ``proper``; one online cut
   per rollout, whatever the dataset's ``K``, with the ground truth of ``gt_policy``);
2. a teacher-forced rollout along each item's reference (the perturbation-aware path for a
   perturbed item): ``L_IL`` (Eq. 6), and the encodings ``e_g`` / ``e_og``; for ``proper`` also
   along the perturbation-aware paths of the same trajectories (``e_og`` of an R2R item and
   ``e_og'`` of a perturbed one, at most ``max_intra`` each);
3. a sampled rollout of the same items: ``L_RL`` (A2C, Eq. 7), and the encodings ``e_f`` / ``e_p``.
   In ``progressive`` and ``proper`` each R2R item may carry a planned perturbation
   (:func:`~pp_r2r.train.augment.plan_perturbations`); a GT-matched rollout is cut there and the
   perturbed trajectory is offered to the pool;
4. ``L = L_RL + 0.2 L_IL (+ L_f + L_p for proper)`` (Eq. 8), one Adam step, and the pool takes
   the iteration's new items (Algorithm 2, line 8).

``gt_policy`` (the ground-truth policy of the Algorithm 2 pool and of the intra-negatives)
defaults to the dataset's (manifest ``config.gt_policy``, ``rejoin`` where it has none; the
demo sample is built with the one given); the run's ``config.json`` records the policy used.

The run directory holds ``config.json``, ``vocab.json``, ``log.jsonl`` (one line per iteration),
``checkpoints/`` (``last.pt``, and ``iter_NNNNNN.pt`` every ``save_every`` iterations),
``eval/`` (predictions and the evaluator's summary per split and setting) and, written last,
``results.json``. A directory without ``results.json`` is an unfinished run.
"""

from __future__ import annotations

import math
import random
import shutil
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence, TypeVar

import numpy as np

from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.errors import TrainError
from pp_r2r.io.jsonio import dumps_data, dumps_meta, read_entries
from pp_r2r.core.perturb import POLICIES
from pp_r2r.train import LAMBDA_F, LAMBDA_IL, LAMBDA_P, TAU, VARIANTS, require_torch
from pp_r2r.train.augment import PerturbationTable, PerturbedPool, PoolRecord, plan_perturbations
from pp_r2r.train.data import EVAL_SPLITS, Item, Sources, make_items, read_items, resolve_sources

__all__ = ["TrainConfig", "TrainResult", "train", "evaluate_agent", "load_agent",
           "SETTINGS"]

T = TypeVar("T")
SETTINGS = ("per-free", "per-based")
"""Evaluation settings: the R2R split, and the PP-R2R split of the same name."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a run depends on (written to ``config.json``)."""

    variant: str = "proper"
    iters: int = 40
    seed: int = 0
    device: str = "cpu"
    threads: int = 1
    data: str | None = None
    r2r: str | None = None
    connectivity: str | None = None
    features: str | None = None
    batch_size: int = 16
    pool_batch_size: int = 8
    max_steps: int = 20
    embed: int = 64
    hidden: int = 128
    dropout: float = 0.1
    lr: float = 1e-3
    grad_clip: float = 5.0
    tau: float = TAU
    lambda_il: float = LAMBDA_IL
    lambda_f: float = LAMBDA_F
    lambda_p: float = LAMBDA_P
    gamma: float = 0.9
    perturb_prob: float = 0.5
    max_intra: int = 4
    min_count: int = 5
    save_every: int = 0
    eval_batch_size: int = 64
    eval_limit: int | None = None
    """Score only the first N entries of each evaluation split (``None``: all)."""
    gt_policy: str | None = None
    """Ground-truth policy of the Algorithm 2 pool (:data:`pp_r2r.core.perturb.POLICIES`);
    ``None``: the dataset's. :func:`train` records the one it used in ``config.json``."""

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, not {self.variant!r}")
        for name in ("batch_size", "max_steps", "embed", "hidden", "threads", "eval_batch_size",
                     "min_count"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1")
        for name in ("iters", "pool_batch_size", "max_intra", "save_every"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative")
        if self.hidden % 2:
            raise ValueError("hidden must be even (the encoder is bidirectional)")
        if not 0.0 <= self.perturb_prob <= 1.0:
            raise ValueError("perturb_prob must lie in [0, 1]")
        if not self.tau > 0:
            raise ValueError("tau must be positive")
        if self.gt_policy is not None and self.gt_policy not in POLICIES:
            raise ValueError(f"gt_policy must be one of {', '.join(POLICIES)}, not "
                             f"{self.gt_policy!r}")

    @property
    def uses_pool(self) -> bool:
        return self.variant != "baseline"

    @property
    def progressive(self) -> bool:
        return self.variant in ("progressive", "proper")

    @property
    def contrastive(self) -> bool:
        return self.variant == "proper"

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class TrainResult:
    run_dir: Path
    results: dict
    log: list = field(default_factory=list)
    pool: PerturbedPool | None = None
    """The final pool (its items and how each came in)."""


def _identity(iterable: Iterable[T], label: str) -> Iterable[T]:
    return iterable


def _epochs(n: int, rng: np.random.Generator) -> Iterator[int]:
    while True:
        yield from rng.permutation(n).tolist()


def _prepare_dir(run_dir: Path, force: bool) -> None:
    if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
        if not force:
            raise TrainError(f"{run_dir} already exists - pass --force to replace the run there")
        if not (run_dir / "config.json").is_file():
            raise TrainError(
                f"{run_dir} is not a run directory (no config.json) - --force replaces only a "
                "run; choose another --out"
            )
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)


def _device(torch, name: str):
    if name == "cuda" and not torch.cuda.is_available():
        raise TrainError("--device cuda: CUDA is not available here - use --device cpu")
    if name not in ("cpu", "cuda"):
        raise TrainError(f"unknown device {name!r}: use cpu or cuda")
    return torch.device(name)


def _seed(torch, seed: int, device) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    # Deterministic kernels everywhere they are cheap; on CUDA some LSTM kernels have none.
    torch.use_deterministic_algorithms(True, warn_only=device.type != "cpu")


def _r2r_item(item: Item) -> Item:
    """The R2R item a perturbed item was made from (the item itself if per-free)."""
    if not item.perturbed:
        return item
    e = {k: v for k, v in item.entry.items()
         if k not in ("perturbation", "original_path", "original_path_id", "original_distance")}
    e.update(path=item.entry["original_path"], path_id=item.entry["original_path_id"],
             distance=item.entry.get("original_distance"))
    return Item(f"{e['path_id']}_{item.key[1]}", e, item.instruction, item.group)


class _Trainer:
    def __init__(self, config: TrainConfig, sources: Sources, run_dir: Path, progress):
        torch = self.torch = require_torch()
        from pp_r2r.train.env import TrainEnv
        from pp_r2r.train.features import read_features
        from pp_r2r.train.model import AgentConfig, Seq2SeqAgent
        from pp_r2r.train.rollout import InstructionEncoder
        from pp_r2r.train.vocab import Vocab

        self.config, self.sources, self.run_dir, self.progress = config, sources, run_dir, progress
        self.device = _device(torch, config.device)
        torch.set_num_threads(config.threads)
        _seed(torch, config.seed, self.device)
        self.rng = np.random.default_rng(config.seed)
        self.generator = torch.Generator().manual_seed(config.seed + 1)

        self.train_items = read_items(sources.r2r["train"])
        self.vocab = Vocab.build((it.instruction for it in self.train_items), config.min_count)
        self.vocab.save(run_dir / "vocab.json")
        features = None
        if config.features is not None:
            scans = {it.entry["scan"] for it in self.train_items}
            for split in EVAL_SPLITS:
                for f in (sources.r2r.get(split), sources.pp_r2r_file(split)):
                    if f is not None:
                        scans |= {e["scan"] for e in read_entries(f)}
            features = read_features(config.features, scans)
        store = ConnectivityStore(sources.connectivity)
        self.env = TrainEnv(store, features)
        self.table = PerturbationTable(store, sources.radius_per_scan,
                                       config.gt_policy or sources.gt_policy)
        if config.variant == "non-progressive":
            f = sources.pp_r2r_file("train")
            self.pool = PerturbedPool(read_items(f))
        else:
            self.pool = PerturbedPool()
        self.agent_config = AgentConfig(len(self.vocab), self.env.feature_dim, config.embed,
                                        config.hidden, config.dropout)
        self.model = Seq2SeqAgent(self.agent_config).to(self.device)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=config.lr)
        self.encoder = InstructionEncoder(self.vocab, self.device)
        self.order = _epochs(len(self.train_items), self.rng)

    # --- one iteration -----------------------------------------------------------------

    def _intra(self, items: Sequence[Item], exclude_own: bool) -> list[list[Item]]:
        """Perturbation-aware ground truths of each item's trajectory: ``e_og`` of an R2R item
        (``exclude_own=False``), ``e_og'`` of a perturbed one (its own step left out)."""
        k = self.config.max_intra
        out = []
        for it in items:
            base = _r2r_item(it)
            per = [p for p in self.table.of(base.entry)
                   if not (exclude_own and p.step in it.steps)]
            if len(per) > k:
                pick = sorted(self.rng.choice(len(per), size=k, replace=False).tolist())
                per = [per[i] for i in pick]
            out.append([self.table.item(base, p) for p in per])
        return out

    def iteration(self, n: int) -> dict:
        torch, cfg = self.torch, self.config
        from pp_r2r.train.losses import (a2c_loss, contrastive_free, contrastive_perturbed,
                                         il_loss, total_loss)
        from pp_r2r.train.rollout import sample_rollout, teacher_rollout

        t0 = time.perf_counter()
        self.model.train()
        r2r = [self.train_items[next(self.order)] for _ in range(cfg.batch_size)]
        pool = self.pool.sample(self.rng, cfg.pool_batch_size) if cfg.uses_pool else []
        plans = (plan_perturbations(r2r, self.table, self.rng, cfg.perturb_prob)
                 if cfg.progressive else [None] * len(r2r))
        intra_f = self._intra(r2r, False) if cfg.contrastive else [[] for _ in r2r]
        intra_p = self._intra(pool, True) if cfg.contrastive else [[] for _ in pool]
        extra = [x for group in intra_f + intra_p for x in group]
        main = r2r + pool
        seqs = main + extra
        encoded = self.encoder(self.model, [it.instruction for it in seqs])

        teach = teacher_rollout(self.model, self.env.batch(seqs),
                                self.encoder.take(encoded, [it.instruction for it in seqs]))
        il_mask = teach.mask.clone()
        il_mask[:, len(main):] = False
        l_il = il_loss(teach.logits, teach.targets, il_mask)

        sbatch = self.env.batch(main, list(plans) + [None] * len(pool))
        sample = sample_rollout(self.model, sbatch,
                                self.encoder.take(encoded, [it.instruction for it in main]),
                                self.generator, cfg.max_steps)
        rl = a2c_loss(sample.log_probs, sample.entropies, sample.values, sample.rewards,
                      sample.mask, sample.last_value, sample.unfinished, cfg.gamma)
        cut_rows = set()
        planned = blocked = 0
        for ev, path in zip(sample.events, sample.paths):
            if ev.planned:
                planned += 1
                cut_rows.add(ev.index)
                it = main[ev.index]
                new = self.table.item(it, ev.perturbation)
                self.pool.offer(new, PoolRecord(n, it.instr_id, tuple(path), ev.edge[1]))
            else:
                blocked += 1
        success = [sbatch.goal_distance(b) < 3.0 for b in range(len(r2r))]

        zero = torch.zeros((), device=self.device)
        l_f = l_p = zero
        if cfg.contrastive:
            H = cfg.hidden
            offsets, pos = [], len(main)
            for group in intra_f + intra_p:
                offsets.append(list(range(pos, pos + len(group))))
                pos += len(group)

            def negatives(rows):
                K = max((len(offsets[r]) for r in rows), default=0)
                neg = torch.zeros((len(rows), K, H), device=self.device)
                mask = torch.zeros((len(rows), K), dtype=torch.bool, device=self.device)
                for i, r in enumerate(rows):
                    idx = offsets[r]
                    if idx:
                        neg[i, : len(idx)] = teach.encodings[idx]
                        mask[i, : len(idx)] = True
                return neg, mask

            free = [b for b in range(len(r2r)) if b not in cut_rows]
            if free:
                neg, mask = negatives(free)
                groups = torch.tensor([r2r[b].group for b in free], device=self.device)
                l_f = contrastive_free(sample.encodings[free], teach.encodings[free], neg, mask,
                                       groups, cfg.tau)
            based = list(range(len(r2r), len(main)))
            if based:
                neg, mask = negatives(based)
                groups = torch.tensor([main[b].group for b in based], device=self.device)
                l_p = contrastive_perturbed(sample.encodings[based], teach.encodings[based],
                                            neg, mask, groups, cfg.tau)
        loss = total_loss(rl["loss"], l_il, l_f, l_p, cfg.lambda_il, cfg.lambda_f, cfg.lambda_p)
        self.optimizer.zero_grad()
        loss.backward()
        grad = torch.nn.utils.clip_grad_norm_(self.model.parameters(), cfg.grad_clip)
        self.optimizer.step()
        added = self.pool.commit() if cfg.progressive else 0
        return {
            "iter": n,
            "loss": loss.item(), "il": l_il.item(), "rl": rl["loss"].item(),
            "policy": rl["policy"].item(), "critic": rl["critic"].item(),
            "entropy": rl["entropy"].item(), "lf": l_f.item(), "lp": l_p.item(),
            "grad_norm": grad.item(),
            "r2r": len(r2r), "perturbed": len(pool), "intra": len(extra),
            "planned_cuts": planned, "blocked": blocked, "pool": len(self.pool),
            "pool_added": added, "sample_sr": sum(success) / len(success),
            "seconds": round(time.perf_counter() - t0, 4),
        }

    def checkpoint(self, name: str, n: int) -> Path:
        path = self.run_dir / "checkpoints" / name
        path.parent.mkdir(exist_ok=True)
        self.torch.save({
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "iteration": n,
            "agent": self.agent_config.to_json(),
            "config": self.config.to_json(),
            "pool": [list(it.key) for it in self.pool.items] if self.config.progressive else [],
        }, path)
        return path

    def run(self) -> list[dict]:
        cfg, log = self.config, []
        with open(self.run_dir / "log.jsonl", "wb") as f:
            for n in self.progress(range(1, cfg.iters + 1), f"train {cfg.variant}"):
                rec = self.iteration(n)
                log.append(rec)
                f.write(dumps_data(rec))
                f.flush()
                if cfg.save_every and n % cfg.save_every == 0:
                    self.checkpoint(f"iter_{n:06d}.pt", n)
        self.checkpoint("last.pt", cfg.iters)
        return log


# --- evaluation ------------------------------------------------------------------------


def _predict(model, env, encoder, items: list[Item], max_steps: int, batch_size: int):
    from pp_r2r.train.rollout import greedy_rollout

    preds, encounters = [], 0
    for s in range(0, len(items), batch_size):
        chunk = items[s : s + batch_size]
        batch = env.batch(chunk)
        texts = [it.instruction for it in chunk]
        encoded = encoder(model, texts)
        res = greedy_rollout(model, batch, encoder.take(encoded, texts), max_steps)
        encounters += len(res.events)
        preds.extend({"instr_id": it.instr_id, "trajectory": batch.trajectory(b)}
                     for b, it in enumerate(chunk))
    return preds, encounters


def evaluate_agent(model, env, encoder, sources: Sources, out_dir: str | Path, *,
                   max_steps: int = 20, batch_size: int = 64, limit: int | None = None,
                   progress: Callable = _identity) -> dict:
    """Greedy rollouts on val_seen and val_unseen, per-free (R2R) and per-based (PP-R2R),
    scored by :func:`pp_r2r.evaluate.evaluate`.

    Returns ``{split: {setting: summary}}`` for the splits the sources have; each summary is the
    evaluator's, plus ``blocked_choices`` (how often the agent chose a deleted edge and took its
    alternative). Predictions and summaries are written to ``out_dir``.
    """
    from pp_r2r.evaluate import evaluate

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model.eval()
    jobs = []
    for split in EVAL_SPLITS:
        if split in sources.r2r:
            jobs.append((split, "per-free", sources.r2r[split], None))
        f = sources.pp_r2r_file(split)
        if f is not None:
            jobs.append((split, "per-based", sources.dataset, f))
    results: dict = {}
    for split, setting, dataset, file in progress(jobs, "evaluate"):
        entries = read_entries(file if file is not None else dataset)
        if limit is not None:
            entries = entries[:limit]
        if not entries:
            continue
        items = make_items(entries, str(file or dataset))
        preds, encounters = _predict(model, env, encoder, items, max_steps, batch_size)
        name = f"{split}_{setting}"
        (out_dir / f"{name}_predictions.json").write_bytes(dumps_data(preds))
        if limit is not None:  # score the same entries: a split file of just them
            sub = out_dir / f"{name}_entries.json"
            sub.write_bytes(dumps_data(entries))
            res = evaluate(sub, split, preds, connectivity=sources.connectivity)
        else:
            res = evaluate(dataset, split, preds, connectivity=sources.connectivity)
        summary = dict(res.summary, blocked_choices=encounters)
        (out_dir / f"{name}_summary.json").write_bytes(dumps_meta(summary))
        results.setdefault(split, {})[setting] = summary
    return results


def load_agent(run_dir: str | Path, checkpoint: str = "last.pt", device: str = "cpu"):
    """``(model, vocab, config)`` of a finished or running run."""
    torch = require_torch()
    from pp_r2r.train.model import AgentConfig, Seq2SeqAgent
    from pp_r2r.train.vocab import Vocab

    run_dir = Path(run_dir)
    path = run_dir / "checkpoints" / checkpoint
    if not path.is_file():
        raise TrainError(f"{path}: no such checkpoint")
    state = torch.load(path, map_location=device, weights_only=True)
    model = Seq2SeqAgent(AgentConfig(**state["agent"]))
    model.load_state_dict(state["model"])
    return model.to(device), Vocab.load(run_dir / "vocab.json"), TrainConfig(**state["config"])


# --- the run -------------------------------------------------------------------------------


def train(config: TrainConfig, out: str | Path, *, force: bool = False,
          progress: Callable[[Iterable[T], str], Iterable[T]] = _identity) -> TrainResult:
    """Train one variant and evaluate it (see the module docstring).

    Parameters
    ----------
    config : TrainConfig
        A ``gt_policy`` of ``None`` becomes the dataset's (``rejoin`` for the demo sample);
        ``config.json``, the checkpoints and ``results.json`` record the policy used.
    out : path
        The run directory (created; an existing run there is replaced only with ``force``).
    force : bool
    progress : callable
        ``progress(iterable, label)`` wraps the iterations and the evaluation jobs.

    Returns
    -------
    TrainResult
        The run directory, ``results.json``'s content and the log records.

    Raises
    ------
    TrainError
        No torch, no CUDA for ``device="cuda"``, a run directory in the way, or only some of
        ``data`` / ``r2r`` / ``connectivity``.
    InputError
        Missing or mismatched inputs (see :func:`~pp_r2r.train.data.resolve_sources`).
    """
    require_torch()
    import pp_r2r.evaluate  # noqa: F401 - fail now, not after the training, if it cannot load
    from pp_r2r.train import rollout  # noqa: F401

    run_dir = Path(out)
    # Check the inputs before touching the run directory.
    if sum(x is not None for x in (config.data, config.r2r, config.connectivity)) not in (0, 3):
        resolve_sources(config.data, config.r2r, config.connectivity)
    _prepare_dir(run_dir, force)
    start = time.perf_counter()
    sources = resolve_sources(config.data, config.r2r, config.connectivity,
                              work_dir=run_dir / "data", gt_policy=config.gt_policy)
    config = replace(config, gt_policy=config.gt_policy or sources.gt_policy)
    (run_dir / "config.json").write_bytes(dumps_meta(
        {"config": config.to_json(), "sources": sources.to_json()}))
    trainer = _Trainer(config, sources, run_dir, progress)
    log = trainer.run()
    train_seconds = time.perf_counter() - start
    results = evaluate_agent(trainer.model, trainer.env, trainer.encoder, sources,
                             run_dir / "eval", max_steps=config.max_steps,
                             batch_size=config.eval_batch_size, limit=config.eval_limit,
                             progress=progress)
    k = max(1, min(10, len(log) // 4))
    summary = {
        "variant": config.variant,
        "iters": config.iters,
        "seed": config.seed,
        "config": config.to_json(),
        "sources": sources.to_json(),
        "train": {
            "seconds": round(train_seconds, 1),
            "first_loss": _mean(r["loss"] for r in log[:k]),
            "last_loss": _mean(r["loss"] for r in log[-k:]),
            "first_il": _mean(r["il"] for r in log[:k]),
            "last_il": _mean(r["il"] for r in log[-k:]),
            "pool": len(trainer.pool),
            "planned_cuts": sum(r["planned_cuts"] for r in log),
        },
        "eval": results,
        "seconds": round(time.perf_counter() - start, 1),
    }
    (run_dir / "results.json").write_bytes(dumps_meta(summary))
    return TrainResult(run_dir, summary, log, trainer.pool)


def _mean(values) -> float | None:
    values = list(values)
    return math.fsum(values) / len(values) if values else None
