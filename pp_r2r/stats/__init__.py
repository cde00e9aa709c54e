"""Statistics of a PP-R2R dataset: the paper's Tables 1-3 and the numbers around them.

:func:`dataset_stats` reads a dataset directory (what ``pp-r2r build`` writes) and returns
plain, JSON-ready data (schema ``schemas/stats.schema.json``), which :func:`render` turns into
Markdown, CSV, LaTeX (booktabs) or JSON; :func:`compare_with_paper` sets each published value
of Tables 1-3 beside the computed one. (``pp-r2r stats`` given R2R-format files builds them
into a temporary folder with :func:`pp_r2r.builder.build_dataset` first, and measures that.)

The modules: :mod:`~pp_r2r.stats.definitions` (what is counted: thirds, classes, summaries),
:mod:`~pp_r2r.stats.read` (the dataset read and checked), :mod:`~pp_r2r.stats.compute` (the
numbers), :mod:`~pp_r2r.stats.compare` (beside the paper), :mod:`~pp_r2r.stats.tables` (the
display tables), :mod:`~pp_r2r.stats.formats` (Markdown, LaTeX, CSV, JSON) and
:mod:`~pp_r2r.stats.report` (what the command shows).

Definitions
-----------
steps
    The number of viewpoints of a path: R2R's "steps" (Table 1's 6.0), so a path of 6
    viewpoints has 6 steps. (A *step* ``t`` of Algorithm 1 is an edge; a path of 6 viewpoints
    has 5 of them, and those are what Tables 2 and 3 count.)
Table 1
    *R2R*: every input path of the split, i.e. every record of its deletable-edge table: their
    number, viewpoints and distance. The distance of a perturbed path is its input
    ``distance`` (carried by its episodes as ``original_distance``). A path with no deletable
    step has no episode, so its length is measured on the connectivity graph when one is given
    (which checks that the graph files are those the manifest records); without one the R2R
    distance is unknown (``None``) and a note says why. *PP-R2R*: trajectories are the
    perturbable paths (at least one deletable step); steps and distance are over every
    perturbed episode.
Table 2
    ``k``, the number of deletable steps of each perturbable path: its summary and histogram,
    and the shares of paths with ``k <= 2``, ``3 <= k <= 4`` and ``k >= 5``, keyed ``1-2``,
    ``3-4``, ``5+``: the paper heads its columns "1-2 / 2-4 / 4-6", which overlap, and this
    reading gives its published shares.
Table 3
    The share of perturbable paths with a deletable step in the beginning, middle and end
    third of the path, thirds as :func:`viewpoint_thirds` and :func:`step_thirds` pin them.
Detours (beyond the paper; per episode, episode ``t`` of original path ``p``)
    *extra steps* ``len(path) - len(original_path)``; *extra metres*
    ``distance - original_distance`` (the input ``distance`` is rounded to 0.01 m in R2R, so
    this carries up to 0.005 m of that rounding); *rejoin offset* ``rejoin_index - t``, 1 when
    the detour rejoins at ``v_{t+1}``, the far end of the deleted edge; *rejoin at goal* when
    the rejoin node is the last of ``p``; *backtracking* when the detour passes through a
    viewpoint of ``p[0..t-1]``, one the agent had already left.
Summaries
    Every mean comes with the count, minimum, median and maximum (:func:`summary`); shares are
    percentages (0-100) with their count (:func:`share`).

Several deleted edges (``pp-r2r build --deletions K``, ``K >= 2``)
-----------------------------------------------------------------
The paper's tables are for ``K = 1``; for a ``K = 1`` dataset every number, title and byte of
the output is as above. For ``K >= 2`` (every ``--gt-policy``, with or without
``--consecutive``; read from the manifest's ``config.deletions``, ``consecutive`` and
``gt_policy``) each table's title names the setting, ``config`` carries it, and:

Perturbable path
    A path with at least one episode, i.e. one *qualifying set*: a candidate set of ``K``
    deletable steps (every ``K``-subset of them, or only runs with ``--consecutive``) whose
    joint removal keeps the goal reachable from each cut point (the manifest's
    ``num_perturbable_paths``). Its ``k`` is then at least ``K``.
Table 1
    Unchanged in meaning: PP-R2R steps and distance are over every episode, each with its
    ``K`` deletions.
Table 2
    ``k`` still counts Algorithm 1's deletable steps (each deletable on its own) of each
    perturbable path. Added, ``sets``: the qualifying sets per perturbable path (summary,
    histogram and the shares of paths with ``1``, ``2-3``, ``4-7``, ``8-15`` and ``16+`` sets,
    :data:`SET_BINS`), the candidate sets considered over all paths of the split (the records'
    ``sets`` in the deletable-edge table), the share of them the joint rule rejected (by
    reason: the manifest's ``sets_rejected``) and the paths with deletable steps but no
    qualifying set (``paths_skipped.no_deletion_set``).
Table 3
    A path counts for a third when one of its *deleted* steps (a step of one of its episodes'
    sets) lies in it (for ``K = 1`` every deletable step is deleted by its own episode, so this
    is the rule above). Added, ``deleted_steps``: every deleted step of every episode (``K`` per
    episode) by the thirds it lies in (a step across a boundary counts in both).
Detours
    One episode may take fewer than ``K`` detours (a rejoin or replan detour can pass a later
    deleted step). The rejoin offset (``rejoin_index - step``), rejoin next / goal and
    backtracking are per *detour*; a detour backtracks when it passes through a viewpoint the
    perturbation-aware path had already left before the detour's start (the original path
    before the first cut, earlier detours included). For ``K = 1`` a detour is an episode and
    these are the definitions above. Added: ``detours`` (their number), detours per episode,
    and ``detour_length``, the length of each detour in metres.
Comparison with the paper
    Only Table 1's R2R cells (the input paths) mean the same for ``K >= 2``; every other row
    is kept with ``comparable: false`` and no difference or match.
"""

from pp_r2r.stats.compare import compare_with_paper
from pp_r2r.stats.compute import (
    MULTI_ONLY,
    STATS_SCHEMA_ID,
    STATS_SCHEMA_VERSION,
    dataset_stats,
    split_sections,
)
from pp_r2r.stats.definitions import (
    BINS,
    DETOURS_DEFINITION_MULTI,
    FOUND_PARTITION,
    FOUND_PARTITION_DEFINITION,
    PARTS,
    SET_BINS,
    SETS_DEFINITION,
    TABLE3_DEFINITION,
    TABLE3_DEFINITION_MULTI,
    TABLES,
    deletable_bin,
    deletion_setting,
    found_step_parts,
    histogram,
    select,
    set_bin,
    share,
    step_thirds,
    summary,
    viewpoint_thirds,
)
from pp_r2r.stats.formats import (
    CSV_COLUMNS,
    FORMATS,
    render,
    render_csv,
    render_json,
    render_latex,
    render_markdown,
)
from pp_r2r.stats.report import StatsReport, input_kind, stats_report
from pp_r2r.stats.tables import NA, DisplayTable, display_tables

__all__ = [
    "STATS_SCHEMA_ID",
    "STATS_SCHEMA_VERSION",
    "PARTS",
    "BINS",
    "SET_BINS",
    "TABLES",
    "FORMATS",
    "MULTI_ONLY",
    "TABLE3_DEFINITION",
    "TABLE3_DEFINITION_MULTI",
    "FOUND_PARTITION",
    "FOUND_PARTITION_DEFINITION",
    "SETS_DEFINITION",
    "DETOURS_DEFINITION_MULTI",
    "CSV_COLUMNS",
    "NA",
    "DisplayTable",
    "StatsReport",
    "summary",
    "share",
    "histogram",
    "deletable_bin",
    "set_bin",
    "deletion_setting",
    "viewpoint_thirds",
    "step_thirds",
    "found_step_parts",
    "split_sections",
    "dataset_stats",
    "input_kind",
    "select",
    "compare_with_paper",
    "display_tables",
    "render_markdown",
    "render_csv",
    "render_latex",
    "render_json",
    "render",
    "stats_report",
]
