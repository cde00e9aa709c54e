"""Scoring that reads two predictions files on one split: both settings side by side
(:func:`evaluate_settings`, ``pp-r2r eval --results-free``) and two agents compared
(:func:`compare_results`, ``pp-r2r eval --against``).

Both open the split once (:func:`pp_r2r.evaluate.open_run`, with the same ``--ids`` subset)
and score both files on the same instructions, so that every difference is paired.
"""

from __future__ import annotations

import os
from typing import Sequence

from pp_r2r.core.ndh_scoring import ndh_means
from pp_r2r.core.scoring import summarize
from pp_r2r.errors import InputError
from pp_r2r.evaluate import EvalResult, Run, check_options, open_run, score_run
from pp_r2r.results.compare import RESAMPLES, SEED, paired_comparison
from pp_r2r.results.groups import group_records

__all__ = ["evaluate_settings", "compare_results", "drop", "groups_by_setting"]

Predictions = str | os.PathLike | Sequence


def drop(free: dict, based: dict) -> dict:
    """Every metric's drop from per-free to per-based: ``free[m] - based[m]`` (for TL and NE a
    negative drop is an increase).

    >>> drop({"SR": 60.0, "NE": 4.0}, {"SR": 45.5, "NE": 6.5})
    {'SR': 14.5, 'NE': -2.5}
    """
    return {m: free[m] - based[m] for m in free}


def _summary(records: list[dict], invalid_moves: str, num_paths: int) -> dict:
    """:func:`~pp_r2r.core.scoring.summarize`, with the NDH metrics (``ndh``) of NDH records."""
    s = summarize(records, invalid_moves=invalid_moves, num_paths=num_paths)
    if all("goal_progress" in r for r in records):
        s["ndh"] = ndh_means(records)
    return s


def _head(run: Run, graph: str) -> dict:
    return {"split": run.split.name, "file": str(run.split.path), "dataset": run.dataset,
            "graph": graph, "num_paths": len(run.episodes),
            "num_episodes": sum(len(e.instr_ids) for e in run.episodes)}


def _subset(summary: dict, run: Run, *skipped: int) -> dict:
    if run.subset is not None:
        summary["subset"] = run.subset.as_dict(sum(skipped))
    return summary


def evaluate_settings(dataset, split: str | None, results: Predictions,
                      results_free: Predictions, *, connectivity=None, graph: str = "episode",
                      invalid_moves: str = "refuse", progress=None, verify: bool = True,
                      path_field: str | None = None, ids=None, by: str | None = None
                      ) -> EvalResult:
    """Score the per-based predictions ``results`` on a PP-R2R split's episodes and the
    per-free ``results_free`` on each entry's original path (the same instructions, the
    unperturbed episode: :func:`pp_r2r.results.episodes.per_free`). ``results`` names
    instructions by the split's ``instr_id``; ``results_free`` by the same ids or by the
    originals' R2R ones (``<original_path_id>_<k>``: an agent's predictions on the R2R split,
    one scored on every episode of its path; ``results_free_ids`` says which, and
    ``results_free_not_scored`` counts those of R2R paths without an episode). The parameters
    are :func:`pp_r2r.evaluate.evaluate`'s.

    The summary holds ``per-free`` and ``per-based`` (each a
    :func:`pp_r2r.core.scoring.summarize`), and ``drop`` (:func:`drop` of their metrics);
    with ``by``, ``by`` (:func:`groups_by_setting`). ``episodes`` are the per-based records
    then the per-free ones.

    Raises :class:`~pp_r2r.errors.InputError` for a split with an entry that is not a
    per-based episode, and what :func:`pp_r2r.evaluate.evaluate` raises.
    """
    check_options(graph, invalid_moves, path_field)
    run = open_run(dataset, split, connectivity=connectivity, verify=verify,
                   path_field=path_field, ids=ids)
    for e in run.episodes:
        if e.cuts is None:
            raise InputError(f"{e.where}: no perturbation - --results-free scores the per-free "
                             "episodes of a PP-R2R split beside its per-based ones")
    options = dict(graph=graph, invalid_moves=invalid_moves, progress=progress)
    based = score_run(run, results, **options)
    free = score_run(run, results_free, free=True, **options)
    sb = _summary(based.records, invalid_moves, len(run.episodes))
    sf = _summary(free.records, invalid_moves, len(run.episodes))
    summary = {**_head(run, graph), "results": based.source, "results_free": free.source,
               "results_free_ids": "original_path_id" if free.by_original else "path_id",
               "per-free": sf, "per-based": sb, "drop": drop(sf["metrics"], sb["metrics"])}
    if free.by_original:
        summary["results_free_not_scored"] = free.skipped
    if by is not None:
        summary["by"] = groups_by_setting(by, free.records, based.records, run.group_keys(by))
    skipped = based.skipped + (0 if free.by_original else free.skipped)
    return EvalResult(_subset(summary, run, skipped), based.records + free.records)


def groups_by_setting(by: str, free: list[dict], based: list[dict], keys: dict) -> dict:
    """The ``by`` field of both settings: per group (:mod:`pp_r2r.results.groups`), its
    counts and, for ``per-free`` and ``per-based``, its ``metrics``, ``invalid_moves`` and
    ``refused_moves``, then the ``drop``. Both record lists score the same instructions, so
    the groups are the same."""
    gf, gb = group_records(by, free, keys), group_records(by, based, keys)
    out = []
    for f, b in zip(gf["groups"], gb["groups"]):
        setting = {name: {k: g[k] for k in ("metrics", "invalid_moves", "refused_moves")}
                   for name, g in (("per-free", f), ("per-based", b))}
        out.append({"group": b["group"], "num_episodes": b["num_episodes"],
                    "num_paths": b["num_paths"], **setting,
                    "drop": drop(f["metrics"], b["metrics"])})
    return {"by": by, "groups": out}


def compare_results(dataset, split: str | None, results: Predictions, against: Predictions, *,
                    seed: int = SEED, resamples: int = RESAMPLES, connectivity=None,
                    graph: str = "episode", invalid_moves: str = "refuse", progress=None,
                    verify: bool = True, path_field: str | None = None, ids=None
                    ) -> EvalResult:
    """Score predictions A (``results``) and B (``against``) on the same instructions and
    compare them (:func:`pp_r2r.results.compare.paired_comparison`: A - B, a paired bootstrap
    interval drawn with ``seed`` and ``resamples``, the share of instructions that differ).

    The summary holds ``A`` and ``B`` (each a :func:`pp_r2r.core.scoring.summarize`) and
    ``comparison``; ``episodes`` are A's records then B's. Raises what
    :func:`pp_r2r.evaluate.evaluate` raises, and ``ValueError`` for ``resamples < 1``.
    """
    check_options(graph, invalid_moves, path_field)
    if resamples < 1:
        raise ValueError("resamples must be at least 1")
    run = open_run(dataset, split, connectivity=connectivity, verify=verify,
                   path_field=path_field, ids=ids)
    options = dict(graph=graph, invalid_moves=invalid_moves, progress=progress)
    source_a, a, _, skipped_a, _ = score_run(run, results, **options)
    source_b, b, _, skipped_b, _ = score_run(run, against, **options)
    sa = _summary(a, invalid_moves, len(run.episodes))
    sb = _summary(b, invalid_moves, len(run.episodes))
    summary = {**_head(run, graph), "setting": sa["setting"], "results": source_a,
               "against": source_b, "A": sa, "B": sb,
               "comparison": paired_comparison(a, b, resamples=resamples, seed=seed)}
    return EvalResult(_subset(summary, run, skipped_a, skipped_b), a + b)

