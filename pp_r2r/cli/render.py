"""Draw episodes: ``pp-r2r render``."""

from __future__ import annotations

import click

from pp_r2r.cli._common import cli, force_option, no_verify_option, progress, refuse_existing
from pp_r2r.errors import PPR2RError
from pp_r2r.render.view import VIEWS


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
@click.argument("dataset", type=click.Path(), metavar="DATASET_DIR | SPLIT_FILE")
@click.option(
    "--id",
    "episode_id",
    required=True,
    help="An episode's path_id (NDH: inst_idx), or an original one: then one panel per "
    "perturbation.",
)
@click.option(
    "-o",
    "--out",
    type=click.Path(dir_okay=False),
    callback=_figure_file,
    help="Figure file, .png, .svg or .pdf [default: ID.png].",
)
@click.option(
    "--connectivity",
    type=click.Path(file_okay=False),
    help="Folder of {scan}_connectivity.json [default: the one the dataset was built from, "
    "found by its SHA-256 in $PP_R2R_CONNECTIVITY, where the build read it, or the demo's].",
)
@click.option("--split", default=None, help="Search only this split (name or file name).")
@click.option(
    "--size",
    callback=_size,
    metavar="WxH",
    help="Figure size in pixels [default: 900 wide per panel, as high as the view asks].",
)
@click.option(
    "--view",
    type=click.Choice(VIEWS),
    default=VIEWS[0],
    show_default=True,
    help="Fit each panel to the paths with a margin, or to the whole of their floors.",
)
@click.option(
    "--path-field",
    type=click.Choice(("planner_path", "player_path", "trusted_path")),
    default=None,
    help="NDH: the path drawn of an entry that is no PP-NDH episode "
    "[default: the dataset's, else planner_path].",
)
@force_option("the figure file")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no note on stderr.")
@no_verify_option
def render_command(dataset, episode_id, out, connectivity, split, size, view, path_field, force,
                   quiet, no_verify):
    """Draw an episode from above: its graph, paths, deleted edges and detours.

    DATASET_DIR is a dataset directory (every split is searched) or one split
    file, PP-R2R or plain R2R, PP-NDH or plain NDH (its goal region marked).
    The view is top-down (x-y, metres): the navigation graph faint, other
    floors faded, the original path (its viewpoints numbered from 0), the
    deleted edges, the detours, the rejoin nodes, start and goal, a legend and
    a scale bar. Needs matplotlib: pip install -e '.[viz]' in the repository
    folder.

    Several panels (an original path_id) show a progress bar on a terminal.

    \b
    Example:
        pp-r2r render out/pp_r2r_radius-none/1.0.0 --id 1000005593002 \\
            -o episode.pdf
        pp-r2r render out/pp_r2r_radius-none/1.0.0 --id 5593 --view floor \\
            --size 1800x760 --connectivity ../shared/data/connectivity
    """
    from pp_r2r.io.dataset import find_connectivity
    from pp_r2r.render import render_episodes
    from pp_r2r.render.episodes import default_name

    try:
        refuse_existing(force, out if out is not None else default_name(episode_id))
        connectivity = find_connectivity(dataset, connectivity)
        result = render_episodes(
            dataset, episode_id, out, connectivity=connectivity, split=split, size=size,
            view=view, progress=lambda it, label: progress(it, label, not quiet),
            verify=not no_verify, path_field=path_field,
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
