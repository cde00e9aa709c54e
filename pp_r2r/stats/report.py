"""What ``pp-r2r stats`` was given (:func:`input_kind`) and what it shows (:func:`stats_report`)."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from pp_r2r.errors import InputError
from pp_r2r.io.jsonio import write_atomic
from pp_r2r.stats.formats import render, with_comparison

__all__ = ["BUILD_OPTIONS", "input_kind", "StatsReport", "stats_report"]

BUILD_OPTIONS = ("--radius", "--deletions", "--consecutive", "--gt-policy")
"""The options of ``pp-r2r stats`` that are the build's, for R2R files only."""


_SPLIT_FILE = re.compile(r".*\.jsonl?(\.gz)?", re.IGNORECASE)


def _names_a_dataset(arg: str) -> bool:
    """Whether ``arg`` is, or would be, a dataset directory: a folder, or a path that is not
    there and is not named like an R2R file (``.json``, ``.jsonl``, maybe ``.gz``).

    >>> _names_a_dataset("out/pp_r2r/1.0.0"), _names_a_dataset("data/R2R_val_seen.json")
    (True, False)
    """
    path = Path(arg)
    if path.is_dir():
        return True
    return not path.exists() and not _SPLIT_FILE.fullmatch(arg.rpartition("=")[2])


def input_kind(
    inputs: Sequence[str],
    connectivity=None,
    radius=None,
    *,
    deletions: int | None = None,
    consecutive: bool | None = None,
    gt_policy: str | None = None,
) -> str:
    """``"dataset"`` or ``"r2r"``: what ``pp-r2r stats`` was given.

    One input and no ``connectivity`` is a dataset directory; with ``connectivity``, one input
    that is a directory is a dataset directory (the graphs then give the lengths of paths that
    were not perturbed), and so is one that is not there and is not named like an R2R file
    (so that a mistyped dataset directory is said to be missing); anything else is R2R-format
    files. ``ValueError`` for a combination that
    makes no sense (a usage error): the build options ``radius``, ``deletions``,
    ``consecutive`` and ``gt_policy`` (``None``: not given) apply to R2R input only.
    """
    if not inputs:
        raise ValueError("give a dataset directory, or --connectivity DIR and R2R files")
    if connectivity is None:
        if len(inputs) > 1:
            raise ValueError(
                "several inputs are R2R files, which need --connectivity DIR "
                "(a dataset directory is given alone)"
            )
        kind = "dataset"
    else:
        kind = "dataset" if len(inputs) == 1 and _names_a_dataset(inputs[0]) else "r2r"
    if kind == "dataset" and radius is not None:
        raise ValueError(
            "--radius applies to R2R input only; a dataset directory keeps the radius it was "
            "built with"
        )
    given = [o for o, v in zip(BUILD_OPTIONS[1:], (deletions, consecutive, gt_policy))
             if v is not None]
    if kind == "dataset" and given:
        raise ValueError(
            f"{', '.join(given)} {'applies' if len(given) == 1 else 'apply'} to R2R input "
            "only; a dataset directory keeps the setting it was built with (manifest config)"
        )
    return kind


@dataclass(frozen=True)
class StatsReport:
    """What ``pp-r2r stats`` shows: the rendered text, the data, and notes for stderr.

    ``notes`` are those of the tables shown (each note belongs to one table), with those of
    the comparison with the paper when it is shown.
    """

    text: str
    stats: dict
    notes: tuple[str, ...]


def stats_report(
    stats: dict,
    *,
    fmt: str = "markdown",
    table: str = "all",
    compare: str | None = None,
    out: str | os.PathLike | None = None,
) -> StatsReport:
    """Render ``stats`` (:func:`pp_r2r.stats.render`) and, with ``out``, write it atomically.

    ``stats`` is what :func:`pp_r2r.stats.dataset_stats` returns. Nothing is written unless
    the rendering succeeded.
    """
    if compare == "paper" and stats.get("config", {}).get("format") == "ndh":
        raise InputError("--compare paper: the paper's Tables 1-3 are R2R's, and this is an NDH "
                         "build (docs/ndh.md gives PP-NDH's own counts) - leave --compare out")
    text = render(stats, fmt, table, compare)
    if out is not None:
        write_atomic(out, text.encode())
    notes = with_comparison(stats, table, compare)["notes"]
    return StatsReport(text, stats, tuple(n["text"] for n in notes))
