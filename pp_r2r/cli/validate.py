"""Check a dataset directory: ``pp-r2r validate``."""

from __future__ import annotations

import click

from pp_r2r.cli._common import cli, workers_option
from pp_r2r.errors import PPR2RError


@cli.command()
@click.argument("dataset_dir", type=click.Path(file_okay=False))
@click.option(
    "--connectivity",
    type=click.Path(file_okay=False),
    help="Folder of {scan}_connectivity.json: also check paths, detours and distances on the "
    "navigation graphs.",
)
@click.option(
    "--annotations",
    type=click.Path(file_okay=False),
    help="Folder holding the input annotation files the manifest names: also check the "
    "dataset against them.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["text", "json"]),
    default="text",
    show_default=True,
    help="Report for a person (problems grouped by rule) or for a program (JSON, every "
    "problem).",
)
@click.option(
    "--limit",
    type=click.IntRange(min=0),
    default=None,
    metavar="N",
    help="Show at most N problems of each rule in the text report (the counts stay complete; "
    "--format json lists every problem).",
)
@workers_option(
    "Processes that check the records and the episodes (each process those of its own scans), "
    "or auto: one per core, at most 8, with the graph checks and split files of 4 MiB or more "
    "together, else 1. The report is the same for every value.")
def validate(dataset_dir, connectivity, annotations, fmt, limit, workers):
    """Check a built dataset: schemas, checksums, counts and every path invariant.

    DATASET_DIR is OUT/NAME/VERSION, the folder with manifest.json. Every
    problem is reported on stdout, grouped by rule (with its count and what the
    rule means), one line each (file, entry, path_id, detail); the exit status
    is 0 when there is none, 1 otherwise. The graph checks (walks, distances,
    shortest detours, nearest rejoin nodes, Algorithm 1's verdicts) need
    the connectivity graphs: --connectivity, or [default] the folder the build
    read, $PP_R2R_CONNECTIVITY or the demo's, found by SHA-256 (without them
    the graph checks are left out).

    \b
    Example:
        pp-r2r validate out/pp_r2r_radius-none/1.0.0 \\
            --annotations ../shared/data/R2R
        pp-r2r validate out/pp_r2r_radius-none/1.0.0 --limit 5
        pp-r2r validate out/pp_r2r_radius-mean/1.0.0 --format json > report.json
    """
    from pp_r2r.io.dataset import default_connectivity
    from pp_r2r.validate import format_json, format_text, validate_dataset

    if connectivity is None:
        connectivity = default_connectivity(dataset_dir)
    try:
        report = validate_dataset(dataset_dir, connectivity=connectivity, annotations=annotations,
                                  workers=workers)
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    click.echo(format_json(report) if fmt == "json" else format_text(report, limit), nl=False)
    try:
        report.raise_if_invalid()
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
