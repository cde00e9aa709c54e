"""Statistics of a dataset or of R2R files: ``pp-r2r stats``."""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path
from typing import Callable, Iterable, Sequence

import click

from pp_r2r.core.perturb import POLICIES
from pp_r2r.cli._common import (cli, force_option, no_verify_option, progress,
                               refuse_existing, _radius)
from pp_r2r.errors import PPR2RError


def r2r_stats(
    connectivity: str | os.PathLike,
    annotations: Sequence,
    *,
    radius: str | float = "mean",
    deletions: int = 1,
    consecutive: bool = False,
    gt_policy: str = "rejoin",
    progress: Callable[[Iterable, str], Iterable] = lambda it, label: it,
) -> dict:
    """The statistics of the PP-R2R that R2R-format ``annotations`` give.

    Builds the dataset with :func:`pp_r2r.builder.build_dataset` into a temporary folder
    (removed afterwards) and returns :func:`pp_r2r.stats.dataset_stats` of it, measured with
    ``connectivity``; ``source.kind`` is then ``"r2r"``. ``radius``, ``deletions``,
    ``consecutive`` and ``gt_policy`` are the build's (default ``mean``, the paper's one
    deletion, ``rejoin``).
    """
    from pp_r2r.builder import build_dataset
    from pp_r2r.stats import dataset_stats

    with tempfile.TemporaryDirectory(prefix="pp-r2r-stats-") as tmp:
        result = build_dataset(connectivity, annotations, tmp, radius=radius,
                               deletions=deletions, consecutive=consecutive,
                               gt_policy=gt_policy, progress=progress)
        return dataset_stats(result.directory, connectivity=connectivity, source="r2r")


def _is_annotation_file(arg: str) -> bool:
    """Whether ``arg`` is a file named as annotation files are (``.json``, ``.jsonl``, maybe
    ``.gz``; not a dataset's ``manifest.json``), so that giving one without --connectivity is
    said to be that, whatever build option comes with it.

    >>> _is_annotation_file(__file__), _is_annotation_file("/nonexistent/R2R_val_seen.json")
    (False, False)
    """
    path = Path(arg)
    return (path.is_file() and path.name != "manifest.json"
            and re.search(r"\.jsonl?(\.gz)?$", path.name) is not None)


def _stats_radius(ctx, param, value):
    return None if value is None else _radius(ctx, param, value)


@cli.command("stats")
@click.argument("inputs", nargs=-1, metavar="DATASET_DIR | ANNOTATION...")
@click.option(
    "--connectivity",
    type=click.Path(file_okay=False),
    help="Connectivity folder: needed for R2R files; with a DATASET_DIR it gives the R2R "
    "distance of paths that were not perturbed [default: the folder the dataset was built "
    "from, found by its SHA-256].",
)
@click.option(
    "--radius",
    default=None,
    callback=_stats_radius,
    help="For R2R files: none, mean, median or metres, as build [default: mean].",
)
@click.option("--deletions", "-k", type=click.IntRange(min=1), default=None,
              help="For R2R files: edges deleted per episode, as build [default: 1].")
@click.option("--consecutive", is_flag=True,
              help="For R2R files, with --deletions K >= 2: as build.")
@click.option("--gt-policy", type=click.Choice(POLICIES),
              default=None,
              help="For R2R files: the ground-truth policy, as build [default: rejoin].")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["markdown", "csv", "latex", "json"]),
    default="markdown",
    show_default=True,
    help="Markdown (GitHub), tidy CSV, LaTeX booktabs tabulars, or JSON (schemas/stats.schema.json).",
)
@click.option(
    "--table",
    type=click.Choice(["1", "2", "3", "detours", "scans", "all"]),
    default="all",
    show_default=True,
    help="The paper's Table 1, 2 or 3, the detour statistics, the per-scan counts, or all.",
)
@click.option(
    "--compare",
    type=click.Choice(["paper"]),
    default=None,
    help="Print the published value of Tables 1-3 beside each computed one, with the difference "
    "and how many cells agree (the published counts are those of a --radius none build).",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write to FILE (atomically) instead of stdout.",
)
@click.option(
    "--plot",
    type=click.Path(file_okay=False),
    default=None,
    help="Also write PNG histograms per split into DIR (dataset directory only; needs "
    "matplotlib: pip install -e '.[viz]').",
)
@force_option("the --out file and the --plot folder")
@click.option("-q", "--quiet", is_flag=True,
              help="Print only errors on stderr: no notes, no 'Wrote FILE', and for R2R files "
              "no progress bar while they are built (a dataset directory is read without one).")
@no_verify_option
def stats_command(inputs, connectivity, radius, deletions, consecutive, gt_policy, fmt, table,
                  compare, out, plot, force, quiet, no_verify):
    """Tables 1-3 of the paper, and more, for a dataset or for R2R files.

    Give a dataset directory (OUT/NAME/VERSION, as build writes it), or
    --connectivity and R2R-format files, which are built first (into a temporary
    folder, with --radius). Steps count viewpoints; every mean comes with its
    min / median / max.

    \b
    Example:
        pp-r2r stats out/pp_r2r_radius-none/1.0.0 --compare paper
        pp-r2r stats out/pp_r2r_radius-none/1.0.0 --table 2 --format latex --out table2.tex
        pp-r2r stats --connectivity ../shared/data/connectivity \\
            ../shared/data/R2R/R2R_val_seen.json \\
            --radius none --format json
    """
    from pp_r2r.io.annotations import parse_annotation_arg
    from pp_r2r.io.dataset import default_connectivity
    from pp_r2r.render import plot_stats, require_matplotlib
    from pp_r2r.stats import dataset_stats, input_kind, stats_report

    if connectivity is None and len(inputs) == 1 and _is_annotation_file(inputs[0]):
        raise click.UsageError(
            f"{inputs[0]}: an annotation file, not a dataset directory - annotation files are "
            "built first and need --connectivity DIR (the folder of {scan}_connectivity.json): "
            f"pp-r2r stats --connectivity DIR {inputs[0]}")
    try:
        kind = input_kind(inputs, connectivity, radius, deletions=deletions,
                          consecutive=consecutive or None, gt_policy=gt_policy)
        if kind != "dataset" and plot is not None:
            raise ValueError("--plot needs a dataset directory (build the R2R files first)")
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    refuse_existing(force, out, plot)
    try:
        if plot is not None:
            require_matplotlib()
        if kind == "dataset":
            data = dataset_stats(inputs[0], connectivity=connectivity
                                 or default_connectivity(inputs[0]),
                                 verify=not no_verify)
        else:
            data = r2r_stats(connectivity, [parse_annotation_arg(a) for a in inputs],
                             radius=radius or "mean", deletions=deletions or 1,
                             consecutive=consecutive, gt_policy=gt_policy or "rejoin",
                             progress=lambda it, label: progress(it, label, not quiet))
        report = stats_report(data, fmt=fmt, table=table, compare=compare, out=out)
        plots = None if plot is None else plot_stats(inputs[0], plot, stats=report.stats,
                                                     verify=not no_verify)
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    if not quiet:
        for note in report.notes:
            click.echo(f"Note: {note}", err=True)
    if out is None:
        click.echo(report.text, nl=False)
    elif not quiet:
        click.echo(f"Wrote {out}", err=True)
    if plots is not None and not quiet:
        click.echo(plots.summary(), err=True)
