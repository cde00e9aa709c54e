"""The training loop of the four variants: a run directory, checkpoints, resuming, the log and
the final evaluation.

One **iteration** (:meth:`pp_r2r.train.trainer.Trainer.iteration`) is one update on a
minibatch:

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
   (:func:`~pp_r2r.proper.pool.plan_perturbations`); a GT-matched rollout is cut there and the
   perturbed trajectory is offered to the pool;
4. ``L = L_RL + lambda_il L_IL (+ lambda_f L_f + lambda_p L_p for proper, after
   contrastive_warmup iterations)`` (Eq. 8), one Adam step, and the pool takes the iteration's
   new items (Algorithm 2, line 8).

``gt_policy`` (the ground-truth policy of the Algorithm 2 pool and of the intra-negatives)
defaults to the dataset's (manifest ``config.gt_policy``, ``rejoin`` where it has none); the
run's ``config.json`` records the policy used.

**Fine-tuning.** With ``init`` the agent starts from a checkpoint's weights (its vocabulary and
shape must be the run's), and with ``init_optimizer`` from its Adam state too; ``config.json``
records the checkpoint's path, SHA-256 and iteration, by which ``train-report`` pairs runs.

The run directory holds ``config.json``, ``vocab.json``, ``log.jsonl`` (one line per
iteration; with ``eval_every`` some lines carry the periodic validation under ``val``),
``checkpoints/last.pt`` (every ``save_every`` iterations and at the end: what ``resume``
continues from), ``eval/`` (predictions and the evaluator's summary per split and setting)
and, written last, ``results.json``. A directory without ``results.json`` is an unfinished
run. The log holds no timings, so a resumed run's log is byte for byte that of an
uninterrupted one.
"""

from __future__ import annotations

import math
import os
import shutil
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterable, TypeVar

import orjson

from pp_r2r.errors import InputError, TrainError
from pp_r2r.io.files import LIMITS, check_regular, read_user_bytes
from pp_r2r.io.jsonio import dumps_data, dumps_meta
from pp_r2r.train import require_torch
from pp_r2r.proper.pool import ProgressivePool
from pp_r2r.train.checkpoint import checkpoint_path, load_checkpoint, read_init
from pp_r2r.train.config import TrainConfig
from pp_r2r.train.data import resolve_sources
from pp_r2r.train.evaluation import SETTINGS, Validation, evaluate_agent
from pp_r2r.train.report import log_records, read_log, read_results

__all__ = ["TrainConfig", "TrainResult", "Interrupted", "train", "evaluate_agent",
           "load_agent", "SETTINGS", "LOSS_TERMS", "window"]

T = TypeVar("T")
LOSS_TERMS = ("il", "rl", "lf", "lp", "loss")
"""The loss terms of the log that the summary averages: ``L_IL``, ``L_RL``, ``L_f``, ``L_p``
and Eq. 8's total."""


@dataclass
class TrainResult:
    run_dir: Path
    results: dict
    log: list = field(default_factory=list)
    pool: ProgressivePool | None = None
    """The final pool (its items and how each came in); ``None`` for a run found finished."""
    resumed_from: int | None = None
    """The iteration the run was resumed from; ``None`` if it started afresh."""


class Interrupted(Exception):
    """``should_stop`` asked the run to stop: it saved its checkpoint after ``iteration``."""

    def __init__(self, run_dir: Path, iteration: int, iters: int):
        super().__init__(f"{run_dir}: stopped after iteration {iteration} of {iters}")
        self.run_dir, self.iteration, self.iters = run_dir, iteration, iters


def _identity(iterable: Iterable[T], label: str) -> Iterable[T]:
    return iterable


def _never() -> bool:
    return False


def window(n: int) -> int:
    """Iterations the summary averages at each end of a run of ``n``: a fifth, from 1 to 100.

    >>> [window(n) for n in (2, 50, 2000, 10000)]
    [1, 10, 100, 100]
    """
    return max(1, min(100, n // 5))


def _prepare_dir(run_dir: Path, force: bool) -> None:
    if run_dir.exists() and (not run_dir.is_dir() or any(run_dir.iterdir())):
        if not force:
            raise TrainError(f"{run_dir} already exists - pass --force to replace the run there, "
                             "or --resume to continue it")
        if not (run_dir / "config.json").is_file():
            raise TrainError(
                f"{run_dir} is not a run directory (no config.json) - --force replaces only a "
                "run; choose another --out"
            )
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)


def _recorded(run_dir: Path) -> dict | None:
    """The run's ``config.json``, or ``None`` where there is none that can be read (a regular
    file within its bound, :func:`~pp_r2r.io.files.read_user_bytes`: a pipe is not waited on)."""
    try:
        return orjson.loads(read_user_bytes(run_dir / "config.json", "run config",
                                            LIMITS["config"]))
    except (InputError, orjson.JSONDecodeError):
        return None


def _check_same(run_dir: Path, recorded: dict, config: TrainConfig) -> None:
    """Refuse a ``resume`` whose options are not the run's (``iters`` aside)."""
    try:
        before = TrainConfig.from_json(recorded["config"])
    except (KeyError, TypeError, ValueError) as err:
        raise TrainError(f"{run_dir / 'config.json'}: not the config of pp-r2r train: {err}"
                         ) from err
    if config.gt_policy is None:  # the dataset's, as the run resolved it
        config = replace(config, gt_policy=before.gt_policy)
    diff = [d for d in before.differences(config) if not d.startswith("iters:")]
    if diff:
        raise TrainError(f"{run_dir}: --resume with other options than the run's ("
                         f"{'; '.join(diff)}) - give the options it was started with")


def _cut_log(run_dir: Path, upto: int) -> list[dict]:
    """The log's first ``upto`` records, the file cut to them (a resumed run redoes the rest)."""
    keep = [ln for ln in read_log(run_dir)[:upto] if ln.endswith(b"\n")]
    if len(keep) != upto:
        raise TrainError(f"{run_dir / 'log.jsonl'}: {len(keep)} complete lines where the "
                         f"checkpoint has {upto} iterations - the run cannot be resumed; start "
                         "it again with --force")
    records = log_records(run_dir, keep)
    (run_dir / "log.jsonl").write_bytes(b"".join(keep))
    return records


def _start(config: TrainConfig, run_dir: Path, force: bool, resume: bool, build,
           verify: bool = True):
    """``(config, sources, checkpoint state or None, finished results or None)``.

    On ``resume`` only ``iters`` may differ from the run's: a run goes on to the new number
    (or stops at it, if it is not below the iterations done), a finished one is trained on.
    A named dataset is checked (:func:`~pp_r2r.train.data.resolve_sources`) before the run
    directory is touched.
    """
    named = sum(x is not None for x in (config.data, config.r2r, config.connectivity))
    if named not in (0, 3):
        resolve_sources(config.data, config.r2r, config.connectivity)  # raises
    recorded = _recorded(run_dir) if resume else None
    state = None
    if recorded is not None:
        _check_same(run_dir, recorded, config)
        if (os.path.lexists(run_dir / "results.json")
                and recorded["config"].get("iters") == config.iters):
            return config, None, None, read_results(run_dir)
    sources = (resolve_sources(config.data, config.r2r, config.connectivity, verify=verify)
               if named else None)
    if recorded is not None and os.path.lexists(run_dir / "checkpoints" / "last.pt"):
        # whatever is there is read as a checkpoint (a pipe or a folder is refused, one line),
        # never taken for "no checkpoint yet", which would start the run again from nothing
        state = load_checkpoint(require_torch(), run_dir, config.device)
        if state["iteration"] > config.iters:
            raise TrainError(f"{run_dir}: --iters {config.iters} is below the "
                             f"{state['iteration']} iterations the run has done")
    if state is None:
        _prepare_dir(run_dir, force or recorded is not None)
    if sources is None:  # the demo sample, its PP-R2R built into the run directory
        sources = resolve_sources(work_dir=run_dir / "data", gt_policy=config.gt_policy,
                                  build=build, verify=verify)
    return replace(config, gt_policy=config.gt_policy or sources.gt_policy), sources, state, None


def _open_run(torch, Trainer, config: TrainConfig, run_dir: Path, how: tuple):
    """``(config, sources, state, finished, init, trainer)`` of :func:`train` (``how`` is its
    ``force, resume, build, verify``).

    The inputs are checked before the run directory is made: the feature file is a regular file
    within its bound, the ``--init`` checkpoint is read whole. The trainer, which reads the
    features, is made inside the directory; when anything fails, the directory is removed if
    this call made it (nothing of a failed start is left behind).
    """
    if config.features is not None:
        check_regular(config.features, "feature file", LIMITS["features"])
    init = None if config.init is None else read_init(torch, config.init, config.device)
    created = not os.path.lexists(run_dir)
    try:
        config, sources, state, finished = _start(config, run_dir, *how)
        if finished is not None:
            return config, sources, state, finished, init, None
        (run_dir / "config.json").write_bytes(dumps_meta(
            {"config": config.to_json(), "sources": sources.to_json(),
             "init": None if init is None else init.to_json()}))
        return config, sources, state, None, init, Trainer(config, sources, run_dir, init)
    except BaseException:
        if created:
            shutil.rmtree(run_dir, ignore_errors=True)
        raise


def _summary(config, sources, init, trainer, log, results, seconds) -> dict:
    k = window(len(log))
    return {
        "variant": config.variant,
        "iters": config.iters,
        "seed": config.seed,
        "config": config.to_json(),
        "sources": sources.to_json(),
        "init": None if init is None else init.to_json(),
        "train": {
            "seconds": round(trainer.seconds, 1),
            "seconds_per_iteration": (round(trainer.seconds / len(log), 4) if log else None),
            "window": k,
            "first": {t: _mean(r[t] for r in log[:k]) for t in LOSS_TERMS + ("sample_sr",)},
            "last": {t: _mean(r[t] for r in log[-k:]) for t in LOSS_TERMS + ("sample_sr",)},
            "pool": len(trainer.pool),
            "r2r_items": len(trainer.train_items),
            "share": trainer.share(),
            "planned_cuts": sum(r["planned_cuts"] for r in log),
        },
        "eval": results,
        "seconds": round(seconds, 1),
    }


def _iterate(trainer, log: list, validation, progress, should_stop) -> None:
    cfg, run_dir = trainer.config, trainer.run_dir
    with open(run_dir / "log.jsonl", "ab") as f:
        for n in progress(range(trainer.done + 1, cfg.iters + 1), f"train {cfg.variant}"):
            t0 = time.perf_counter()
            rec = trainer.iteration(n)
            trainer.seconds += time.perf_counter() - t0  # training only, not the validation
            if validation is not None and n % cfg.eval_every == 0:
                rec["val"] = validation(trainer.model, trainer.env, trainer.encoder)
            log.append(rec)
            f.write(dumps_data(rec))
            f.flush()
            if (cfg.save_every and n % cfg.save_every == 0) or n == cfg.iters:
                trainer.checkpoint()
            if n < cfg.iters and should_stop():
                trainer.checkpoint()
                raise Interrupted(run_dir, n, cfg.iters)
    if trainer.done == 0 or not (run_dir / "checkpoints" / "last.pt").is_file():
        trainer.checkpoint()
    if should_stop():  # asked during the last iteration: the evaluation is left to --resume
        raise Interrupted(run_dir, trainer.done, cfg.iters)


def train(config: TrainConfig, out: str | Path, *, force: bool = False, resume: bool = False,
          build: Callable | None = None,
          progress: Callable[[Iterable[T], str], Iterable[T]] = _identity,
          should_stop: Callable[[], bool] = _never, verify: bool = True) -> TrainResult:
    """Train one variant and evaluate it (see the module docstring).

    Parameters
    ----------
    config : TrainConfig
        A ``gt_policy`` of ``None`` becomes the dataset's; ``config.json``, the checkpoints and
        ``results.json`` record the policy used.
    out : path
        The run directory (created; an existing run there is replaced only with ``force``).
    force : bool
    resume : bool
        Continue the run in ``out`` from its checkpoint (``config`` must be the run's, but for
        ``iters``, which may grow, or shrink to no fewer than the iterations done); a finished
        run with the same ``iters`` is returned as it is, a missing one (or one without a
        checkpoint yet) is started.
    build : callable, optional
        :func:`pp_r2r.builder.build_dataset`, to build the bundled demo sample's PP-R2R into
        ``out/data`` when ``config`` names no dataset (the command line passes it).
    progress : callable
        ``progress(iterable, label)`` wraps the iterations and the evaluation jobs.
    should_stop : callable
        Asked after each iteration; when it answers true the run saves its checkpoint and
        raises :class:`Interrupted` (``pp-r2r train`` answers true after a Ctrl-C).
    verify : bool
        Read the dataset's split files only when they are the ones its manifest lists (see
        :func:`~pp_r2r.train.data.resolve_sources`); ``False`` reads them anyway.

    Returns
    -------
    TrainResult

    Raises
    ------
    TrainError
        No torch, no CUDA for ``device="cuda"``, a run directory in the way, only some of
        ``data`` / ``r2r`` / ``connectivity``, an ``init`` checkpoint that does not fit, or a
        ``resume`` with other options than the run's.
    InputError
        Missing or mismatched inputs (see :func:`~pp_r2r.train.data.resolve_sources`).
    ChecksumMismatch
        With ``verify``: a split file is not the one the dataset's manifest lists.
    Interrupted
        ``should_stop`` answered true.
    """
    torch = require_torch()
    from pp_r2r.train.trainer import Trainer

    run_dir = Path(out)
    config, sources, state, finished, init, trainer = _open_run(
        torch, Trainer, config, run_dir, (force, resume, build, verify))
    start = time.perf_counter()
    if finished is not None:
        return TrainResult(run_dir, finished, [], None, finished["iters"])
    log = []
    if state is not None:
        trainer.restore(state)
        log = _cut_log(run_dir, trainer.done)
        (run_dir / "results.json").unlink(missing_ok=True)  # a finished run trained on
    validation = (Validation(sources, run_dir / "eval" / "periodic", config.eval_paths,
                             config.max_steps, config.eval_batch_size)
                  if config.eval_every else None)
    resumed = None if state is None else trainer.done
    _iterate(trainer, log, validation, progress, should_stop)
    results = evaluate_agent(trainer.model, trainer.env, trainer.encoder, sources,
                             run_dir / "eval", max_steps=config.max_steps,
                             batch_size=config.eval_batch_size, limit=config.eval_limit,
                             progress=progress)
    summary = _summary(config, sources, init, trainer, log, results,
                       time.perf_counter() - start)
    (run_dir / "results.json").write_bytes(dumps_meta(summary))
    return TrainResult(run_dir, summary, log, trainer.pool, resumed)


def load_agent(run_dir: str | Path, checkpoint: str = "last.pt", device: str = "cpu"):
    """``(model, vocab, config)`` of a finished or running run."""
    torch = require_torch()
    from pp_r2r.train.model import AgentConfig, Seq2SeqAgent
    from pp_r2r.train.vocab import Vocab

    run_dir = Path(run_dir)
    state = load_checkpoint(torch, checkpoint_path(run_dir / "checkpoints" / checkpoint), device)
    model = Seq2SeqAgent(AgentConfig(**state["agent"]))
    model.load_state_dict(state["model"])
    return (model.to(device), Vocab.load(run_dir / "vocab.json"),
            TrainConfig.from_json(state["config"]))


def _mean(values) -> float | None:
    values = list(values)
    return math.fsum(values) / len(values) if values else None
