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
    "--gt-policy",
    type=click.Choice(["rejoin", "local-detour", "replan"]),  # pp_r2r.perturb.POLICIES
    default="rejoin",
    show_default=True,
    help="Ground truth after the cut: rejoin the original path at its nearest node (Eq. 2-3), "
    "at v_{t+1} (local-detour), or at the goal (replan).",
)
@click.option(
    "--deletions",
    "-k",
    default=1,
    show_default=True,
    type=click.IntRange(min=1),
    help="Edges deleted per episode (K): 1 is the paper's PP-R2R; K >= 2 makes one episode per "
    "set of K deletable steps whose joint removal keeps the goal reachable from each cut.",
)
@click.option(
    "--consecutive",
    is_flag=True,
    help="With --deletions K >= 2: only runs of K consecutive steps (as R2R-UNO).",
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
def build(annotations, connectivity, radius, gt_policy, deletions, consecutive, out, name,
          version, id_field, workers, force, quiet):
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
        pp-r2r build --connectivity data/connectivity data/R2R/R2R_val_seen.json \\
            --deletions 2 --gt-policy replan --name pp_r2r_k2 --out out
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
            gt_policy=gt_policy,
            deletions=deletions,
            consecutive=consecutive,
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
            sets = ", ".join(f"{k} {v}" for k, v in sorted(s.sets_rejected.items()))
            click.echo(
                f"{s.source.split}: {s.num_perturbable_paths} of {s.num_input_paths} paths "
                f"perturbable, {s.num_examples} episodes"
                + (f" (skipped: {skipped})" if skipped else "")
                + (f" (candidate sets rejected: {sets})" if sets else ""),
                err=True,
            )
    click.echo(str(result.directory))


# --- stats command (issue 3) ---


def _stats_radius(ctx, param, value):
    return None if value is None else _radius(ctx, param, value)


@cli.command("stats")
@click.argument("inputs", nargs=-1, metavar="DATASET_DIR | ANNOTATION...")
@click.option(
    "--connectivity",
    type=click.Path(file_okay=False),
    help="Connectivity folder: needed for R2R files; with a DATASET_DIR it gives the R2R "
    "distance of paths that were not perturbed.",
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
@click.option("--gt-policy", type=click.Choice(["rejoin", "local-detour", "replan"]),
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
    help="Print the published value of Tables 1-3 beside each computed one, with the difference.",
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
    "pp-r2r[viz]).",
)
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no notes on stderr.")
def stats_command(inputs, connectivity, radius, deletions, consecutive, gt_policy, fmt, table,
                  compare, out, plot, quiet):
    """Tables 1-3 of the paper, and more, for a dataset or for R2R files.

    Give a dataset directory (OUT/NAME/VERSION, as build writes it), or
    --connectivity and R2R-format files, which are built first (into a temporary
    folder, with --radius). Steps count viewpoints; every mean comes with its
    min / median / max.

    \b
    Example:
        pp-r2r stats out/pp_r2r/1.0.0 --compare paper
        pp-r2r stats out/pp_r2r/1.0.0 --table 2 --format latex --out table2.tex
        pp-r2r stats --connectivity data/connectivity data/R2R/R2R_val_seen.json \\
            --radius none --format json
    """
    from pp_r2r.render import plot_stats, require_matplotlib
    from pp_r2r.stats import input_kind, stats_report

    try:
        kind = input_kind(inputs, connectivity, radius, deletions=deletions,
                          consecutive=consecutive or None, gt_policy=gt_policy)
        if kind != "dataset" and plot is not None:
            raise ValueError("--plot needs a dataset directory (build the R2R files first)")
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    try:
        if plot is not None:
            require_matplotlib()
        report = stats_report(
            inputs,
            connectivity=connectivity,
            radius=radius,
            deletions=deletions,
            consecutive=consecutive or None,
            gt_policy=gt_policy,
            fmt=fmt,
            table=table,
            compare=compare,
            out=out,
            progress=lambda it, label: progress(it, label, not quiet),
        )
        plots = None if plot is None else plot_stats(inputs[0], plot, stats=report.stats)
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

# --- validate command (issue 4) ---


@cli.command()
@click.argument("dataset_dir", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--connectivity",
    type=click.Path(exists=True, file_okay=False),
    help="Folder of {scan}_connectivity.json: also check paths, detours and distances on the "
    "navigation graphs.",
)
@click.option(
    "--annotations",
    type=click.Path(exists=True, file_okay=False),
    help="Folder holding the input annotation files the manifest names: also check the "
    "dataset against them.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["text", "json"]),
    default="text",
    show_default=True,
    help="Report for a person (one line per problem) or for a program (JSON).",
)
def validate(dataset_dir, connectivity, annotations, fmt):
    """Check a built dataset: schemas, checksums, counts and every path invariant.

    DATASET_DIR is OUT/NAME/VERSION, the folder with manifest.json. Every
    problem is reported (file, entry, path_id, rule, detail) on stdout; the
    exit status is 0 when there is none, 1 otherwise. The graph checks (walks,
    distances, shortest detours, nearest rejoin nodes, Algorithm 1's verdicts)
    need --connectivity (found by checksum for the bundled demo sample).

    \b
    Example:
        pp-r2r validate out/pp_r2r/1.0.0 --connectivity data/connectivity
        pp-r2r validate out/pp_r2r/1.0.0 --format json > report.json
    """
    from pp_r2r.evaluate import default_connectivity
    from pp_r2r.validate import format_json, format_text, validate_dataset

    if connectivity is None:
        connectivity = default_connectivity(dataset_dir)
    try:
        report = validate_dataset(dataset_dir, connectivity=connectivity, annotations=annotations)
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    click.echo(format_json(report) if fmt == "json" else format_text(report), nl=False)
    try:
        report.raise_if_invalid()
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err

# --- eval command (issue 5) ---


@cli.command("eval")
@click.option(
    "--dataset",
    required=True,
    type=click.Path(),
    help="A dataset directory (with --split) or a split file (R2R or PP-R2R).",
)
@click.option(
    "--split", default=None, help="Split name in the dataset's manifest, e.g. val_unseen."
)
@click.option(
    "--results",
    type=click.Path(dir_okay=False),
    help="Predictions in the R2R submission format (instr_id, trajectory).",
)
@click.option("--oracle", is_flag=True, help="Score the oracle baseline (walk the reference path).")
@click.option("--stop", is_flag=True, help="Score the stop baseline (stay at the start).")
@click.option(
    "--connectivity",
    type=click.Path(file_okay=False),
    help="Folder of {scan}_connectivity.json [default: located by the manifest (demo only)].",
)
@click.option(
    "--graph",
    type=click.Choice(["episode", "full"]),
    default="episode",
    show_default=True,
    help="Score per-based episodes on their perturbed graph, or on the full scan graph.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "json"]),
    default="table",
    show_default=True,
    help="Summary on stdout as a Markdown table or as JSON.",
)
@click.option(
    "--per-episode",
    "per_episode",
    type=click.Path(dir_okay=False),
    help="Write one record per instruction to this file (JSON; JSON Lines for .jsonl).",
)
@click.option("--strict", is_flag=True, help="Exit with status 1 if there are invalid moves.")
@click.option("-q", "--quiet", is_flag=True, help="No summary on stderr.")
def eval_command(
    dataset, split, results, oracle, stop, connectivity, graph, fmt, per_episode, strict, quiet
):
    """Score predicted trajectories on an R2R or PP-R2R split.

    Reports TL, NE, SR, OSR, SPL, SPL_gt, nDTW, SDTW and CLS. Entries with a
    perturbation are per-based episodes: scored on the scan's graph without
    the deleted edges (or on the full graph with --graph full); plain R2R
    entries are per-free. A step to a viewpoint that is not a navigable
    neighbour (a move along a deleted edge included) is an invalid move.

    \b
    Example:
        pp-r2r eval --dataset out/pp_r2r/1.0.0 --split val_unseen \\
            --results preds.json --connectivity data/connectivity
        pp-r2r eval --dataset out/pp_r2r/1.0.0 --split val_unseen --oracle \\
            --connectivity data/connectivity --format json
    """
    from pathlib import Path

    from pp_r2r.evaluate import default_connectivity, evaluate, render_table
    from pp_r2r.jsonio import dumps_meta

    chosen = [name for name, on in (("--results", results is not None), ("--oracle", oracle),
                                    ("--stop", stop)) if on]
    if len(chosen) != 1:
        raise click.UsageError(
            "Give exactly one of --results, --oracle and --stop"
            + (f" (got {', '.join(chosen)})." if chosen else ".")
        )
    if Path(dataset).is_dir() and split is None:
        raise click.UsageError("Missing option '--split' (needed with a dataset directory).")
    if connectivity is None:
        connectivity = default_connectivity(dataset)
        if connectivity is None:
            raise click.UsageError(
                "Missing option '--connectivity' (the dataset's manifest does not locate its "
                "connectivity graphs)."
            )
    try:
        result = evaluate(
            dataset,
            split,
            results,
            connectivity=connectivity,
            graph=graph,
            baseline="oracle" if oracle else "stop" if stop else None,
            per_episode=per_episode,
        )
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    s = result.summary
    if fmt == "json":
        click.echo(dumps_meta(s).decode(), nl=False)
    else:
        click.echo(render_table(s))
    inv = s["invalid_moves"]
    if not quiet:
        m = s["metrics"]
        click.echo(
            f"{s['split']} ({s['setting']}, {s['graph']} graph): {s['num_episodes']} episodes "
            f"scored, SR {m['SR']:.2f}, SPL {m['SPL']:.2f}; {inv['total']} invalid moves in "
            f"{inv['episodes']} episodes",
            err=True,
        )
        if result.per_episode is not None:
            click.echo(f"Per-episode records: {result.per_episode}", err=True)
    if strict and inv["total"]:
        raise click.ClickException(
            f"{inv['total']} invalid moves in {inv['episodes']} episodes "
            f"({inv['deleted_edge']} along deleted edges) - --strict allows none"
        )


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


def _size(ctx, param, value):
    from pp_r2r.render import parse_size

    if value is None:
        return None
    try:
        return parse_size(value)
    except ValueError as err:
        raise click.BadParameter(str(err)) from None


def _figure_file(ctx, param, value):
    from pp_r2r.render import figure_format

    if value is not None:
        try:
            figure_format(value)
        except ValueError as err:
            raise click.BadParameter(str(err)) from None
    return value


@cli.command("render")
@click.argument("dataset", type=click.Path(exists=True), metavar="DATASET_DIR | SPLIT_FILE")
@click.option(
    "--id",
    "episode_id",
    required=True,
    help="An episode's path_id, or an original path_id: then one panel per perturbation.",
)
@click.option(
    "-o",
    "--out",
    type=click.Path(dir_okay=False),
    callback=_figure_file,
    help="Figure file, .png or .svg [default: ID.png].",
)
@click.option(
    "--connectivity",
    type=click.Path(file_okay=False),
    help="Folder of {scan}_connectivity.json [default: located by the manifest (demo only)].",
)
@click.option("--split", default=None, help="Search only this split (name or file name).")
@click.option(
    "--size",
    callback=_size,
    metavar="WxH",
    help="Figure size in pixels [default: 900 wide per panel, as high as the view asks].",
)
@click.option("-q", "--quiet", is_flag=True, help="No note on stderr.")
def render_command(dataset, episode_id, out, connectivity, split, size, quiet):
    """Draw an episode from above: its graph, paths, deleted edges and detours.

    DATASET_DIR is a dataset directory (every split is searched) or one split
    file, PP-R2R or plain R2R. The view is top-down (x-y, metres): the
    navigation graph faint, other floors faded, the original path, the deleted
    edge, the detour, the rejoin node, start and goal, a legend and a scale
    bar. Needs matplotlib: pip install 'pp-r2r[viz]'.

    \b
    Example:
        pp-r2r render out/pp_r2r/1.0.0 --id 1000005593002 -o episode.svg \\
            --connectivity data/connectivity
        pp-r2r render out/pp_r2r/1.0.0 --id 5593 --size 1800x760 \\
            --connectivity data/connectivity
    """
    from pp_r2r.evaluate import default_connectivity
    from pp_r2r.render import render_episodes

    if connectivity is None:
        connectivity = default_connectivity(dataset)
        if connectivity is None:
            raise click.UsageError(
                "Missing option '--connectivity' (the dataset's manifest does not locate its "
                "connectivity graphs)."
            )
    try:
        result = render_episodes(
            dataset, episode_id, out, connectivity=connectivity, split=split, size=size
        )
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    if not quiet:
        what = "episode" if result.by == "id" else f"{len(result.ids)} episodes of path"
        click.echo(
            f"{result.id_field} {episode_id}: {what} in split {result.split} "
            f"({result.file.name}), scan {result.scan}",
            err=True,
        )
    click.echo(str(result.path))


# --- train commands (issue 8) ---


@cli.command("train")
@click.option(
    "--variant",
    type=click.Choice(["baseline", "non-progressive", "progressive", "proper"]),
    default="proper",
    show_default=True,
    help="baseline: IL+RL on R2R; non-progressive: plus every PP-R2R train episode; "
    "progressive: plus the growing pool of Algorithm 2; proper: plus L_f and L_p.",
)
@click.option("--iters", default=40, show_default=True, type=click.IntRange(min=0),
              help="Training iterations (one minibatch update each).")
@click.option("--out", "out", required=True, type=click.Path(file_okay=False),
              help="Run directory: config, vocabulary, log, checkpoints, evaluation.")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@click.option("--features", type=click.Path(exists=True, dir_okay=False),
              help="Image features in EnvDrop's TSV format [default: geometric features only].")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--data", type=click.Path(file_okay=False),
              help="PP-R2R dataset directory (OUT/NAME/VERSION) [default: the demo sample].")
@click.option("--r2r", type=click.Path(file_okay=False),
              help="Folder of the R2R files the dataset was built from (with --data).")
@click.option("--connectivity", type=click.Path(file_okay=False),
              help="Folder of {scan}_connectivity.json (with --data).")
@click.option("--threads", default=1, show_default=True, type=click.IntRange(min=1),
              help="CPU threads for torch.")
@click.option("--batch-size", default=16, show_default=True, type=click.IntRange(min=1),
              help="R2R instructions per iteration.")
@click.option("--pool-batch-size", default=8, show_default=True, type=click.IntRange(min=0),
              help="Perturbed items per iteration (not baseline).")
@click.option("--max-steps", default=20, show_default=True, type=click.IntRange(min=1),
              help="Decisions per sampled or evaluated episode.")
@click.option("--hidden", default=128, show_default=True, type=click.IntRange(min=2),
              help="Hidden size of the agent (even).")
@click.option("--lr", default=1e-3, show_default=True, type=click.FloatRange(min=0, min_open=True),
              help="Adam learning rate.")
@click.option("--tau", default=0.1, show_default=True,
              type=click.FloatRange(min=0, min_open=True), help="Temperature of L_f and L_p.")
@click.option("--perturb-prob", default=0.5, show_default=True,
              type=click.FloatRange(0, 1),
              help="Chance that an R2R item is planned a perturbation (progressive, proper).")
@click.option("--max-intra", default=4, show_default=True, type=click.IntRange(min=0),
              help="Intra-negatives per anchor (proper).")
@click.option("--min-count", default=5, show_default=True, type=click.IntRange(min=1),
              help="Vocabulary: keep words seen this often in the training instructions.")
@click.option("--save-every", default=0, show_default=True, type=click.IntRange(min=0),
              help="Also keep a checkpoint every N iterations (0: only the last).")
@click.option("--eval-limit", default=None, type=click.IntRange(min=1),
              help="Evaluate only the first N entries of each split [default: all].")
@click.option("--gt-policy", type=click.Choice(["rejoin", "local-detour", "replan"]),
              default=None,
              help="Ground-truth policy of the Algorithm 2 pool (progressive, proper) "
              "[default: the dataset's, from its manifest; rejoin for the demo sample].")
@click.option("--force", is_flag=True, help="Replace the run in --out if there is one.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary.")
def train_command(variant, iters, out, device, features, seed, data, r2r, connectivity,
                  threads, batch_size, pool_batch_size, max_steps, hidden, lr, tau,
                  perturb_prob, max_intra, min_count, save_every, eval_limit, gt_policy, force,
                  quiet):
    """Train a small navigation agent with PROPER (or an ablation), then evaluate it.

    Needs the train extra (pip install 'pp-r2r[train]'). Without --data the
    bundled demo sample is used (its PP-R2R is built into OUT/data). The run
    directory gets config.json, vocab.json, log.jsonl (one line per iteration),
    checkpoints/, eval/ and, last, results.json: the evaluator's summaries on
    val_seen and val_unseen, per-free (R2R) and per-based (PP-R2R). The run
    directory is printed on stdout.

    \b
    Example:
        pp-r2r train --variant proper --iters 40 --out runs/demo-proper
        pp-r2r train --variant baseline --iters 1000 --out runs/baseline \\
            --data out/pp_r2r/1.0.0 --r2r data/R2R --connectivity data/connectivity
        pp-r2r train-report runs/baseline runs/proper
    """
    from pp_r2r.train.loop import TrainConfig, train
    from pp_r2r.train.report import render_report

    try:
        config = TrainConfig(
            variant=variant, iters=iters, seed=seed, device=device, threads=threads, data=data,
            r2r=r2r, connectivity=connectivity, features=features, batch_size=batch_size,
            pool_batch_size=pool_batch_size, max_steps=max_steps, hidden=hidden, lr=lr,
            tau=tau, perturb_prob=perturb_prob, max_intra=max_intra, min_count=min_count,
            save_every=save_every, eval_limit=eval_limit, gt_policy=gt_policy,
        )
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    try:
        result = train(config, out, force=force,
                       progress=lambda it, label: progress(it, label, not quiet))
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    if not quiet:
        t = result.results["train"]
        click.echo(
            f"{variant}: {iters} iterations in {t['seconds']:.0f} s, loss "
            f"{_num(t['first_loss'])} -> {_num(t['last_loss'])}, pool {t['pool']}",
            err=True,
        )
        click.echo(render_report([result.run_dir], table="4"), err=True, nl=False)
    click.echo(str(result.run_dir))


def _num(x) -> str:
    return "-" if x is None else f"{x:.3f}"


@cli.command("train-report")
@click.argument("run_dirs", nargs=-1, required=True, type=click.Path(file_okay=False),
                metavar="RUN_DIR...")
@click.option("--table", type=click.Choice(["4", "8", "all"]), default="all", show_default=True,
              help="The paper's Table 4 (per-free against per-based), Table 8 (variants), or both.")
@click.option("--format", "fmt", type=click.Choice(["markdown", "json"]), default="markdown",
              show_default=True, help="Markdown tables, or their rows as JSON.")
def train_report(run_dirs, table, fmt):
    """Tables shaped like the paper's Table 4 and Table 8 from finished runs.

    Each RUN_DIR is the --out of a finished pp-r2r train (it has results.json).
    Table 4 gives NE, SR and SPL on val_seen and val_unseen, per-free (R2R) and
    per-based (PP-R2R), and the success each run loses under perturbation;
    Table 8 what each variant trains with and its per-based val_unseen numbers.

    \b
    Example:
        pp-r2r train-report runs/baseline runs/proper
        pp-r2r train-report runs/* --table 8 --format json
    """
    from pp_r2r.train.report import render_report

    try:
        text = render_report(run_dirs, table=table, fmt=fmt)
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    click.echo(text, nl=False)


def main() -> None:  # pragma: no cover
    cli(prog_name="pp-r2r")
