"""Fetch the data: ``pp-r2r download``."""

from __future__ import annotations

import sys

import click

from pp_r2r.cli._common import cli
from pp_r2r.errors import PPR2RError


def _mirror(ctx, param, value):
    if value is None:
        return None
    from pp_r2r.download import parse_mirror

    try:
        mirror = parse_mirror(value)
    except ValueError as err:
        raise click.BadParameter(str(err)) from None
    if mirror.folder is not None and not mirror.folder.is_dir():
        raise click.BadParameter(f"{value!r}: there is no folder {mirror.folder}")
    return value


def _is_terminal() -> bool:
    return sys.stderr.isatty()


def _bar(enabled: bool):
    """A bar of the bytes on stderr when ``enabled`` and stderr is a terminal, else nothing."""
    from pp_r2r.download import Progress

    if not (enabled and _is_terminal()):
        return Progress()

    class Bar(Progress):
        def start(self, files, total_bytes):
            from tqdm import tqdm

            self.bar = tqdm(total=total_bytes, desc=f"downloading {files} files", unit="B",
                            unit_scale=True, unit_divisor=1024, file=sys.stderr, leave=False)

        def update(self, nbytes):
            if self.bar.n + nbytes > self.bar.total:  # a file of unknown size
                self.bar.total = self.bar.n + nbytes
            self.bar.update(nbytes)

        def finish(self):
            self.bar.close()

    return Bar()


@cli.command("download")
@click.argument(
    "datasets",
    nargs=-1,
    type=click.Choice(["connectivity", "r2r", "ndh"], case_sensitive=False),
    metavar="[connectivity] [r2r] [ndh]",
)
@click.option(
    "--to",
    "to",
    default="data",
    show_default=True,
    type=click.Path(file_okay=False),
    help="Target folder; gets connectivity/, R2R/ and NDH/.",
)
@click.option(
    "--mirror",
    metavar="URL",
    callback=_mirror,
    help="A copy in the same layout (URL/connectivity/..., URL/R2R/..., URL/NDH/...), used "
    "instead of the original addresses: an http:// or https:// base URL, or file:///PATH "
    "for a folder on this machine.",
)
@click.option(
    "--timeout",
    default=30.0,
    show_default=True,
    type=click.FloatRange(min=0, min_open=True),
    help="Seconds to wait for each answer before a try counts as failed (connecting: at "
    "most 10).",
)
# The defaults of --deadline and --min-rate, and the 30 s of its help, are those of
# pp_r2r.download.stream (DEADLINE, MIN_RATE, GRACE), written out so that the command line does
# not import the downloader (httpx) to show --help; a test holds them equal.
@click.option(
    "--deadline",
    default=900.0,
    show_default=True,
    type=click.FloatRange(min=0, min_open=True),
    help="Seconds to receive one file, all its tries together; a file not received by then "
    "fails (not retried).",
)
@click.option(
    "--min-rate",
    "min_rate",
    default=1024.0,
    show_default=True,
    type=click.FloatRange(min=0),
    help="Bytes per second, on average, below which a file is given up on once 30 seconds "
    "have passed (0: no minimum).",
)
@click.option(
    "--retries",
    default=3,
    show_default=True,
    type=click.IntRange(min=0),
    help="Further tries per file after a timeout, a dropped connection or a 5xx answer.",
)
@click.option(
    "--unverified",
    is_flag=True,
    help="Also fetch the files whose SHA-256 is not known (NDH train and test), reported as "
    "unverified with the SHA-256 received.",
)
@click.option(
    "-q", "--quiet", is_flag=True,
    help="No progress bar and no summary (the notes on unverified files remain).",
)
def download_command(datasets, to, mirror, timeout, deadline, min_rate, retries, unverified,
                     quiet):
    """Fetch the connectivity graphs, R2R and NDH splits, verified by SHA-256.

    Fetches the 90 Matterport3D connectivity files (and scans.txt) from the
    simulator repository at a pinned commit and the four R2R splits from the
    addresses the R2R authors publish (both by default), and with `ndh` CVDN's
    NDH splits, into TO/connectivity, TO/R2R and TO/NDH: the layout that build
    reads. Every file must have the size and SHA-256 shipped with pp-r2r and is
    kept only if it does; files already present and verified are skipped, so
    running again resumes. NDH train and test have no known SHA-256: they are
    fetched only with --unverified. A host that cannot be reached is not asked
    again: without a network, the command stops in seconds and says what to
    do: pass --mirror (a copy on a server or on disk), or place the files by
    hand where the message says and run again.

    \b
    Example:
        pp-r2r download --to data
        pp-r2r download r2r --mirror https://lab.example.org/vln-data
        pp-r2r download --mirror file:///srv/vln-data --to data
        pp-r2r download ndh --unverified --to data
        pp-r2r build --connectivity data/connectivity data/R2R/R2R_*.json
    """
    from pp_r2r.download import Pace, download_data
    from pp_r2r.errors import DownloadError

    try:
        report = download_data(
            to,
            list(dict.fromkeys(d.lower() for d in datasets)) or ["connectivity", "r2r"],
            mirror=mirror,
            timeout=timeout,
            retries=retries,
            unverified=unverified,
            progress=_bar(not quiet),
            pace=Pace(deadline=deadline, min_rate=min_rate),
        )
    except DownloadError as err:
        if err.report is not None:
            _tell(err.report, quiet)
        raise click.ClickException(str(err)) from err
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    _tell(report, quiet)
    click.echo(str(report.directory))


def _tell(report, quiet: bool) -> None:
    """The summary (unless ``quiet``) and the notes on unverified files (always) on stderr."""
    if not quiet:
        click.echo(report.summary(), err=True)
    for line in report.notes():
        click.echo(line, err=True)
