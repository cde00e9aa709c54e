"""Train and report: ``pp-r2r train`` and ``pp-r2r train-report``."""

from __future__ import annotations

import click

from pp_r2r.core.perturb import POLICIES
from pp_r2r.cli._common import cli, progress
from pp_r2r.errors import PPR2RError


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
@click.option("--gt-policy", type=click.Choice(POLICIES),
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
