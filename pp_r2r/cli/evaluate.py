"""Score predictions: ``pp-r2r eval``."""

from __future__ import annotations

import click

from pp_r2r.cli._common import cli, force_option, no_verify_option, progress, refuse_existing
from pp_r2r.core.scoring import INVALID_MOVES
from pp_r2r.errors import PPR2RError

_AFTER_A_DELETED_EDGE = {
    "refuse": "The environment refused each such move: the trajectory is scored as if the "
              "agent had stopped where the move began (--invalid-moves refuse).",
    "fail": "Each of them scores zero (--invalid-moves fail).",
    "count": "Their moves along deleted edges were only counted and charged the detour, so "
             "these scores reward walking through a deleted edge (--invalid-moves count).",
    "full": "They were scored on the scan's whole graph (--graph full), where the deleted "
            "edges are walkable.",
}


def deleted_edge_warning(summary: dict) -> str | None:
    """The warning for trajectories that move along a deleted edge, or ``None``."""
    n = summary["deleted_edge_trajectories"]
    if not n:
        return None
    how = "full" if summary["graph"] == "full" else summary["invalid_moves"]["policy"]
    return (
        f"Warning: {n} of {summary['num_episodes']} trajectories move along a deleted edge "
        f"({summary['deleted_edge_moves']} moves): they were made in an environment that does "
        "not block the episode's deleted edges, so the agent never met the perturbation (see "
        f"docs/agents/README.md for the agent codebases). {_AFTER_A_DELETED_EDGE[how]}"
    )


def _n(count: int, one: str, many: str | None = None) -> str:
    """``1 path``, ``3 paths``.

    >>> _n(1, "path"), _n(3, "path"), _n(2, "trajectory", "trajectories")
    ('1 path', '3 paths', '2 trajectories')
    """
    return f"{count} {one if count == 1 else many or one + 's'}"


def _invalid(inv: dict) -> str:
    return (f"{_n(inv['total'], 'invalid move')} in "
            f"{_n(inv['episodes'], 'trajectory', 'trajectories')}")


def _stderr_lines(s: dict, per_episode, quiet: bool) -> list[str]:
    """The summary line and where the records went (unless ``quiet``), then the warning."""
    from pp_r2r.evaluate import graph_label

    out = []
    if not quiet:
        m, inv = s["metrics"], s["invalid_moves"]
        out.append(
            f"{s['split']} ({s['setting']}, {graph_label(s)} graph): "
            f"{_n(s['num_episodes'], 'instruction')} of {_n(s['num_paths'], 'path')} scored, "
            f"SR {m['SR']:.2f}, SPL {m['SPL']:.2f}; {_invalid(inv)}, {inv['refused']} refused"
        )
        if per_episode is not None:
            out.append(f"Per-episode records: {per_episode}")
    warning = deleted_edge_warning(s)
    return out if warning is None else [*out, warning]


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
    help="Folder of {scan}_connectivity.json [default: the one the dataset was built from, "
    "found by its SHA-256 in $PP_R2R_CONNECTIVITY, where the build read it, or the demo's].",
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
@click.option(
    "--invalid-moves",
    "invalid_moves",
    type=click.Choice(INVALID_MOVES),
    default=INVALID_MOVES[0],
    show_default=True,
    help="What a move along a deleted edge does: refuse it (the trajectory is scored as if the "
    "agent had stopped where the move began), fail (the instruction scores zero) or count "
    "(only counted, charged its detour, as evaluators that know nothing of deleted edges "
    "score a jump).",
)
@click.option(
    "--path-field",
    type=click.Choice(("planner_path", "player_path", "trusted_path")),
    default=None,
    help="NDH: the reference path of SR, OSR and NE for entries that are no PP-NDH episodes "
    "[default: the dataset's, else planner_path].",
)
@click.option("--strict", is_flag=True, help="Exit with status 1 if there are invalid moves.")
@force_option("the --per-episode file")
@click.option("-q", "--quiet", is_flag=True,
              help="No summary line and no progress bar on stderr (warnings stay).")
@no_verify_option
def eval_command(
    dataset, split, results, oracle, stop, connectivity, graph, fmt, per_episode, invalid_moves,
    path_field, strict, force, quiet, no_verify
):
    """Score predicted trajectories on an R2R or PP-R2R split.

    Reports TL, NE, SR, OSR, SPL, SPL_gt, nDTW, SDTW and CLS. Entries with a
    perturbation are per-based episodes, scored on the scan's graph without
    their deleted edges (on the whole graph with --graph full); plain R2R
    entries are per-free.

    Predictions are in the R2R submission format, a JSON list of
    {"instr_id": "<path_id>_<k>", "trajectory": [[viewpoint, heading,
    elevation], ...]}: one per instruction k (from 0) of every entry, each
    trajectory starting at the episode's start.

    A move to a viewpoint that is not a navigable neighbour is an invalid
    move. A move along a deleted edge is refused (--invalid-moves refuse):
    the trajectory is scored as if the agent had stopped where the move
    began; fail scores the instruction zero; count only counts the move and
    charges its detour. A jump to a viewpoint that is no neighbour at all is
    charged its shortest path without the deleted edges. --strict fails on
    any invalid move. The manual: docs/eval.md.

    CVDN's NDH splits (PP-NDH or not) add Goal Progress (GP, metres) and
    success in the goal region; their predictions name entries by inst_idx,
    as CVDN's code writes them (docs/ndh.md).

    \b
    Example:
        pp-r2r eval --dataset out/pp_r2r_radius-none/1.0.0 --split val_unseen \\
            --results preds.json --connectivity ../shared/data/connectivity
        pp-r2r eval --dataset out/pp_r2r_radius-none/1.0.0 --split val_unseen \\
            --oracle --connectivity ../shared/data/connectivity --format json
    """
    from pathlib import Path

    from pp_r2r.evaluate import evaluate, render_table
    from pp_r2r.io.dataset import find_connectivity
    from pp_r2r.io.jsonio import dumps_meta

    chosen = [name for name, on in (("--results", results is not None), ("--oracle", oracle),
                                    ("--stop", stop)) if on]
    if len(chosen) != 1:
        raise click.UsageError(
            "Give exactly one of --results, --oracle and --stop"
            + (f" (got {', '.join(chosen)})." if chosen else ".")
        )
    refuse_existing(force, per_episode)
    if Path(dataset).is_dir() and split is None:
        raise click.UsageError("Missing option '--split' (needed with a dataset directory).")
    try:
        connectivity = find_connectivity(dataset, connectivity)
        result = evaluate(
            dataset,
            split,
            results,
            connectivity=connectivity,
            graph=graph,
            baseline="oracle" if oracle else "stop" if stop else None,
            per_episode=per_episode,
            invalid_moves=invalid_moves,
            path_field=path_field,
            progress=lambda items, label: progress(items, label, not quiet, unit="path"),
            verify=not no_verify,
        )
    except PPR2RError as err:
        raise click.ClickException(str(err)) from err
    s = result.summary
    if fmt == "json":
        click.echo(dumps_meta(s).decode(), nl=False)
    else:
        click.echo(render_table(s))
    inv = s["invalid_moves"]
    for line in _stderr_lines(s, result.per_episode, quiet):
        click.echo(line, err=True)
    if strict and inv["total"]:
        raise click.ClickException(
            f"{_invalid(inv)} ({inv['deleted_edge']} along deleted edges) - --strict allows none"
        )
