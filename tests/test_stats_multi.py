"""``pp-r2r stats`` of datasets built with ``--deletions K`` (K >= 2), every ``--gt-policy``.

Every expected number is worked out by hand on the house scan of ``conftest.py`` (unit edges):

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

with ``radius none``, ``K = 2`` and the six train paths of :data:`PATHS`:

====  ===========  =================  ============================================  ========
path  viewpoints   deletable steps    candidate sets (all pairs)                    episodes
====  ===========  =================  ============================================  ========
P1    a b c d      0 (a,b), 1 (b,c)   (0,1): from a a-e-f-g-c-d, from b b-f-g-c-d   1
P2    a b f        0 (a,b), 1 (b,f)   (0,1): from a a-e-f, from b b-c-g-f           1
P3    d t          none (a bridge)    none                                          0
P4    e a b c      0, 1, 2            (0,1): a loses both edges, rejected;          2
                                      (0,2) and (1,2) qualify
P5    f g c d      0 (f,g), 1 (g,c)   (0,1): g loses both edges, rejected           0
P6    b c d t      0 (b,c)            none (one deletable step)                     0
====  ===========  =================  ============================================  ========

(c, d) and (d, t) are bridges. So 6 candidate sets, 2 rejected by the joint rule; 3
perturbable paths (P1, P2, P4); P5 and P6 have deletable steps but no qualifying set
(``no_deletion_set``), P3 none (``no_deletable_step``).

Ground truths (the graph without both edges of the set; ``d`` = detour ``step -> rejoin index``):

=========  ====================  ==========================================  ===================
episode    rejoin                local-detour                                replan
=========  ====================  ==========================================  ===================
P1 (0,1)   a e f b f g c d, 7 m  as rejoin                                   a e f g c d, 5 m
           d 0->1 aefb (3 m),                                                d 0->3 aefgcd (5 m)
           d 1->2 bfgc (3 m)
P2 (0,1)   a e f, 2 m            a e f g c b c g f, 8 m                      as rejoin
           d 0->2 aef (2 m):     d 0->1 aefgcb (5 m), d 1->2 bcgf (3 m)
           passes step 1
P4 (0,2)   e f b f g c, 5 m      e f b a b f g c, 7 m                        e f g c, 3 m
           d 0->2 efb (2 m),     d 0->1 efba (3 m), d 2->3 bfgc (3 m)        d 0->3 efgc (3 m)
           d 2->3 bfgc (3 m)
P4 (1,2)   e a e f b f g c, 7 m  as rejoin                                   e a e f g c, 5 m
           d 1->2 aefb (3 m),                                                d 1->3 aefgc (4 m)
           d 2->3 bfgc (3 m)
=========  ====================  ==========================================  ===================

A detour backtracks when it passes through a viewpoint the new path had already left before
the detour's start: P1's second detour (f, left in the first), P2's local second detour (c, g,
f), P4 (0,2)'s second detour (f), P4 (1,2)'s first (e = p[0]) and second (f), the replan
detour of P4 (1,2) (e).
"""

from __future__ import annotations

import csv
import io
import math
import statistics
from collections import Counter
from itertools import combinations

import jsonschema
import networkx as nx
import orjson
import pytest
from click.testing import CliRunner

from pp_r2r.build import build_dataset
from pp_r2r.cli import cli
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.errors import InputError
from pp_r2r.io.jsonio import read_entries
from pp_r2r.core.paper import PUBLISHED
from pp_r2r.io.schemas import load_schema
from pp_r2r.stats import (
    DETOURS_DEFINITION_MULTI,
    SET_BINS,
    SETS_DEFINITION,
    TABLE3_DEFINITION,
    TABLE3_DEFINITION_MULTI,
    compare_with_paper,
    dataset_stats,
    deletion_setting,
    display_tables,
    input_kind,
    r2r_stats,
    render,
    render_csv,
    render_json,
    set_bin,
)

from conftest import HOUSE, HOUSE_EDGES, house_entry, sources, write_json, write_scan
from test_stats import by_name, check_latex, md_tables

B, M, E = "beginning", "middle", "end"

PATHS = [
    ["a", "b", "c", "d"],       # P1
    ["a", "b", "f"],            # P2
    ["d", "t"],                 # P3
    ["e", "a", "b", "c"],       # P4
    ["f", "g", "c", "d"],       # P5
    ["b", "c", "d", "t"],       # P6
]


def S(count, mean, lo, med, hi):
    return {"count": count, "mean": mean, "min": lo, "median": med, "max": hi}


def H(**counts):
    """A histogram from ``v1=3, v2=1`` (value 1 three times, 2 once)."""
    return [{"value": int(k[1:]), "count": n} for k, n in sorted(counts.items(),
                                                                   key=lambda kv: int(kv[0][1:]))]


def pct(count, total):
    return {"count": count, "pct": pytest.approx(100 * count / total)}


@pytest.fixture
def house_k2(tmp_path):
    """``build(policy, consecutive=False)``: the directory of a K = 2 build of PATHS."""
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    train = write_json(tmp_path / "R2R_train.json",
                       [house_entry(i, p) for i, p in enumerate(PATHS, 1)])

    built = {}

    def build(policy="rejoin", consecutive=False, k=2):
        key = (policy, consecutive, k)
        if key not in built:
            built[key] = build_dataset(
                conn, sources([train]), tmp_path / "out-{}-{}-{}".format(*key), radius="none",
                deletions=k, consecutive=consecutive, gt_policy=policy).directory
        return built[key]

    build.conn, build.train = conn, train
    return build


# --- Tables 1-3 and the detours, by hand --------------------------------------------------------


def test_table1_rejoin(house_k2):
    s = by_name(dataset_stats(house_k2(), connectivity=house_k2.conn))["train"]
    # R2R: 4, 3, 2, 4, 4, 4 viewpoints (21 / 6 = 3.5) and 3, 2, 1, 3, 3, 3 m (15 / 6 = 2.5);
    # PP-R2R: P1, P2, P4; episodes of 8, 3, 6, 8 viewpoints (25 / 4) and 7, 2, 5, 7 m (21 / 4)
    assert s["table1"] == {
        "r2r": {"trajectories": 6, "steps": S(6, 3.5, 2, 4, 4),
                "distance": S(6, 2.5, 1.0, 3.0, 3.0)},
        "pp_r2r": {"trajectories": 3, "episodes": 4, "steps": S(4, 6.25, 3, 7, 8),
                   "distance": S(4, 5.25, 2.0, 6.0, 7.0)},
    }
    # without the graph the unperturbed P3, P5 and P6 have no known length
    alone = by_name(dataset_stats(house_k2()))["train"]
    assert alone["table1"]["r2r"]["distance"] is None


def test_table2_deletable_steps_and_sets(house_k2):
    t = by_name(dataset_stats(house_k2()))["train"]["table2"]
    # deletable steps of the perturbable paths: P1 2, P2 2, P4 3
    assert t["paths"] == 3
    assert t["deletable_steps"] == S(3, pytest.approx(7 / 3), 2, 2, 3)
    assert t["histogram"] == H(v2=2, v3=1)
    assert t["bins"] == {"1-2": pct(2, 3), "3-4": pct(1, 3), "5+": pct(0, 3)}
    # qualifying sets: P1 1, P2 1, P4 2; candidates P1 1 + P2 1 + P4 3 + P5 1 + P6 0 = 6, of
    # which P4 (0,1) and P5 (0,1) are rejected; P5 and P6 have no qualifying set
    assert t["sets"] == {
        "per_path": S(3, pytest.approx(4 / 3), 1, 1, 2),
        "histogram": H(v1=2, v2=1),
        "bins": {"1": pct(2, 3), "2-3": pct(1, 3), "4-7": pct(0, 3), "8-15": pct(0, 3),
                 "16+": pct(0, 3)},
        "candidates": 6,
        "rejected": pct(2, 6),
        "rejected_by_reason": {"goal_unreachable": 2},
        "paths_without_set": 2,
    }


def test_table3_deleted_steps(house_k2):
    t = by_name(dataset_stats(house_k2()))["train"]["table3"]
    # step thirds: 4 viewpoints [(B, M), (M,), (M, E)], 3 viewpoints [(B, M), (M, E)].
    # Deleted steps per path: P1 {0, 1} -> B, M; P2 {0, 1} -> B, M, E; P4 {0, 1, 2} -> B, M, E
    assert t["paths"] == 3
    assert (t[B], t[M], t[E]) == (pct(3, 3), pct(3, 3), pct(2, 3))
    # every deleted step of the 4 episodes: P1 0 (B M), 1 (M); P2 0 (B M), 1 (M E);
    # P4 (0,2): 0 (B M), 2 (M E); P4 (1,2): 1 (M), 2 (M E) -> 8 steps, B 3, M 8, E 3
    assert t["deleted_steps"] == {"count": 8, B: pct(3, 8), M: pct(8, 8), E: pct(3, 8)}


# Per policy: Table 1's PP-R2R and the detours (Tables 2 and 3 do not depend on the policy).
DETOURS = {
    "rejoin": {
        # episodes 8, 3, 6, 8 viewpoints, 7, 2, 5, 7 m (originals 4, 3, 4, 4 and 3, 2, 3, 3)
        "pp_r2r": {"trajectories": 3, "episodes": 4, "steps": S(4, 6.25, 3, 7, 8),
                   "distance": S(4, 5.25, 2.0, 6.0, 7.0)},
        "detours": {
            "episodes": 4,
            "extra_steps": S(4, 2.5, 0, 3, 4),                  # 4, 0, 2, 4
            "extra_steps_histogram": H(v0=1, v2=1, v4=2),
            "extra_metres": S(4, 2.5, 0.0, 3.0, 4.0),
            # 7 detours: offsets P1 1, 1; P2 2; P4 (0,2) 2, 1; P4 (1,2) 1, 1
            "rejoin_offset": S(7, pytest.approx(9 / 7), 1, 1, 2),
            "rejoin_offset_histogram": H(v1=5, v2=2),
            "rejoin_at_next": pct(5, 7),
            "rejoin_at_goal": pct(3, 7),                        # P2's, both P4 second ones
            "backtracking": pct(4, 7),
            "detours": 7,
            "detours_per_episode": S(4, 1.75, 1, 2, 2),         # 2, 1, 2, 2
            "detours_per_episode_histogram": H(v1=1, v2=3),
            "detour_length": S(7, pytest.approx(19 / 7), 2.0, 3.0, 3.0),  # 3 3 2 2 3 3 3
        },
    },
    "local-detour": {
        # 8, 9, 8, 8 viewpoints; 7, 8, 7, 7 m
        "pp_r2r": {"trajectories": 3, "episodes": 4, "steps": S(4, 8.25, 8, 8, 9),
                   "distance": S(4, 7.25, 7.0, 7.0, 8.0)},
        "detours": {
            "episodes": 4,
            "extra_steps": S(4, 4.5, 4, 4, 6),
            "extra_steps_histogram": H(v4=3, v6=1),
            "extra_metres": S(4, 4.5, 4.0, 4.0, 6.0),
            "rejoin_offset": S(8, 1.0, 1, 1, 1),                # always the far end
            "rejoin_offset_histogram": H(v1=8),
            "rejoin_at_next": pct(8, 8),
            "rejoin_at_goal": pct(3, 8),                        # the second detour of P2, P4, P4
            "backtracking": pct(5, 8),
            "detours": 8,
            "detours_per_episode": S(4, 2.0, 2, 2, 2),
            "detours_per_episode_histogram": H(v2=4),
            "detour_length": S(8, 3.25, 3.0, 3.0, 5.0),         # 3 3 5 3 3 3 3 3
        },
    },
    "replan": {
        # 6, 3, 4, 6 viewpoints; 5, 2, 3, 5 m; one detour each, to the goal
        "pp_r2r": {"trajectories": 3, "episodes": 4, "steps": S(4, 4.75, 3, 5, 6),
                   "distance": S(4, 3.75, 2.0, 4.0, 5.0)},
        "detours": {
            "episodes": 4,
            "extra_steps": S(4, 1.0, 0, 1, 2),                  # 2, 0, 0, 2
            "extra_steps_histogram": H(v0=2, v2=2),
            "extra_metres": S(4, 1.0, 0.0, 1.0, 2.0),
            "rejoin_offset": S(4, 2.5, 2, 2.5, 3),              # 3, 2, 3, 2
            "rejoin_offset_histogram": H(v2=2, v3=2),
            "rejoin_at_next": pct(0, 4),
            "rejoin_at_goal": pct(4, 4),
            "backtracking": pct(1, 4),
            "detours": 4,
            "detours_per_episode": S(4, 1.0, 1, 1, 1),
            "detours_per_episode_histogram": H(v1=4),
            "detour_length": S(4, 3.5, 2.0, 3.5, 5.0),          # 5, 2, 3, 4
        },
    },
}


@pytest.mark.parametrize("policy", list(DETOURS))
def test_every_policy(house_k2, policy):
    stats = dataset_stats(house_k2(policy), connectivity=house_k2.conn)
    assert stats["config"] == {"radius": "none", "deletions": 2, "consecutive": False,
                               "gt_policy": policy}
    assert stats["definitions"] == {"table2": SETS_DEFINITION, "table3": TABLE3_DEFINITION_MULTI,
                                    "detours": DETOURS_DEFINITION_MULTI}
    s = by_name(stats)["train"]
    assert s["table1"]["pp_r2r"] == DETOURS[policy]["pp_r2r"]
    assert s["detours"] == DETOURS[policy]["detours"]
    rejoin = by_name(dataset_stats(house_k2()))["train"]
    assert (s["table2"], s["table3"]) == (rejoin["table2"], rejoin["table3"])
    assert s["paths_skipped"] == {"no_deletable_step": 1, "no_deletion_set": 2}
    assert stats["scans"] == [{"scan": "house", "splits": ["train"], "num_input_paths": 6,
                               "num_perturbable_paths": 3, "num_episodes": 4, "radius": None}]


def test_consecutive(house_k2):
    stats = dataset_stats(house_k2(consecutive=True))
    assert deletion_setting(stats["config"]) == (2, True, "rejoin")
    s = by_name(stats)["train"]
    # candidates are runs only: P1 (0,1), P2 (0,1), P4 (0,1) rejected and (1,2), P5 (0,1)
    # rejected -> 5 candidates, 2 rejected, one episode each for P1, P2, P4
    assert s["table1"]["pp_r2r"]["episodes"] == 3
    assert s["table2"]["sets"]["candidates"] == 5
    assert s["table2"]["sets"]["rejected"] == pct(2, 5)
    assert s["table2"]["sets"]["per_path"] == S(3, 1.0, 1, 1, 1)
    # P4's deleted steps are now 1 (M) and 2 (M E): no beginning; 6 deleted steps B 2 M 6 E 2
    t = s["table3"]
    assert (t[B], t[M], t[E]) == (pct(2, 3), pct(3, 3), pct(2, 3))
    assert t["deleted_steps"] == {"count": 6, B: pct(2, 6), M: pct(6, 6), E: pct(2, 6)}
    # detours: P1 1->, 1->; P2 2; P4 (1,2) 1, 1 -> 5 detours, offsets 1 1 2 1 1
    d = s["detours"]
    assert d["detours"] == 5 and d["rejoin_offset_histogram"] == H(v1=4, v2=1)
    title = md_tables(render(stats, table="3"))
    assert list(title) == [
        "Table 3. Perturbable paths with a deleted step in each third "
        "(K = 2 consecutive deletions per episode, ground truth rejoin)"]


def test_three_deletions(house_k2):
    # K = 3: only P4 has three deletable steps, and {0, 1, 2} cuts both of a's edges: rejected.
    # P1, P2, P5 (two deletable steps), P4 (its only set rejected) and P6 (one) have deletable
    # steps but no set of three: no episode at all
    stats = dataset_stats(house_k2(k=3))
    assert stats["config"]["deletions"] == 3
    s = by_name(stats)["train"]
    assert s["table1"]["pp_r2r"]["episodes"] == 0 and s["table2"]["paths"] == 0
    assert s["table2"]["sets"] == {
        "per_path": S(0, None, None, None, None), "histogram": [],
        "bins": {b: {"count": 0, "pct": None} for b in SET_BINS},
        "candidates": 1, "rejected": {"count": 1, "pct": 100.0},
        "rejected_by_reason": {"goal_unreachable": 1}, "paths_without_set": 5,
    }
    assert s["table3"]["deleted_steps"] == {"count": 0, **{p: {"count": 0, "pct": None}
                                                           for p in (B, M, E)}}
    assert s["detours"]["detours"] == 0
    jsonschema.validate(orjson.loads(render_json(stats, compare="paper")), load_schema("stats"))
    assert "| train | 0 | n/a | n/a | n/a |" in render(stats, table="3")


def test_set_bins():
    assert [set_bin(n) for n in (1, 2, 3, 4, 7, 8, 15, 16, 100)] == [
        "1", "2-3", "2-3", "4-7", "4-7", "8-15", "8-15", "16+", "16+"]
    assert SET_BINS == ("1", "2-3", "4-7", "8-15", "16+")
    with pytest.raises(ValueError):
        set_bin(0)


def test_r2r_input_with_deletions(house_k2):
    direct = r2r_stats(house_k2.conn, sources([house_k2.train]), radius="none", deletions=2,
                       gt_policy="replan")
    built = dataset_stats(house_k2("replan"), connectivity=house_k2.conn)
    assert direct["source"]["kind"] == "r2r"
    strip = lambda s: {k: v for k, v in s.items() if k != "source"}  # noqa: E731
    assert strip(direct) == strip(built)


def test_string_ids_and_jsonl_give_the_same_numbers(house_k2, tmp_path):
    lines = b"".join(orjson.dumps({**e, "instr_id": f"{e.pop('path_id')}_0"}) + b"\n"
                     for e in [house_entry(i, p) for i, p in enumerate(PATHS, 1)])
    train = tmp_path / "jsonl" / "R2R_train.jsonl"
    train.parent.mkdir()
    train.write_bytes(lines)
    built = build_dataset(house_k2.conn, sources([train]), tmp_path / "jsonl" / "out",
                          radius="none", deletions=2, id_field="instr_id")
    got = by_name(dataset_stats(built.directory))["train"]
    want = by_name(dataset_stats(house_k2()))["train"]
    assert {k: v for k, v in got.items() if k != "file"} == \
        {k: v for k, v in want.items() if k != "file"}


# --- output formats -----------------------------------------------------------------------------

SETTING = " (K = 2 deletions per episode, ground truth rejoin)"


def test_markdown_names_the_setting(house_k2):
    stats = dataset_stats(house_k2(), connectivity=house_k2.conn)
    tables = md_tables(render(stats, "markdown", compare="paper"))
    assert list(tables) == [
        "Table 1. R2R and PP-R2R: trajectories, steps and distance" + SETTING,
        "Table 1 beside the paper" + SETTING,
        "Table 2. Deletable steps per perturbable path" + SETTING,
        "Table 2b. Qualifying deletion sets per perturbable path" + SETTING,
        "Table 2 beside the paper" + SETTING,
        "Table 3. Perturbable paths with a deleted step in each third" + SETTING,
        "Table 3 beside the paper" + SETTING,
        "Detours of the perturbed episodes" + SETTING,
        "Scans" + SETTING,
    ]
    t1 = tables["Table 1. R2R and PP-R2R: trajectories, steps and distance" + SETTING]
    assert t1[1] == ["train", "6", "3.5 (2 / 4 / 4)", "2.5 (1.0 / 3.0 / 3.0)", "3", "4",
                     "6.2 (3 / 7 / 8)", "5.2 (2.0 / 6.0 / 7.0)"]  # 6.25, 5.25: ties to even
    sets = tables["Table 2b. Qualifying deletion sets per perturbable path" + SETTING]
    assert sets[0] == ["split", "perturbable paths", "qualifying sets", "1 (%)", "2-3 (%)",
                       "4-7 (%)", "8-15 (%)", "16+ (%)", "candidate sets", "rejected (%)",
                       "paths without a set"]
    assert sets[1] == ["train", "3", "1.33 (1 / 1 / 2)", "66.67", "33.33", "0.00", "0.00",
                       "0.00", "6", "33.33", "2"]
    t3 = tables["Table 3. Perturbable paths with a deleted step in each third" + SETTING]
    assert t3[1] == ["train", "3", "100.00", "100.00", "66.67", "8", "37.50", "100.00", "37.50"]
    d = tables["Detours of the perturbed episodes" + SETTING]
    assert d[0][:5] == ["split", "episodes", "detours", "detours per episode",
                        "detour length (m)"]
    assert d[1] == ["train", "4", "7", "1.75 (1 / 2 / 2)", "2.7 (2.0 / 3.0 / 3.0)",
                    "2.5 (0 / 3 / 4)", "2.5 (0.0 / 3.0 / 4.0)", "1.3 (1 / 1 / 2)", "71.43",
                    "42.86", "57.14"]
    text = render(stats, "markdown", table="3")
    assert TABLE3_DEFINITION_MULTI in text and TABLE3_DEFINITION not in text
    assert [t.key for t in display_tables(stats, "2")] == ["2", "2-sets"]


def test_compare_paper_marks_k1_figures_not_comparable(house_k2):
    stats = dataset_stats(house_k2(), connectivity=house_k2.conn)
    rows = compare_with_paper(stats)
    # train only: its 15 published cells; only Table 1's three R2R cells mean the same for K = 2
    assert len(rows) == 15
    comparable = [r for r in rows if r["comparable"]]
    assert [r["metric"] for r in comparable] == ["r2r.trajectories", "r2r.steps.mean",
                                                 "r2r.distance.mean"]
    assert comparable[0] == {"table": "1", "split": "train", "metric": "r2r.trajectories",
                             "computed": 6, "published": 4675, "decimals": 0,
                             "difference": -4669, "match": False, "comparable": True}
    other = next(r for r in rows if r["metric"] == "bins.1-2.pct")
    assert other == {"table": "2", "split": "train", "metric": "bins.1-2.pct",
                     "computed": pytest.approx(200 / 3), "published": 12.72, "decimals": 2,
                     "difference": None, "match": None, "comparable": False}
    tables = md_tables(render(stats, "markdown", compare="paper"))
    paper1 = tables["Table 1 beside the paper" + SETTING]
    assert paper1[1] == ["train", "R2R paths", "6", "4,675", "-4669", "no"]
    assert paper1[4] == ["train", "PP-R2R paths", "3", "4,623", "n/a", "not comparable"]
    paper3 = tables["Table 3 beside the paper" + SETTING]
    assert {r[-1] for r in paper3[1:]} == {"not comparable"}
    text = render(stats, "markdown", compare="paper")
    assert ("The paper's figures are for one deleted edge per episode (K = 1); this dataset "
            "deletes K = 2, so only its R2R cells (the input paths) are compared.") in text
    # CSV: the published value is kept, difference and match stay empty where not comparable
    cell = {(r["table"], r["group"], r["metric"]): r
            for r in csv.DictReader(io.StringIO(render_csv(stats, compare="paper")))}
    assert (cell["2", "train", "bins.1-2.pct"]["published"],
            cell["2", "train", "bins.1-2.pct"]["difference"],
            cell["2", "train", "bins.1-2.pct"]["match"]) == ("12.72", "", "")
    assert cell["1", "train", "r2r.trajectories"]["match"] == "false"


def test_k1_comparison_rows_have_no_comparable_field(tmp_path, house_inputs):
    conn, files = house_inputs
    stats = r2r_stats(conn, sources(files), radius="none")
    assert "deletions" not in stats["config"]
    assert all("comparable" not in r for r in compare_with_paper(stats))


def test_csv_json_latex(house_k2):
    stats = dataset_stats(house_k2("local-detour"), connectivity=house_k2.conn)
    rows = list(csv.DictReader(io.StringIO(render_csv(stats))))
    cell = {(r["table"], r["group"], r["metric"]): r["value"] for r in rows}
    assert cell["2", "train", "sets.candidates"] == "6"
    assert cell["2", "train", "sets.histogram.2"] == "1"
    assert cell["2", "train", "sets.rejected_by_reason.goal_unreachable"] == "2"
    assert float(cell["2", "train", "sets.bins.1.pct"]) == pytest.approx(200 / 3)
    assert cell["3", "train", "deleted_steps.count"] == "8"
    assert float(cell["detours", "train", "detour_length.mean"]) == 3.25
    assert cell["detours", "train", "detours_per_episode_histogram.2"] == "4"
    schema = load_schema("stats")
    for table in ("1", "2", "3", "detours", "scans", "all"):
        for compare in (None, "paper"):
            data = orjson.loads(render_json(stats, table, compare))
            jsonschema.validate(data, schema)
            assert data["config"]["gt_policy"] == "local-detour"
    text = render(stats, "latex", compare="paper")
    assert len(check_latex(text)) == 9
    assert (r"% Table 2b. Qualifying deletion sets per perturbable path (K = 2 deletions per "
            "episode, ground truth local-detour)") in text


def test_schema_rejects_a_half_setting(house_k2):
    data = orjson.loads(render_json(dataset_stats(house_k2())))
    del data["config"]["gt_policy"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, load_schema("stats"))


# --- bad datasets -------------------------------------------------------------------------------


def rewrite(path, change):
    data = orjson.loads(path.read_bytes())
    change(data)
    path.write_bytes(orjson.dumps(data))


def test_manifest_sets_rejected_must_match_the_table(house_k2):
    directory = house_k2()
    manifest = directory / "manifest.json"
    rewrite(manifest, lambda m: m["splits"][0].update(sets_rejected={"goal_unreachable": 3}))
    with pytest.raises(InputError) as err:
        dataset_stats(directory)
    assert str(err.value) == (
        f"{manifest}: split 'train': field 'sets_rejected' is {{'goal_unreachable': 3}}, but "
        "the sets of R2R_train.json reject {'goal_unreachable': 2} - the directory is "
        "inconsistent (pp-r2r validate tells where)")


def test_set_of_a_step_that_is_not_deletable(house_k2):
    directory = house_k2()
    opa = directory / "deletable_edges" / "R2R_train.json"
    rewrite(opa, lambda d: d[0]["sets"][0].update(steps=[1, 2]))  # step 2 of P1 is a bridge
    with pytest.raises(InputError) as err:
        dataset_stats(directory)
    assert str(err.value) == (f"{opa}: entry 0: field 'sets[0].steps' holds step 2, which "
                              "field 'steps' does not mark deletable")
    rewrite(opa, lambda d: d[0]["sets"][0].update(steps=[0]))
    with pytest.raises(InputError, match=r"field 'sets\[0\].steps' is \[0\], expected 2 "):
        dataset_stats(directory)
    rewrite(opa, lambda d: (d[0]["sets"][0].update(steps=[0, 1]), d[1].pop("sets")))
    with pytest.raises(InputError, match=r"entry 1: field 'sets' is missing or not a list"):
        dataset_stats(directory)


def test_episode_that_is_not_the_tables(house_k2):
    directory = house_k2()
    split = directory / "R2R_train.json"
    # swap P4's two episodes: entry 2 is then (1, 2) where the table expects (0, 2)
    rewrite(split, lambda d: d.__setitem__(slice(2, 4), [d[3], d[2]]))
    with pytest.raises(InputError) as err:
        dataset_stats(directory)
    assert str(err.value).startswith(
        f"{split}: entry 2: expected the episode of steps [0, 2] of R2R_train.json entry 3 - ")


def test_episode_missing_a_detour_field(house_k2):
    directory = house_k2()
    split = directory / "R2R_train.json"
    rewrite(split, lambda d: d[1]["perturbation"]["detours"][0].pop("rejoin_index"))
    with pytest.raises(InputError) as err:
        dataset_stats(directory)
    assert str(err.value) == (f"{split}: entry 1: field 'perturbation.detours[0].rejoin_index' "
                              "is missing or not an integer")


# --- the command --------------------------------------------------------------------------------


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def test_cli_k2_dataset(house_k2):
    directory = house_k2("replan")
    result = invoke("stats", directory, "--connectivity", house_k2.conn, "--compare", "paper")
    assert result.exit_code == 0, result.output
    assert result.stdout == render(dataset_stats(directory, connectivity=house_k2.conn),
                                   compare="paper")
    assert "(K = 2 deletions per episode, ground truth replan)" in result.stdout
    data = orjson.loads(invoke("stats", directory, "--format", "json", "-q").stdout)
    jsonschema.validate(data, load_schema("stats"))
    assert data["config"]["deletions"] == 2


def test_build_options_apply_to_r2r_input_only(house_k2):
    directory = house_k2()
    assert input_kind([str(house_k2.train)], house_k2.conn, deletions=2) == "r2r"
    with pytest.raises(ValueError, match="^--deletions applies to R2R input only; a dataset "
                                         "directory keeps the setting it was built with"):
        input_kind([str(directory)], deletions=2)
    with pytest.raises(ValueError, match="^--consecutive, --gt-policy apply to R2R input only"):
        input_kind([str(directory)], house_k2.conn, consecutive=True, gt_policy="replan")


# --- real data: a K = 2 build of val_seen, recounted from the split file and the graphs ---------


def thirds(n):
    """The thirds of each step of an n-viewpoint path: viewpoint i in floor((6i+3)/(2n))."""
    part = [(B, M, E)[(6 * i + 3) // (2 * n)] for i in range(n)]
    return [{part[t], part[t + 1]} for t in range(n - 1)]


def reaches(G, removed, sources, goal):
    """Whether ``goal`` is reachable from every one of ``sources`` in G without ``removed``."""
    view = nx.restricted_view(G, [], [e for u, v in removed for e in ((u, v), (v, u))])
    return all(nx.has_path(view, s, goal) for s in sources)


@pytest.fixture(scope="module")
def real_k2(real_data, tmp_path_factory):
    source = real_data / "R2R" / "R2R_val_seen.json"
    built = build_dataset(real_data / "connectivity", [parse_annotation_arg(str(source))],
                          tmp_path_factory.mktemp("stats-k2"), radius="none", deletions=2)
    stats = dataset_stats(built.directory, connectivity=real_data / "connectivity")
    return stats, built.directory, orjson.loads(source.read_bytes())


@pytest.mark.realdata
def test_real_k2_recount(real_k2, real_data):
    stats, directory, inputs = real_k2
    s = by_name(stats)["val_seen"]
    episodes = read_entries(directory / "R2R_val_seen.json")
    store = ConnectivityStore(real_data / "connectivity")

    # Algorithm 1 and the joint rule straight from the graphs (radius none: reachability only)
    deletable, qualifying, candidates = {}, {}, 0
    for entry in inputs:
        G, p = store.graph(entry["scan"]), entry["path"]
        steps = [t for t in range(len(p) - 1)
                 if reaches(G, [(p[t], p[t + 1])], [p[t]], p[-1])]
        pairs = list(combinations(steps, 2))
        candidates += len(pairs)
        ok = [c for c in pairs if reaches(G, [(p[t], p[t + 1]) for t in c], [p[t] for t in c],
                                          p[-1])]
        if ok:
            deletable[entry["path_id"]], qualifying[entry["path_id"]] = steps, ok
    # ... and the split file agrees: one episode per qualifying set, in order
    by_path = {}
    for e in episodes:
        by_path.setdefault(e["original_path_id"], []).append(tuple(e["perturbation"]["steps"]))
    assert by_path == qualifying

    t1 = s["table1"]
    assert t1["r2r"]["trajectories"] == len(inputs) == 340
    assert t1["r2r"]["steps"]["mean"] == pytest.approx(
        sum(len(e["path"]) for e in inputs) / len(inputs))
    # R2R rounds distance to 0.01 m; unperturbed paths are measured on the graph instead
    assert t1["r2r"]["distance"]["mean"] == pytest.approx(
        sum(e["distance"] for e in inputs) / len(inputs), abs=0.005)
    assert t1["pp_r2r"]["trajectories"] == len(qualifying)
    assert t1["pp_r2r"]["episodes"] == len(episodes) == sum(map(len, qualifying.values()))
    assert t1["pp_r2r"]["steps"]["mean"] == pytest.approx(
        sum(len(e["path"]) for e in episodes) / len(episodes))
    assert t1["pp_r2r"]["distance"]["mean"] == pytest.approx(
        sum(e["distance"] for e in episodes) / len(episodes))

    t2 = s["table2"]
    ks = [len(v) for v in deletable.values()]
    assert t2["deletable_steps"] == S(len(ks), pytest.approx(sum(ks) / len(ks)), min(ks),
                                      statistics.median(ks), max(ks))
    assert min(ks) >= 2
    n_sets = [len(v) for v in qualifying.values()]
    assert t2["sets"]["per_path"]["mean"] == pytest.approx(sum(n_sets) / len(n_sets))
    assert (t2["sets"]["per_path"]["min"], t2["sets"]["per_path"]["max"]) == \
        (min(n_sets), max(n_sets))
    assert t2["sets"]["histogram"] == [{"value": v, "count": n}
                                       for v, n in sorted(Counter(n_sets).items())]
    assert t2["sets"]["candidates"] == candidates
    assert t2["sets"]["rejected"]["count"] == candidates - len(episodes)
    assert sum(v["count"] for v in t2["sets"]["bins"].values()) == len(qualifying)

    t3 = s["table3"]
    hit = Counter()
    steps_hit = Counter()
    for e in episodes:
        th = thirds(len(e["original_path"]))
        for t in e["perturbation"]["steps"]:
            steps_hit.update(th[t])
    for pid, sets in qualifying.items():
        path = next(x["path"] for x in inputs if x["path_id"] == pid)
        th = thirds(len(path))
        hit.update(set().union(*(th[t] for c in sets for t in c)))
    assert {p: t3[p]["count"] for p in (B, M, E)} == {p: hit[p] for p in (B, M, E)}
    assert t3["deleted_steps"]["count"] == 2 * len(episodes)
    assert {p: t3["deleted_steps"][p]["count"] for p in (B, M, E)} == \
        {p: steps_hit[p] for p in (B, M, E)}

    d = s["detours"]
    detours = [x for e in episodes for x in e["perturbation"]["detours"]]
    assert d["detours"] == len(detours) and len(episodes) <= len(detours) <= 2 * len(episodes)
    assert d["detour_length"]["mean"] == pytest.approx(
        sum(x["length"] for x in detours) / len(detours))
    assert d["rejoin_at_next"]["count"] == sum(x["rejoin_index"] == x["step"] + 1
                                               for x in detours)
    assert d["rejoin_at_goal"]["count"] == sum(
        x["rejoin_index"] == len(e["original_path"]) - 1
        for e in episodes for x in e["perturbation"]["detours"])
    back = 0
    for e in episodes:  # the viewpoints the new path had left before each detour's start
        walked, pos = [], 0
        for x in e["perturbation"]["detours"]:
            walked += e["original_path"][pos:x["step"]]
            back += any(v in walked for v in x["path"][1:])
            walked += x["path"][:-1]
            pos = x["rejoin_index"]
    assert d["backtracking"]["count"] == back
    assert s["paths_skipped"]["no_deletion_set"] == t2["sets"]["paths_without_set"]


@pytest.mark.realdata
def test_real_k2_every_format(real_k2):
    stats, _, _ = real_k2
    s = by_name(stats)["val_seen"]
    md = md_tables(render(stats, "markdown", compare="paper"))
    sets = md["Table 2b. Qualifying deletion sets per perturbable path" + SETTING]
    assert sets[1][:3] == ["val_seen", str(s["table2"]["paths"]),
                           f"{s['table2']['sets']['per_path']['mean']:.2f} "
                           f"({s['table2']['sets']['per_path']['min']} / "
                           f"{s['table2']['sets']['per_path']['median']} / "
                           f"{s['table2']['sets']['per_path']['max']})"]
    paper1 = md["Table 1 beside the paper" + SETTING]
    assert [r[-1] for r in paper1[1:]] == ["yes", "yes", "yes"] + ["not comparable"] * 3
    rows = list(csv.DictReader(io.StringIO(render(stats, "csv", compare="paper"))))
    cell = {(r["table"], r["group"], r["metric"]): r for r in rows}
    assert float(cell["2", "val_seen", "sets.per_path.mean"]["value"]) == \
        s["table2"]["sets"]["per_path"]["mean"]
    assert cell["1", "val_seen", "r2r.trajectories"]["match"] == "true"
    assert cell["1", "val_seen", "pp_r2r.trajectories"]["match"] == ""
    assert len(check_latex(render(stats, "latex", compare="paper"))) == 9
    data = orjson.loads(render(stats, "json", compare="paper"))
    jsonschema.validate(data, load_schema("stats"))
    assert data["splits"][0]["table2"]["sets"] == s["table2"]["sets"]
    assert len(data["comparison"]) == len([p for p in PUBLISHED if p.split == "val_seen"])
    assert math.isclose(data["splits"][0]["detours"]["detours_per_episode"]["mean"],
                        data["splits"][0]["detours"]["detours"] / s["table1"]["pp_r2r"]["episodes"])


@pytest.mark.realdata
@pytest.mark.parametrize("policy", ["local-detour", "replan"])
def test_real_k2_other_policies(real_data, tmp_path, policy):
    source = real_data / "R2R" / "R2R_val_seen.json"
    built = build_dataset(real_data / "connectivity", [parse_annotation_arg(str(source))],
                          tmp_path, radius="none", deletions=2, gt_policy=policy)
    stats = dataset_stats(built.directory)
    jsonschema.validate(orjson.loads(render_json(stats, compare="paper")), load_schema("stats"))
    s = by_name(stats)["val_seen"]
    episodes = read_entries(built.directory / "R2R_val_seen.json")
    detours = [x for e in episodes for x in e["perturbation"]["detours"]]
    assert s["table1"]["pp_r2r"]["episodes"] == len(episodes)
    assert s["table1"]["pp_r2r"]["trajectories"] == len({e["original_path_id"] for e in episodes})
    assert s["detours"]["detours"] == len(detours)
    assert s["detours"]["detour_length"]["mean"] == pytest.approx(
        sum(x["length"] for x in detours) / len(detours))
    if policy == "replan":  # one detour, straight to the goal
        assert len(detours) == len(episodes)
        assert s["detours"]["rejoin_at_goal"]["pct"] == 100
    else:  # a detour for each deleted step, to its far end
        assert len(detours) == 2 * len(episodes)
        assert s["detours"]["rejoin_at_next"]["pct"] == 100


def test_cli_build_options_for_r2r_input(house_k2):
    directory = house_k2("replan")
    result = invoke("stats", house_k2.train, "--connectivity", house_k2.conn, "--radius", "none",
                    "-k", "2", "--gt-policy", "replan", "--format", "json", "-q")
    assert result.exit_code == 0, result.output
    data = orjson.loads(result.stdout)
    built = orjson.loads(invoke("stats", directory, "--format", "json", "-q").stdout)
    assert data["config"]["deletions"] == 2 and data["tables"] == built["tables"]
    bad = invoke("stats", directory, "-k", "2")
    assert bad.exit_code == 2 and "--deletions applies to R2R input only" in bad.output


def test_one_deletion_with_another_policy_says_so(house_k2):
    """K = 1 under replan: the same deletable steps as the paper's rejoin, other new paths."""
    stats = dataset_stats(house_k2("replan", k=1))
    paper = dataset_stats(house_k2(k=1))
    assert stats["config"] == {"radius": "none", "gt_policy": "replan"}
    assert "gt_policy" not in paper["config"]
    rows = {(r["table"], r["metric"]): r for r in compare_with_paper(stats)}
    assert rows["1", "pp_r2r.distance.mean"]["comparable"] is False
    assert rows["1", "pp_r2r.distance.mean"]["difference"] is None
    assert rows["1", "pp_r2r.trajectories"]["comparable"] is True
    assert all(r["comparable"] for (t, _), r in rows.items() if t in ("2", "3"))
    assert all("comparable" not in r for r in compare_with_paper(paper))
    text = render(stats, compare="paper")
    assert "### Table 1. R2R and PP-R2R: trajectories, steps and distance (ground truth replan)" in text
    assert "this dataset's is replan, so its PP-R2R steps and distance are not compared" in text
