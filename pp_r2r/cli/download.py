"""Fetch the data: ``pp-r2r download``."""

from __future__ import annotations

import click

from pp_r2r.cli._common import cli, progress
from pp_r2r.errors import PPR2RError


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
