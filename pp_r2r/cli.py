"""The ``pp-r2r`` command line: parse options, call one library function, report."""

from __future__ import annotations

import sys
from typing import Iterable, TypeVar

import click

from pp_r2r._version import __version__
from pp_r2r.errors import PPR2RError

T = TypeVar("T")


def progress(iterable: Iterable[T], label: str, enabled: bool) -> Iterable[T]:
    """A tqdm bar on stderr when ``enabled`` and stderr is a terminal, else the iterable."""
    if not (enabled and sys.stderr.isatty()):
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, desc=label, file=sys.stderr, leave=False)


def _radius(ctx, param, value):
    from pp_r2r.build import parse_radius

    try:
        return parse_radius(value)
    except ValueError as err:
        raise click.BadParameter(str(err)) from None


def _semver(ctx, param, value):
    import re

    if not re.fullmatch(r"\d+\.\d+\.\d+", value):
        raise click.BadParameter(f"{value!r} is not MAJOR.MINOR.PATCH, e.g. 1.0.0")
    return value


@click.group()
@click.version_option(__version__, prog_name="pp-r2r")
def cli():
    """Build, check and use PP-R2R, the path-perturbed Room-to-Room benchmark (PROPER)."""


@cli.command()
@click.argument("annotations", nargs=-1, metavar="[ANNOTATION]...")
@click.option(
    "--connectivity",
    "connectivity",
    type=click.Path(file_okay=False),
    help="Folder of Matterport3D {scan}_connectivity.json files.",
)
@click.option(
    "--radius",
    default="mean",
    show_default=True,
    callback=_radius,
    help="Neighbour-distance rule: none, mean, median (of the scan's edge lengths) or metres.",
)
@click.option(
    "--out",
    default="out",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Parent folder; the dataset goes to OUT/NAME/VERSION.",
)
@click.option("--name", default=None, help="Dataset name [default: pp_r2r, or pp_r2r_demo].")
@click.option(
    "--version",
    "version",
    default="1.0.0",
    show_default=True,
    callback=_semver,
    help="Semantic version of the dataset.",
)
@click.option(
    "--id-field",
    default="path_id",
    show_default=True,
    help="Entry field that identifies an entry; rewritten per episode (integer or string ids).",
)
@click.option(
    "--workers",
    default=1,
    show_default=True,
    type=click.IntRange(min=1),
    help="Processes that perturb entries; the output is the same for every value.",
)
@click.option("--force", is_flag=True, help="Replace OUT/NAME/VERSION if it exists.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary.")
def build(annotations, connectivity, radius, out, name, version, id_field, workers, force, quiet):
    """Build a PP-R2R dataset from connectivity graphs and R2R-format splits.

    Each ANNOTATION is an R2R-family file (a JSON array or JSON Lines, maybe
    gzipped), its split named after the file (R2R_val_seen.json is val_seen) or
    given as NAME=PATH. The output split files keep the input file names and
    containers. With no inputs at all, the bundled demo sample is built.

    \b
    Example:
        pp-r2r build --connectivity data/connectivity \\
            data/R2R/R2R_train.json data/R2R/R2R_val_seen.json \\
            data/R2R/R2R_val_unseen.json --radius none --out out
    """
    from pp_r2r.build import build_dataset
    from pp_r2r.demo import demo_inputs
    from pp_r2r.episodes import parse_annotation_arg

    if not annotations and connectivity is None:
        connectivity, sources = demo_inputs()
        name = name or "pp_r2r_demo"
        if not quiet:
            click.echo("No inputs given: building the bundled demo sample.", err=True)
    elif connectivity is None:
        raise click.UsageError("Missing option '--connectivity' (needed with ANNOTATION files).")
    elif not annotations:
        raise click.UsageError("Missing argument 'ANNOTATION...' (needed with --connectivity).")
    else:
        sources = [parse_annotation_arg(a) for a in annotations]
    try:
        result = build_dataset(
            connectivity,
            sources,
            out,
            radius=radius,
            name=name or "pp_r2r",
            version=version,
            id_field=id_field,
            workers=workers,
            force=force,
            progress=lambda it, label: progress(it, label, not quiet),
        )
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    if not quiet:
        for scan, n in result.asymmetric_pairs.items():
            click.echo(
                f"Warning: scan {scan}: {n} viewpoint pairs unobstructed in one direction only "
                "(made symmetric, as load_nav_graphs does)",
                err=True,
            )
        for s in result.splits:
            skipped = ", ".join(f"{k} {v}" for k, v in sorted(s.paths_skipped.items()))
            click.echo(
                f"{s.source.split}: {s.num_perturbable_paths} of {s.num_input_paths} paths "
                f"perturbable, {s.num_examples} episodes"
                + (f" (skipped: {skipped})" if skipped else ""),
                err=True,
            )
    click.echo(str(result.directory))


# --- stats command (issue 3) ---

# --- validate command (issue 4) ---

# --- eval command (issue 5) ---

# --- download command (issue 6) ---


def _mirror(ctx, param, value):
    import re

    if value is not None and not re.match(r"https?://[^/\s]+", value):
        raise click.BadParameter(f"{value!r} is not an http:// or https:// URL")
    return value


@cli.command("download")
@click.argument(
    "datasets",
    nargs=-1,
    type=click.Choice(["connectivity", "r2r"], case_sensitive=False),
    metavar="[connectivity] [r2r]",
)
@click.option(
    "--to",
    "to",
    default="data",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Target folder; gets connectivity/ and R2R/.",
)
@click.option(
    "--mirror",
    metavar="URL",
    callback=_mirror,
    help="Base URL serving connectivity/... and R2R/... in the same layout, "
    "used instead of the original addresses.",
)
@click.option(
    "--timeout",
    default=30.0,
    show_default=True,
    type=click.FloatRange(min=0, min_open=True),
    help="Seconds to wait for the server before a try counts as failed.",
)
@click.option(
    "--retries",
    default=3,
    show_default=True,
    type=click.IntRange(min=0),
    help="Further tries per file after a timeout, a dropped connection or a 5xx answer.",
)
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary.")
def download_command(datasets, to, mirror, timeout, retries, quiet):
    """Fetch the connectivity graphs and R2R splits, verified by SHA-256.

    Fetches the 90 Matterport3D connectivity files (and scans.txt) from the
    simulator repository at a pinned commit, and the four R2R splits from the
    addresses the R2R authors publish, into TO/connectivity and TO/R2R: the
    layout that build reads. Every file is checked against the SHA-256 list
    shipped with pp-r2r and kept only if it matches; files already present and
    verified are skipped, so running again resumes. With no argument, both sets
    are fetched. If an address has moved, pass --mirror, or place the file by
    hand where the error message says and run again.

    \b
    Example:
        pp-r2r download --to data
        pp-r2r download r2r --mirror https://example.org/vln-data
        pp-r2r build --connectivity data/connectivity data/R2R/R2R_*.json
    """
    from pp_r2r.download import download_data
    from pp_r2r.errors import DownloadError

    try:
        report = download_data(
            to,
            list(dict.fromkeys(d.lower() for d in datasets)) or ["connectivity", "r2r"],
            mirror=mirror,
            timeout=timeout,
            retries=retries,
            progress=lambda it, label: progress(it, label, not quiet),
        )
    except DownloadError as err:
        if not quiet and err.report is not None:
            click.echo(err.report.summary(), err=True)
        raise click.ClickException(str(err)) from err
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    if not quiet:
        click.echo(report.summary(), err=True)
    click.echo(str(report.directory))

# --- render command (issue 9) ---


def main() -> None:  # pragma: no cover
    cli(prog_name="pp-r2r")
