"""Write a dataset in other codebases' files, or as a hub release: ``pp-r2r export``."""

from __future__ import annotations

import click

from pp_r2r.cli._common import cli, no_verify_option
from pp_r2r.errors import PPR2RError


@cli.command("export")
@click.argument("dataset", type=click.Path(file_okay=False))
@click.option("--to", "to", required=True, type=click.Choice(["r2r-uno", "r2r-enc", "parquet"]),
              help="r2r-uno: R2R-UNO's block_{K}_edge_list.json; r2r-enc: the "
                   "R2R_{split}_enc.json of HAMT and DUET (needs --enc); parquet: one Parquet "
                   "file per split and a Hugging Face dataset card (needs pyarrow).")
@click.option("--out", required=True, type=click.Path(),
              help="Folder to write the files to (parquet: the release folder itself).")
@click.option("--split", "splits", multiple=True,
              help="Only this split (repeatable) [default: every split of the dataset].")
@click.option("--enc", multiple=True, type=click.Path(dir_okay=False),
              help="The codebase's R2R_{split}_enc.json (repeatable, one per split written): "
                   "the instr_encodings of each entry's original (r2r-enc).")
@click.option("--force", is_flag=True, help="Replace files (parquet: the folder) that exist.")
@click.option("-q", "--quiet", is_flag=True, help="No summary on stderr.")
@no_verify_option
def export_command(dataset, to, out, splits, enc, force, quiet, no_verify):
    """Write a PP-R2R dataset in the files another codebase reads, or as a
    release for a dataset hub.

    r2r-uno writes R2R-UNO's block_{K}_edge_list.json ({scan: {R2R path_id:
    [[deleted edges, path, original path, path], ...]}}), every split in one
    file, so that its DUET fork runs PP-R2R unchanged. r2r-enc writes each
    split's R2R_{split}_enc.json for HAMT and DUET: the PP-R2R entries with
    the instr_encodings of their original R2R entry, read from the
    codebase's own _enc file; every split written needs one (choose them
    with --split). See docs/agents/README.md.

    parquet writes OUT/data/{split}.parquet (every field of the entries as
    typed columns) and OUT/README.md, a dataset card in the Hugging Face
    format that says how the dataset was built, with the SHA-256 of every
    file: datasets.load_dataset(OUT) reads it. See docs/export.md.

    \b
    Example:
        pp-r2r export out/pp_r2r_radius-none/1.0.0 --to r2r-uno --out uno/
        pp-r2r export out/pp_r2r_radius-none/1.0.0 --to r2r-enc --out hamt/ \\
            --split val_unseen --enc datasets/R2R/annotations/R2R_val_unseen_enc.json
        pp-r2r export out/pp_r2r_radius-none/1.0.0 --to parquet --out pp_r2r_hub/
    """
    from pp_r2r.export import export

    if enc and to != "r2r-enc":
        raise click.UsageError("--enc goes with --to r2r-enc.")
    if to == "r2r-enc" and not enc:
        raise click.UsageError("Missing option '--enc' (needed with --to r2r-enc).")
    try:
        result = export(dataset, to, out, splits=splits, enc=enc, force=force,
                        verify=not no_verify)
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    if not quiet:
        for path in result.files:
            n = result.counts.get(path.name)
            click.echo(f"wrote {path}" + ("" if n is None else f" ({n} entries)"), err=True)
