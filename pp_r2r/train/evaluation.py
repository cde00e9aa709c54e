"""Greedy evaluation of the agent: the final one of a run, and the periodic validation.

Each split is scored per-free (its R2R file) and per-based (the PP-R2R split of the same name)
with the evaluator's library, :mod:`pp_r2r.core.scoring`, as ``pp-r2r eval`` scores a
submission.

The **periodic validation** (``eval_every``) scores a fixed subset of each validation split:
``eval_paths`` R2R paths taken at an even stride through the split, and the PP-R2R entries
made from those same paths, so the per-free and per-based numbers are about the same
trajectories. Its numbers go into the run's log, for the figure of SPL against the share of
perturbed data (:mod:`pp_r2r.train.figure`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Iterable, TypeVar

from pp_r2r.io.jsonio import dumps_data, dumps_meta
from pp_r2r.proper.items import Item, make_items
from pp_r2r.train.data import EVAL_SPLITS, Sources

__all__ = ["SETTINGS", "evaluate_agent", "Validation"]

T = TypeVar("T")
SETTINGS = ("per-free", "per-based")
"""Evaluation settings: the R2R split, and the PP-R2R split of the same name."""
CURVE_METRICS = ("NE", "SR", "SPL")


def _identity(iterable: Iterable[T], label: str) -> Iterable[T]:
    return iterable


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


def _score(env, items: list[Item], preds: list, num_paths: int) -> dict:
    """The evaluator's summary of ``preds`` (one per item, in order), scored as ``pp-r2r eval``
    scores them (:mod:`pp_r2r.core.scoring`: each episode on its graph, the default policy for
    invalid moves)."""
    from pp_r2r.core.entry import cuts_of
    from pp_r2r.core.scoring import Scorer, summarize

    scorers: dict[int, Scorer] = {}
    records = []
    for it, pred in zip(items, preds, strict=True):
        scorer = scorers.get(id(it.entry))
        if scorer is None:
            e = it.entry
            cuts = cuts_of(e["perturbation"]) if "perturbation" in e else None
            scorer = scorers[id(it.entry)] = Scorer(env.nav.episode(e), cuts)
        records.append(scorer.record(it.instr_id, pred["trajectory"], it.instr_id))
    return summarize(records, num_paths=num_paths)


def _jobs(sources: Sources):
    for split in EVAL_SPLITS:
        if split in sources.r2r:
            yield split, "per-free", sources.r2r[split]
        f = sources.pp_r2r_file(split)
        if f is not None:
            yield split, "per-based", f


def evaluate_agent(model, env, encoder, sources: Sources, out_dir: str | Path, *,
                   max_steps: int = 20, batch_size: int = 64, limit: int | None = None,
                   progress: Callable = _identity) -> dict:
    """Greedy rollouts on val_seen and val_unseen, per-free (R2R) and per-based (PP-R2R).

    Returns ``{split: {setting: summary}}`` for the splits the sources have; each summary is the
    evaluator's, plus ``blocked_choices`` (how often the agent chose a deleted edge and took its
    alternative), and the ``split`` and ``source`` file scored. Predictions and summaries are
    written to ``out_dir``; with ``limit``, only the first ``limit`` entries of each split are
    scored.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    model.eval()
    results: dict = {}
    for split, setting, file in progress(list(_jobs(sources)), "evaluate"):
        entries = sources.entries(split, setting)
        if limit is not None:
            entries = entries[:limit]
        if not entries:
            continue
        items = make_items(entries, str(file))
        preds, encounters = _predict(model, env, encoder, items, max_steps, batch_size)
        name = f"{split}_{setting}"
        (out_dir / f"{name}_predictions.json").write_bytes(dumps_data(preds))
        summary = dict(_score(env, items, preds, len(entries)), split=split,
                       source=str(file), blocked_choices=encounters)
        (out_dir / f"{name}_summary.json").write_bytes(dumps_meta(summary))
        results.setdefault(split, {})[setting] = summary
    return results


def subset(r2r: list, pp_r2r: list, paths: int) -> tuple[list, list]:
    """``paths`` R2R entries at an even stride, and the PP-R2R entries made from them.

    >>> free = [{"path_id": i} for i in range(10)]
    >>> based = [{"path_id": 100 + i, "original_path_id": i} for i in (1, 2, 2, 5)]
    >>> a, b = subset(free, based, 4)
    >>> [e["path_id"] for e in a], [e["path_id"] for e in b]
    ([0, 3, 6, 9], [])
    >>> [e["path_id"] for e in subset(free, based, 5)[1]]
    [102, 102]
    """
    stride = max(1, math.ceil(len(r2r) / paths))
    chosen = r2r[::stride]
    ids = {e["path_id"] for e in chosen}
    return chosen, [e for e in pp_r2r if e.get("original_path_id") in ids]


class Validation:
    """The periodic validation of a run (see the module docstring).

    The subsets are written once to ``out_dir`` (``{split}_{setting}_entries.json``) and scored
    from there.
    """

    def __init__(self, sources: Sources, out_dir: Path, paths: int, max_steps: int,
                 batch_size: int):
        self.sources, self.max_steps, self.batch_size = sources, max_steps, batch_size
        out_dir.mkdir(parents=True, exist_ok=True)
        self.jobs = []
        for split in EVAL_SPLITS:
            if split not in sources.r2r:
                continue
            free, per = subset(sources.entries(split, "per-free"), sources.entries(split),
                               paths)
            for setting, entries in (("per-free", free), ("per-based", per)):
                if entries:
                    f = out_dir / f"{split}_{setting}_entries.json"
                    f.write_bytes(dumps_data(entries))
                    self.jobs.append((split, setting, entries, make_items(entries, str(f))))

    def __call__(self, model, env, encoder) -> dict:
        """``{split: {setting: {NE, SR, SPL}}}`` of the agent now."""
        model.eval()
        out: dict = {}
        for split, setting, entries, items in self.jobs:
            preds, _ = _predict(model, env, encoder, items, self.max_steps, self.batch_size)
            m = _score(env, items, preds, len(entries))["metrics"]
            out.setdefault(split, {})[setting] = {k: m[k] for k in CURVE_METRICS}
        return out
