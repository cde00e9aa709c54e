"""``pp_r2r.stats`` and ``pp-r2r stats``: Tables 1-3 and more, for one deleted edge per episode
(``K = 1``, the paper's) and for several (``K >= 2``), on hand-drawn scans and on real data.

Each test runs the one code path for every ``K``; where it is parametrised, every case's
expected numbers are worked out by hand on the house scan of ``conftest.py`` (unit edges):

    a --- b --- c --- d --- t
    |     |     |
    e --- f --- g

(c, d) and (d, t) are the only bridges, so a step is deletable exactly when its edge is not one
of them and the goal stays on v_t's side. Three sets of inputs (:data:`INPUTS`), built with
``radius none``:

``house`` (K = 1)
    train a-b-c-d (steps 0, 1 deletable), e-f-g (0, 1), d-t (a bridge); val_seen f-b-c (0, 1).
``thirds`` (K = 1)
    :data:`THIRDS_PATHS` for Tables 2 and 3, and a test split of one viewpoint.
``pairs`` (K = 2, also K = 1 and 3)
    the six train paths of :data:`PATHS`:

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

So 6 candidate sets, 2 rejected by the joint rule; 3 perturbable paths (P1, P2, P4); P5 and P6
have deletable steps but no qualifying set (``no_deletion_set``), P3 none
(``no_deletable_step``). Ground truths with K = 2 (the graph without both edges of the set;
``d`` = detour ``step -> rejoin index``):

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

import copy
import csv
import gzip
import io
import math
import re
import statistics
from collections import Counter
from itertools import combinations

import jsonschema
import networkx as nx
import orjson
import pytest
from click.testing import CliRunner

from pp_r2r.builder import build_dataset
from pp_r2r.cli import cli
from pp_r2r.cli.stats import r2r_stats
from pp_r2r.core.entry import cuts_of
from pp_r2r.core.paper import PUBLISHED
from pp_r2r.errors import ConnectivityError, InputError, OutputError
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.jsonio import read_entries, write_atomic
from pp_r2r.io.schemas import load_schema
from pp_r2r.stats.compare import fixed
from pp_r2r.stats import (
    CSV_COLUMNS,
    DETOURS_DEFINITION_MULTI,
    FOUND_PARTITION_DEFINITION,
    SET_BINS,
    SETS_DEFINITION,
    TABLE3_DEFINITION,
    TABLE3_DEFINITION_MULTI,
    compare_with_paper,
    dataset_stats,
    deletable_bin,
    deletion_setting,
    display_tables,
    found_step_parts,
    input_kind,
    render,
    render_csv,
    render_json,
    render_latex,
    render_markdown,
    select,
    set_bin,
    share,
    step_thirds,
    summary,
    viewpoint_thirds,
)

from conftest import HOUSE, HOUSE_EDGES, house_entry, sources, write_json, write_scan

B, M, E = "beginning", "middle", "end"

# Paths for Tables 2 and 3 (K = 1): deletable steps (by the bridge rule) and thirds, by hand.
THIRDS_PATHS = [
    # n=4, thirds of viewpoints B|M M|E; steps 0, 1 deletable -> {B, M}; k=2
    ["a", "b", "c", "d"],
    # n=7, B B|M M M|E E; steps 0-4 deletable, step 4 (g, c) touches E -> {B, M, E}; k=5
    ["e", "a", "b", "f", "g", "c", "d"],
    # n=5, B B|M|E E; steps 0, 1 -> {B, M}; k=2
    ["f", "g", "c", "d", "t"],
    # n=6, B B|M M|E E; steps 0-3, step 3 (b, c) touches E -> {B, M, E}; k=4
    ["a", "e", "f", "b", "c", "d"],
    # n=4; steps 0, 1, 2, step 2 (g, c) touches E -> {B, M, E}; k=3
    ["e", "f", "g", "c"],
    # n=2, a bridge: not perturbable
    ["d", "t"],
    # n=7; steps 0-3 (4, 5 are bridges) -> {B, M}; k=4
    ["a", "e", "f", "g", "c", "d", "t"],
    # n=5; steps 0, 1 bridges, steps 2, 3 -> {M, E}, no beginning; k=2
    ["t", "d", "c", "b", "a"],
]

PATHS = [
    ["a", "b", "c", "d"],       # P1
    ["a", "b", "f"],            # P2
    ["d", "t"],                 # P3
    ["e", "a", "b", "c"],       # P4
    ["f", "g", "c", "d"],       # P5
    ["b", "c", "d", "t"],       # P6
]

INPUTS = {
    "house": {"train": [house_entry(1, ["a", "b", "c", "d"]),
                        house_entry(2, ["e", "f", "g"], extra_field={"kept": [1, 2]}),
                        house_entry(3, ["d", "t"])],
              "val_seen": [house_entry(7, ["f", "b", "c"])]},
    "thirds": {"train": [house_entry(i, p) for i, p in enumerate(THIRDS_PATHS, 1)],
               "test": [house_entry(99, ["a"])]},
    "pairs": {"train": [house_entry(i, p) for i, p in enumerate(PATHS, 1)]},
}
"""The R2R-format splits of each set of inputs (see the module)."""


def S(count, mean, lo, med, hi):
    return {"count": count, "mean": mean, "min": lo, "median": med, "max": hi}


def H(**counts):
    """A histogram from ``v1=3, v2=1`` (value 1 three times, 2 once)."""
    return [{"value": int(k[1:]), "count": n}
            for k, n in sorted(counts.items(), key=lambda kv: int(kv[0][1:]))]


def pct(count, total):
    return {"count": count, "pct": pytest.approx(100 * count / total)}


@pytest.fixture
def house(tmp_path):
    """``house(inputs, k=1, policy="rejoin", consecutive=False)``: the dataset directory of a
    radius-none build of :data:`INPUTS` ``[inputs]`` (each built once); ``house.conn`` is the
    connectivity folder, ``house.files(inputs)`` the R2R files."""
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    built: dict = {}

    def files(inputs):
        return [write_json(tmp_path / inputs / f"R2R_{split}.json", entries)
                for split, entries in INPUTS[inputs].items()]

    def build(inputs="house", k=1, policy="rejoin", consecutive=False):
        key = (inputs, k, policy, consecutive)
        if key not in built:
            built[key] = build_dataset(
                conn, sources(files(inputs)), tmp_path / "out-{}-{}-{}-{}".format(*key),
                radius="none", deletions=k, consecutive=consecutive, gt_policy=policy,
            ).directory
        return built[key]

    build.conn, build.files = conn, files
    return build


def by_name(stats):
    return {s["name"]: s for s in stats["splits"]}


def rewrite(path, change):
    data = orjson.loads(path.read_bytes())
    change(data)
    path.write_bytes(orjson.dumps(data))


# --- definitions --------------------------------------------------------------------------------


def test_summary_share_and_bins():
    assert summary([4, 2, 9]) == S(3, 5.0, 2, 4, 9)
    assert summary([1.5, 2.5]) == S(2, 2.0, 1.5, 2.0, 2.5)
    assert share(2, 3)["pct"] == pytest.approx(200 / 3)
    assert [deletable_bin(k) for k in range(1, 8)] == ["1-2"] * 2 + ["3-4"] * 2 + ["5+"] * 3
    with pytest.raises(ValueError):
        deletable_bin(0)
    assert [set_bin(n) for n in (1, 2, 3, 4, 7, 8, 15, 16, 100)] == [
        "1", "2-3", "2-3", "4-7", "4-7", "8-15", "8-15", "16+", "16+"]
    assert SET_BINS == ("1", "2-3", "4-7", "8-15", "16+")
    with pytest.raises(ValueError):
        set_bin(0)


@pytest.mark.parametrize("n, thirds", [
    (4, [B, M, M, E]),
    (5, [B, B, M, E, E]),
    (6, [B, B, M, M, E, E]),  # the paper's footnote: nodes 1-2, 3-4, 5-6
    (7, [B, B, M, M, M, E, E]),
])
def test_viewpoint_thirds(n, thirds):
    assert viewpoint_thirds(n) == thirds


@pytest.mark.parametrize("n, steps", [
    (4, [(B, M), (M,), (M, E)]),
    (5, [(B,), (B, M), (M, E), (E,)]),
    (6, [(B,), (B, M), (M,), (M, E), (E,)]),
    (7, [(B,), (B, M), (M,), (M,), (M, E), (E,)]),
])
def test_step_thirds(n, steps):
    assert step_thirds(n) == steps


@pytest.mark.parametrize("n", range(1, 41))
def test_thirds_are_contiguous_and_mirror_symmetric(n):
    parts = viewpoint_thirds(n)
    assert parts == sorted(parts, key=[B, M, E].index)
    mirror = {B: E, M: M, E: B}
    assert parts[::-1] == [mirror[p] for p in parts]
    if n >= 3:  # every third holds a viewpoint and a step
        assert set(parts) == {B, M, E}
        assert set().union(*step_thirds(n)) == {B, M, E}


@pytest.mark.parametrize("n, parts", [
    # viewpoints B B | M M (4: 2-2-0): steps 0, 1 start in B, step 2 has both ends in M
    (4, [(B,), (B,), (M,)]),
    # B | M M M | E (1-3-1)
    (5, [(B,), (M,), (M,), (E,)]),
    # B B | M M | E E (2-2-2): step 1 starts in B and ends in M, step 3 ends in E
    (6, [(B,), (B,), (M,), (E,), (E,)]),
    # B B | M M | E E E (2-2-3)
    (7, [(B,), (B,), (M,), (E,), (E,), (E,)]),
    (3, None), (8, None),  # lengths the partition does not cover
])
def test_found_step_parts(n, parts):
    assert found_step_parts(n) == parts


def test_no_count_of_table_1s_val_paths_gives_the_published_table_3():
    """Issue 17, point 11: 84.73, 81.44, 94.90 are not k/335 (nor val_unseen's k/769) at the
    paper's precision, for any k; with 334 and 768 each is."""
    for split, total in (("val_seen", 335), ("val_unseen", 769)):
        published = {p.text for p in PUBLISHED if p.table == "3" and p.split == split}
        assert not published & {f"{100 * k / total:.2f}" for k in range(total + 1)}
        assert published <= {f"{100 * k / (total - 1):.2f}" for k in range(total)} | {"94.90",
                                                                                     "89.46"}


# --- Tables 1-3 and the detours, by hand, for every K ---------------------------------------------


TABLE1 = {
    ("house", 1): {
        # train: a-b-c-d, e-f-g, d-t (4, 3, 2 viewpoints; 3, 2, 1 m); 4 episodes of 6, 6, 5, 5
        # viewpoints and 5, 5, 4, 4 m (a-e-f-b-c-d, a-b-f-g-c-d, e-a-b-f-g, e-f-b-c-g)
        "train": {"r2r": {"trajectories": 3, "steps": S(3, 3.0, 2, 3, 4),
                          "distance": S(3, 2.0, 1.0, 2.0, 3.0)},
                  "pp_r2r": {"trajectories": 2, "episodes": 4, "steps": S(4, 5.5, 5, 5.5, 6),
                             "distance": S(4, 4.5, 4.0, 4.5, 5.0)}},
        # val_seen: f-b-c gives f-g-c (3 viewpoints, 2 m) and f-b-f-g-c (5, 4 m)
        "val_seen": {"r2r": {"trajectories": 1, "steps": S(1, 3.0, 3, 3, 3),
                             "distance": S(1, 2.0, 2.0, 2.0, 2.0)},
                     "pp_r2r": {"trajectories": 1, "episodes": 2, "steps": S(2, 4.0, 3, 4, 5),
                                "distance": S(2, 3.0, 2.0, 3.0, 4.0)}},
    },
    ("pairs", 2): {
        # R2R: 4, 3, 2, 4, 4, 4 viewpoints (21 / 6 = 3.5) and 3, 2, 1, 3, 3, 3 m (15 / 6 = 2.5);
        # PP-R2R: P1, P2, P4; episodes of 8, 3, 6, 8 viewpoints (25 / 4) and 7, 2, 5, 7 m
        "train": {"r2r": {"trajectories": 6, "steps": S(6, 3.5, 2, 4, 4),
                          "distance": S(6, 2.5, 1.0, 3.0, 3.0)},
                  "pp_r2r": {"trajectories": 3, "episodes": 4, "steps": S(4, 6.25, 3, 7, 8),
                             "distance": S(4, 5.25, 2.0, 6.0, 7.0)}},
    },
}


@pytest.mark.parametrize("inputs, k", list(TABLE1))
def test_table1(house, inputs, k):
    stats = dataset_stats(house(inputs, k), connectivity=house.conn)
    assert {name: s["table1"] for name, s in by_name(stats).items()} == TABLE1[inputs, k]
    assert stats["notes"] == []


@pytest.mark.parametrize("inputs, k, unknown, known", [
    ("house", 1, "train 1 of 3", ["val_seen"]),   # d-t has no episode
    ("pairs", 2, "train 3 of 6", []),             # P3, P5 and P6 have none
])
def test_r2r_distance_needs_the_graph_for_unperturbed_paths(house, inputs, k, unknown, known):
    stats = dataset_stats(house(inputs, k))
    s = by_name(stats)
    assert s["train"]["table1"]["r2r"]["distance"] is None
    for name in known:
        assert s[name]["table1"]["r2r"]["distance"] == TABLE1[inputs, k][name]["r2r"]["distance"]
    assert stats["notes"] == [{"table": "1", "text": (
        f"R2R distance unknown where paths were not perturbed ({unknown} paths): the dataset "
        "does not hold their length - pass --connectivity DIR to measure them on the graph")}]
    assert select(stats, "2")["notes"] == []


def test_connectivity_must_be_the_one_built_from(house, tmp_path):
    other = tmp_path / "other"
    write_scan(other, "house", {**HOUSE, "t": (5, 0)}, HOUSE_EDGES)  # t moved: different bytes
    with pytest.raises(ConnectivityError, match=r"other/house_connectivity.json: differs from "
                       r"the connectivity file the dataset was built with \(SHA-256 "):
        dataset_stats(house(), connectivity=other)


TABLE2 = {
    # k = 2, 5, 2, 4, 3, 4, 2 over the 7 perturbable paths
    ("thirds", 1): {
        "paths": 7, "deletable_steps": S(7, pytest.approx(22 / 7), 2, 3, 5),
        "histogram": H(v2=3, v3=1, v4=2, v5=1),
        "bins": {"1-2": pct(3, 7), "3-4": pct(3, 7), "5+": pct(1, 7)},
    },
    # deletable steps of the perturbable paths: P1 2, P2 2, P4 3; qualifying sets: P1 1, P2 1,
    # P4 2; candidates P1 1 + P2 1 + P4 3 + P5 1 + P6 0 = 6, of which P4 (0,1) and P5 (0,1)
    # are rejected; P5 and P6 have no qualifying set
    ("pairs", 2): {
        "paths": 3, "deletable_steps": S(3, pytest.approx(7 / 3), 2, 2, 3),
        "histogram": H(v2=2, v3=1),
        "bins": {"1-2": pct(2, 3), "3-4": pct(1, 3), "5+": pct(0, 3)},
        "sets": {
            "per_path": S(3, pytest.approx(4 / 3), 1, 1, 2),
            "histogram": H(v1=2, v2=1),
            "bins": {"1": pct(2, 3), "2-3": pct(1, 3), "4-7": pct(0, 3), "8-15": pct(0, 3),
                     "16+": pct(0, 3)},
            "candidates": 6,
            "rejected": pct(2, 6),
            "rejected_by_reason": {"goal_unreachable": 2},
            "paths_without_set": 2,
        },
    },
}


@pytest.mark.parametrize("inputs, k", list(TABLE2))
def test_table2(house, inputs, k):
    assert by_name(dataset_stats(house(inputs, k)))["train"]["table2"] == TABLE2[inputs, k]


TABLE3 = {
    # beginning: all but t-d-c-b-a; middle: all 7; end: paths 2, 4, 5 and 8. By the partition
    # found by search (steps counting for B / M / E: n=4 [B, B, M], n=5 [B, M, M, E], n=6
    # [B, B, M, E, E], n=7 [B, B, M, E, E, E]), all 7 paths of 4-7 viewpoints: a-b-c-d {B},
    # e-a-b-f-g-c-d {B, M, E}, f-g-c-d-t {B, M}, a-e-f-b-c-d {B, M, E}, e-f-g-c {B, M},
    # a-e-f-g-c-d-t {B, M, E}, t-d-c-b-a {M, E}
    ("thirds", 1): {"paths": 7, B: pct(6, 7), M: pct(7, 7), E: pct(4, 7),
                    "found_partition": {"paths": 7, B: 6, M: 6, E: 4}},
    # step thirds: 4 viewpoints [(B, M), (M,), (M, E)], 3 viewpoints [(B, M), (M, E)]. Deleted
    # steps per path: P1 {0, 1} -> B, M; P2 {0, 1} -> B, M, E; P4 {0, 1, 2} -> B, M, E. Every
    # deleted step of the 4 episodes: P1 0 (B M), 1 (M); P2 0 (B M), 1 (M E); P4 (0,2): 0 (B M),
    # 2 (M E); P4 (1,2): 1 (M), 2 (M E) -> 8 steps, B 3, M 8, E 3
    # By the partition found by search: P2 (3 viewpoints) is not covered; P1 {0, 1} -> B;
    # P4 {0, 1, 2} -> B, M
    ("pairs", 2): {"paths": 3, B: pct(3, 3), M: pct(3, 3), E: pct(2, 3),
                   "deleted_steps": {"count": 8, B: pct(3, 8), M: pct(8, 8), E: pct(3, 8)},
                   "found_partition": {"paths": 2, B: 2, M: 1, E: 0}},
}


@pytest.mark.parametrize("inputs, k", list(TABLE3))
def test_table3(house, inputs, k):
    assert by_name(dataset_stats(house(inputs, k)))["train"]["table3"] == TABLE3[inputs, k]


def test_single_viewpoint_split(house):
    s = by_name(dataset_stats(house("thirds"), connectivity=house.conn))["test"]
    assert s["table1"]["r2r"] == {"trajectories": 1, "steps": S(1, 1.0, 1, 1, 1),
                                  "distance": S(1, 0.0, 0.0, 0.0, 0.0)}
    assert s["table1"]["pp_r2r"]["episodes"] == 0
    assert s["table2"]["bins"]["1-2"] == {"count": 0, "pct": None}
    assert s["table3"][B] == {"count": 0, "pct": None}
    assert s["paths_skipped"] == {"single_viewpoint": 1}


DETOURS = {
    ("house", 1, "rejoin"): {
        # train: every episode has 2 extra viewpoints and 2 extra metres, rejoins at v_{t+1};
        # only e-f-b-c-g (step 1 of e-f-g) rejoins at the goal; none backtracks
        "train": {
            "episodes": 4,
            "extra_steps": S(4, 2.0, 2, 2, 2), "extra_steps_histogram": H(v2=4),
            "extra_metres": S(4, 2.0, 2.0, 2.0, 2.0),
            "rejoin_offset": S(4, 1.0, 1, 1, 1), "rejoin_offset_histogram": H(v1=4),
            "rejoin_at_next": pct(4, 4), "rejoin_at_goal": pct(1, 4),
            "backtracking": pct(0, 4),
        },
        # val_seen: f-g-c skips b (offset 2, nothing extra); f-b-f-g-c goes back through f
        "val_seen": {
            "episodes": 2,
            "extra_steps": S(2, 1.0, 0, 1, 2), "extra_steps_histogram": H(v0=1, v2=1),
            "extra_metres": S(2, 1.0, 0.0, 1.0, 2.0),
            "rejoin_offset": S(2, 1.5, 1, 1.5, 2), "rejoin_offset_histogram": H(v1=1, v2=1),
            "rejoin_at_next": pct(1, 2), "rejoin_at_goal": pct(2, 2),
            "backtracking": pct(1, 2),
        },
    },
    ("pairs", 2, "rejoin"): {"train": {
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
    }},
    ("pairs", 2, "local-detour"): {"train": {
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
    }},
    ("pairs", 2, "replan"): {"train": {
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
    }},
}

PP_R2R = {  # Table 1's PP-R2R of the pairs with K = 2, per policy
    # episodes 8, 3, 6, 8 viewpoints, 7, 2, 5, 7 m (originals 4, 3, 4, 4 and 3, 2, 3, 3)
    "rejoin": {"trajectories": 3, "episodes": 4, "steps": S(4, 6.25, 3, 7, 8),
               "distance": S(4, 5.25, 2.0, 6.0, 7.0)},
    # 8, 9, 8, 8 viewpoints; 7, 8, 7, 7 m
    "local-detour": {"trajectories": 3, "episodes": 4, "steps": S(4, 8.25, 8, 8, 9),
                     "distance": S(4, 7.25, 7.0, 7.0, 8.0)},
    # 6, 3, 4, 6 viewpoints; 5, 2, 3, 5 m; one detour each, to the goal
    "replan": {"trajectories": 3, "episodes": 4, "steps": S(4, 4.75, 3, 5, 6),
               "distance": S(4, 3.75, 2.0, 4.0, 5.0)},
}


@pytest.mark.parametrize("inputs, k, policy", list(DETOURS))
def test_detours(house, inputs, k, policy):
    stats = dataset_stats(house(inputs, k, policy), connectivity=house.conn)
    assert {name: s["detours"] for name, s in by_name(stats).items()} == \
        DETOURS[inputs, k, policy]
    if k > 1:
        assert by_name(stats)["train"]["table1"]["pp_r2r"] == PP_R2R[policy]


@pytest.mark.parametrize("k", [1, 2])
@pytest.mark.parametrize("policy", ["local-detour", "replan"])
def test_tables_2_and_3_do_not_depend_on_the_policy(house, k, policy):
    s, rejoin = (by_name(dataset_stats(house("pairs", k, q)))["train"] for q in (policy, "rejoin"))
    assert (s["table2"], s["table3"]) == (rejoin["table2"], rejoin["table3"])
    assert s["table1"]["r2r"] == rejoin["table1"]["r2r"]


@pytest.mark.parametrize("policy", list(PP_R2R))
def test_every_policy_with_two_deletions(house, policy):
    stats = dataset_stats(house("pairs", 2, policy), connectivity=house.conn)
    assert stats["config"] == {"radius": "none", "deletions": 2, "consecutive": False,
                               "gt_policy": policy}
    assert stats["definitions"] == {"table2": SETS_DEFINITION, "table3": TABLE3_DEFINITION_MULTI,
                                    "detours": DETOURS_DEFINITION_MULTI,
                                    "table3.found_partition": FOUND_PARTITION_DEFINITION}
    s = by_name(stats)["train"]
    assert s["paths_skipped"] == {"no_deletable_step": 1, "no_deletion_set": 2}
    assert stats["scans"] == [{"scan": "house", "splits": ["train"], "num_input_paths": 6,
                               "num_perturbable_paths": 3, "num_episodes": 4, "radius": None}]


def test_one_deletion_has_the_papers_sections_only(house):
    stats = dataset_stats(house("pairs", 1))
    assert stats["config"] == {"radius": "none"}
    assert stats["definitions"] == {"table3": TABLE3_DEFINITION,
                                    "table3.found_partition": FOUND_PARTITION_DEFINITION}
    s = by_name(stats)["train"]
    assert "sets" not in s["table2"] and "deleted_steps" not in s["table3"]
    assert not {"detours", "detours_per_episode", "detour_length"} & set(s["detours"])
    # one episode per deletable step: P1 2, P2 2, P4 3, P5 2, P6 1 (P3 a bridge)
    assert s["table1"]["pp_r2r"]["episodes"] == 10
    assert s["table2"]["paths"] == 5 and s["paths_skipped"] == {"no_deletable_step": 1}


def test_consecutive(house):
    stats = dataset_stats(house("pairs", 2, consecutive=True))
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


def test_three_deletions(house):
    # K = 3: only P4 has three deletable steps, and {0, 1, 2} cuts both of a's edges: rejected.
    # P1, P2, P5 (two deletable steps), P4 (its only set rejected) and P6 (one) have deletable
    # steps but no set of three: no episode at all
    stats = dataset_stats(house("pairs", 3))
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
    assert md_tables(render(stats, table="3"))[
        "Table 3. Perturbable paths with a deleted step in each third (K = 3 deletions per "
        "episode, ground truth rejoin)"][1][:5] == ["train", "0", "n/a", "n/a", "n/a"]


def test_scans_and_radius(house, house_inputs):
    stats = dataset_stats(house(), connectivity=house.conn)
    assert stats["scans"] == [{
        "scan": "house", "splits": ["train", "val_seen"], "num_input_paths": 4,
        "num_perturbable_paths": 3, "num_episodes": 6, "radius": None}]
    assert stats["radius"] is None and stats["config"] == {"radius": "none"}
    conn, files = house_inputs
    # mean edge length 1 m: other neighbours of v_t are sqrt(2) or 2 m from v_{t+1}, never < 1
    mean = r2r_stats(conn, sources(files))
    assert mean["scans"][0]["radius"] == 1.0 and mean["scans"][0]["num_episodes"] == 0
    assert mean["radius"] == S(1, 1.0, 1.0, 1.0, 1.0)
    # 1.5 m admits the sqrt(2) neighbours: every reachable step passes, as with none
    wide = r2r_stats(conn, sources(files), radius=1.5)
    assert wide["scans"][0]["radius"] == 1.5 and wide["scans"][0]["num_episodes"] == 6


def strip(stats, *keys):
    return {k: v for k, v in stats.items() if k not in keys}


@pytest.mark.parametrize("inputs, k, policy", [("house", 1, "rejoin"), ("pairs", 2, "replan")])
def test_r2r_input_gives_the_dataset_numbers(house, inputs, k, policy):
    direct = r2r_stats(house.conn, sources(house.files(inputs)), radius="none", deletions=k,
                       gt_policy=policy)
    built = dataset_stats(house(inputs, k, policy), connectivity=house.conn)
    assert direct["source"] == {"kind": "r2r", "annotations": built["source"]["annotations"]}
    assert built["source"]["kind"] == "dataset"
    assert strip(direct, "source") == strip(built, "source")


@pytest.mark.parametrize("inputs, k, gz", [("house", 1, True), ("pairs", 2, False)])
def test_any_container_and_id_scheme(house, tmp_path, inputs, k, gz):
    # the same train paths as JSON Lines (gzipped or not), keyed by string instr_ids: same numbers
    lines = b"".join(orjson.dumps({**e, "instr_id": f"{e.pop('path_id')}_0"}) + b"\n"
                     for e in copy.deepcopy(INPUTS[inputs]["train"]))
    train = tmp_path / "jsonl" / ("R2R_train.jsonl.gz" if gz else "R2R_train.jsonl")
    train.parent.mkdir()
    train.write_bytes(gzip.compress(lines) if gz else lines)
    built = build_dataset(house.conn, sources([train]), tmp_path / "jsonl" / "out",
                          radius="none", deletions=k, id_field="instr_id")
    got = by_name(dataset_stats(built.directory, connectivity=house.conn))["train"]
    want = by_name(dataset_stats(house(inputs, k), connectivity=house.conn))["train"]
    assert got["file"] == train.name
    assert strip(got, "file") == strip(want, "file")


def test_input_kind(house):
    directory, files = house(), house.files("house")
    assert input_kind([str(directory)]) == "dataset"
    assert input_kind([str(directory)], house.conn) == "dataset"
    assert input_kind([str(files[0])], house.conn) == "r2r"
    assert input_kind([str(files[0])], house.conn, deletions=2) == "r2r"
    with pytest.raises(ValueError, match="--radius applies to R2R input only"):
        input_kind([str(directory)], None, "none")
    with pytest.raises(ValueError, match="need --connectivity"):
        input_kind([str(f) for f in files])
    with pytest.raises(ValueError, match="^--deletions applies to R2R input only; a dataset "
                                         "directory keeps the setting it was built with"):
        input_kind([str(directory)], deletions=2)
    with pytest.raises(ValueError, match="^--consecutive, --gt-policy apply to R2R input only"):
        input_kind([str(directory)], house.conn, consecutive=True, gt_policy="replan")


# --- comparison with the paper -------------------------------------------------------------------


@pytest.mark.parametrize("inputs, k, n_rows, first", [
    # 6 + 6 + 3 published cells per paper split, and Table 3's 3 again by the partition found by
    # search; val_unseen is not in this dataset
    ("house", 1, 2 * 18, {"table": "1", "split": "train", "metric": "r2r.trajectories",
                          "computed": 3, "published": 4675, "decimals": 0, "difference": -4672,
                          "match": False}),
    # train only: its 18 cells; only Table 1's R2R cells mean the same for K = 2
    ("pairs", 2, 18, {"table": "1", "split": "train", "metric": "r2r.trajectories",
                      "computed": 6, "published": 4675, "decimals": 0, "difference": -4669,
                      "match": False, "comparable": True}),
])
def test_compare_with_paper(house, inputs, k, n_rows, first):
    stats = dataset_stats(house(inputs, k), connectivity=house.conn)
    rows = compare_with_paper(stats)
    assert len(rows) == n_rows and rows[0] == first
    assert {r["split"] for r in rows} == set(INPUTS[inputs])


def test_compare_rounds_as_the_paper(house):
    stats = dataset_stats(house(), connectivity=house.conn)
    tweaked = copy.deepcopy(stats)
    steps = by_name(tweaked)["train"]["table1"]["r2r"]["steps"]
    steps["mean"] = 5.96  # prints as the paper's 6.0
    row = next(r for r in compare_with_paper(tweaked) if r["metric"] == "r2r.steps.mean")
    assert row["match"] is True and row["difference"] == pytest.approx(-0.04)
    steps["mean"] = 6.06  # prints as 6.1
    row = next(r for r in compare_with_paper(tweaked) if r["metric"] == "r2r.steps.mean")
    assert row["match"] is False
    assert all("comparable" not in r for r in compare_with_paper(stats))


def test_compare_by_the_partition_found_by_search(house):
    stats = dataset_stats(house(), connectivity=house.conn)
    # train a-b-c-d (steps 0, 1 deletable) counts for the beginning; e-f-g, f-b-c: 3 viewpoints
    assert by_name(stats)["train"]["table3"]["found_partition"] == {"paths": 1, B: 1, M: 0,
                                                                   E: 0}
    assert by_name(stats)["val_seen"]["table3"]["found_partition"] == {"paths": 0, B: 0, M: 0,
                                                                      E: 0}
    found = [r for r in compare_with_paper(stats) if r["metric"].startswith("found_partition.")]
    assert [(r["split"], r["metric"]) for r in found] == [
        (split, f"found_partition.{p}.pct") for split in ("train", "val_seen") for p in (B, M, E)]
    assert found[0] == {"table": "3", "split": "train", "metric": "found_partition.beginning.pct",
                        "computed": 100 / 4623, "published": 85.59, "decimals": 2,
                        "difference": 100 / 4623 - 85.59, "match": False, "count": 1,
                        "denominator": 4623}
    assert found[3]["denominator"] == 334 and found[3]["computed"] == 0
    cell = {(r["table"], r["group"], r["metric"]): r
            for r in csv.DictReader(io.StringIO(render_csv(stats, compare="paper")))}
    assert cell["3", "train", "found_partition.beginning"]["value"] == "1"
    row = cell["3", "train", "found_partition.beginning.pct"]
    assert (float(row["value"]), row["published"], row["match"]) == (100 / 4623, "85.59", "false")
    assert [key for key in cell if key[2] == "found_partition.beginning.pct"] == [
        ("3", "train", "found_partition.beginning.pct"),
        ("3", "val_seen", "found_partition.beginning.pct")]
    # K >= 2: counted over the deleted steps, and not comparable
    k2 = compare_with_paper(dataset_stats(house("pairs", 2)))
    assert {r["comparable"] for r in k2 if r["metric"].startswith("found_partition.")} == {False}


def test_compare_paper_ends_with_how_many_cells_agree(house):
    stats = dataset_stats(house(), connectivity=house.conn)
    text = render(stats, compare="paper")
    assert text.endswith("\nAs pinned, 0 of 30 cells agree; Table 3 by the partition found by "
                         "search: 0 of 6 cells agree.\n")
    assert "how the partition was found: docs/stats.md." in text
    assert render(stats, compare="paper", table="2").endswith(
        "\nAs pinned, 0 of 12 cells agree.\n")
    assert [t.key for t in display_tables(stats, "3", "paper")] == [
        "3", "3-paper", "3-found-paper", "paper"]
    assert [t.key for t in display_tables(stats, "detours", "paper")] == ["detours"]
    # K = 2: only Table 1's R2R cells are compared (3 of them here, none equal)
    k2 = render(dataset_stats(house("pairs", 2), connectivity=house.conn), compare="paper")
    assert k2.endswith("\nAs pinned, 0 of 3 cells agree; Table 3 by the partition found by "
                       "search: 0 of 0 cells agree.\n")


def test_compare_paper_marks_k1_figures_not_comparable(house):
    stats = dataset_stats(house("pairs", 2), connectivity=house.conn)
    rows = compare_with_paper(stats)
    comparable = [r for r in rows if r["comparable"]]
    assert [r["metric"] for r in comparable] == ["r2r.trajectories", "r2r.steps.mean",
                                                 "r2r.distance.mean"]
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


def test_one_deletion_with_another_policy_says_so(house):
    """K = 1 under replan: the same deletable steps as the paper's rejoin, other new paths."""
    stats = dataset_stats(house("pairs", 1, "replan"))
    paper = dataset_stats(house("pairs", 1))
    assert stats["config"] == {"radius": "none", "gt_policy": "replan"}
    assert "gt_policy" not in paper["config"]
    rows = {(r["table"], r["metric"]): r for r in compare_with_paper(stats)}
    assert rows["1", "pp_r2r.distance.mean"]["comparable"] is False
    assert rows["1", "pp_r2r.distance.mean"]["difference"] is None
    assert rows["1", "pp_r2r.trajectories"]["comparable"] is True
    assert all(r["comparable"] for (t, _), r in rows.items() if t in ("2", "3"))
    assert all("comparable" not in r for r in compare_with_paper(paper))
    text = render(stats, compare="paper")
    assert ("### Table 1. R2R and PP-R2R: trajectories, steps and distance (ground truth "
            "replan)") in text
    assert "this dataset's is replan, so its PP-R2R steps and distance are not compared" in text


MEAN_NOTE = (
    "The published counts are those of a build with --radius none, which reproduces Tables 1 "
    "and 2; this dataset was built with --radius mean, so its perturbable paths, episodes and "
    "Tables 2 and 3 are not the paper's (build with --radius none to compare them).")


def test_compare_paper_on_another_radius_says_the_counts_are_radius_none(house, tmp_path):
    """Issue 17, point 1: a note on stderr and in the output, once, on the first comparison."""
    directory = build_dataset(house.conn, sources(house.files("house")), tmp_path / "mean",
                              radius="mean").directory
    result = invoke("stats", directory, "--connectivity", house.conn, "--compare", "paper")
    assert result.exit_code == 0, result.output
    assert result.stderr == f"Note: {MEAN_NOTE}\n"
    tables = display_tables(dataset_stats(directory, connectivity=house.conn), compare="paper")
    assert [t.key for t in tables if MEAN_NOTE in t.notes] == ["1-paper"]
    assert result.stdout.count(MEAN_NOTE) == 1
    for table, first in (("all", "1"), ("3", "3")):
        data = orjson.loads(invoke("stats", directory, "--format", "json", "--compare", "paper",
                                   "--table", table, "-q").stdout)
        assert {"table": first, "text": MEAN_NOTE} in data["notes"]
        jsonschema.validate(data, load_schema("stats"))
    latex = invoke("stats", directory, "--format", "latex", "--compare", "paper").stdout
    assert f"% {MEAN_NOTE}" in latex
    # without --compare, and for a radius-none build, no such note
    assert MEAN_NOTE not in invoke("stats", directory, "--connectivity", house.conn).output
    plain = invoke("stats", house(), "--connectivity", house.conn, "--compare", "paper")
    assert "The published counts are those" not in plain.output and plain.stderr == ""


def test_published_values_are_the_papers():
    cells = {(p.table, p.split, p.metric): p.text for p in PUBLISHED}
    assert cells["1", "val_seen", "pp_r2r.distance.mean"] == "14.6"
    assert cells["2", "val_unseen", "bins.5+.pct"] == "31.47"
    assert cells["3", "train", "end.pct"] == "91.97"
    assert len(cells) == 3 * (6 + 6 + 3)


# --- formats -------------------------------------------------------------------------------------

SETTING = " (K = 2 deletions per episode, ground truth rejoin)"


def md_tables(text):
    """``{title: [rows of cells]}`` of a Markdown text, checking the pipe-table structure: a
    rule of dashes (``:`` last where a column is right-aligned) and columns that line up (every
    line of a table as long as the others, its pipes at the same places)."""
    out, title, rows, lines = {}, None, None, []
    for line in text.splitlines() + [""]:
        if line.startswith("### "):
            title, rows, lines = line[4:], [], []
        elif line.startswith("|"):
            assert line.endswith(" |")
            rows.append([c.strip() for c in line[1:-1].split(" | ")])
            lines.append(line)
        elif rows:
            header, rule, *body = rows
            assert all(re.fullmatch(r"-{3,}:?", c) for c in rule) and len(rule) == len(header)
            assert all(len(r) == len(header) for r in body)
            pipes = {tuple(m.start() for m in re.finditer(r"(?<!\\)\|", ln)) for ln in lines}
            assert len(pipes) == 1, f"the columns of {title!r} do not line up"
            out[title], rows = [header, *body], None
    return out


def test_markdown_columns_line_up():
    from pp_r2r.stats import DisplayTable

    table = DisplayTable("t", "T", ("split", "n", "x|y"), "lrl",
                         (("train", "4,675", "a"), ("val_seen", "3", "b|c")), ("A note.",))
    assert render_markdown([table]) == (
        "### T\n\n"
        "| split    |     n | x\\|y |\n"
        "| -------- | ----: | ---- |\n"
        "| train    | 4,675 | a    |\n"
        "| val_seen |     3 | b\\|c |\n"
        "\nA note.\n")


MARKDOWN = {
    ("house", 1): {
        "Table 1. R2R and PP-R2R: trajectories, steps and distance": {
            1: ["train", "3", "3.0 (2 / 3 / 4)", "2.0 (1.0 / 2.0 / 3.0)", "2", "4",
                "5.5 (5 / 5.5 / 6)", "4.5 (4.0 / 4.5 / 5.0)"]},
        "Table 1 beside the paper": {
            0: ["split", "quantity", "computed", "paper", "difference", "equal"],
            1: ["train", "R2R paths", "3", "4,675", "-4672", "no"]},
        "Table 2. Deletable steps per perturbable path": {},
        "Table 2 beside the paper": {},
        "Table 3. Perturbable paths with a deletable step in each third": {},
        "Table 3 beside the paper": {},
        # train a-b-c-d counts for the beginning (the only path of 4-7 viewpoints)
        "Table 3 beside the paper, by the partition found by search": {
            0: ["split", "quantity", "paths", "of", "computed", "paper", "difference", "equal"],
            1: ["train", "beginning (%)", "1", "4,623", "0.02", "85.59", "-85.57", "no"],
            3: ["train", "end (%)", "0", "4,623", "0.00", "91.97", "-91.97", "no"],
            4: ["val_seen", "beginning (%)", "0", "334", "0.00", "84.73", "-84.73", "no"]},
        "Detours of the perturbed episodes": {},
        "Scans": {},
        "Agreement with the paper": {
            1: ["Table 1", "12", "12", "0"], 2: ["Table 2", "12", "12", "0"],
            3: ["Table 3", "6", "6", "0"], 4: ["Table 3, partition found by search", "6", "6", "0"]},
    },
    ("pairs", 2): {
        "Table 1. R2R and PP-R2R: trajectories, steps and distance" + SETTING: {
            1: ["train", "6", "3.5 (2 / 4 / 4)", "2.5 (1.0 / 3.0 / 3.0)", "3", "4",
                "6.2 (3 / 7 / 8)", "5.2 (2.0 / 6.0 / 7.0)"]},  # 6.25, 5.25: ties to even
        "Table 1 beside the paper" + SETTING: {},
        "Table 2. Deletable steps per perturbable path" + SETTING: {},
        "Table 2b. Qualifying deletion sets per perturbable path" + SETTING: {
            0: ["split", "perturbable paths", "qualifying sets", "1 (%)", "2-3 (%)", "4-7 (%)",
                "8-15 (%)", "16+ (%)", "candidate sets", "rejected (%)", "paths without a set"],
            1: ["train", "3", "1.33 (1 / 1 / 2)", "66.67", "33.33", "0.00", "0.00", "0.00", "6",
                "33.33", "2"]},
        "Table 2 beside the paper" + SETTING: {},
        "Table 3. Perturbable paths with a deleted step in each third" + SETTING: {
            1: ["train", "3", "100.00", "100.00", "66.67", "8", "37.50", "100.00", "37.50"]},
        "Table 3 beside the paper" + SETTING: {},
        "Table 3 beside the paper, by the partition found by search" + SETTING: {
            1: ["train", "beginning (%)", "2", "4,623", "0.04", "85.59", "n/a", "not comparable"]},
        "Detours of the perturbed episodes" + SETTING: {
            0: ["split", "episodes", "detours", "detours per episode", "detour length (m)",
                "extra steps", "extra metres", "rejoin offset", "rejoin next (%)",
                "rejoin goal (%)", "backtracking (%)"],
            1: ["train", "4", "7", "1.75 (1 / 2 / 2)", "2.7 (2.0 / 3.0 / 3.0)", "2.5 (0 / 3 / 4)",
                "2.5 (0.0 / 3.0 / 4.0)", "1.3 (1 / 1 / 2)", "71.43", "42.86", "57.14"]},
        "Scans" + SETTING: {},
        "Agreement with the paper" + SETTING: {
            1: ["Table 1", "6", "3", "0"], 2: ["Table 2", "6", "0", "0"],
            3: ["Table 3", "3", "0", "0"], 4: ["Table 3, partition found by search", "3", "0", "0"]},
    },
}


@pytest.mark.parametrize("inputs, k", list(MARKDOWN))
def test_markdown(house, inputs, k):
    stats = dataset_stats(house(inputs, k), connectivity=house.conn)
    text = render(stats, "markdown", compare="paper")
    assert text == render_markdown(display_tables(stats, compare="paper"))
    tables = md_tables(text)
    assert list(tables) == list(MARKDOWN[inputs, k])
    for title, rows in MARKDOWN[inputs, k].items():
        for n, row in rows.items():
            assert tables[title][n] == row
    t3 = render(stats, "markdown", table="3")
    definition, other = ((TABLE3_DEFINITION, TABLE3_DEFINITION_MULTI) if k == 1
                         else (TABLE3_DEFINITION_MULTI, TABLE3_DEFINITION))
    assert definition in t3 and other not in t3 and "Table 1" not in t3
    assert [t.key for t in display_tables(stats, "2")] == (["2"] if k == 1 else ["2", "2-sets"])


CSV_CELLS = {
    ("house", 1, "rejoin"): {
        ("1", "train", "pp_r2r.steps.mean"): {"value": "5.5"},
        ("1", "train", "r2r.trajectories"): {"published": "4675", "difference": "-4672",
                                             "match": "false"},
        ("1", "train", "pp_r2r.episodes"): {"value": "4", "published": ""},
        ("detours", "val_seen", "extra_steps_histogram.0"): {"value": "1"},
        ("detours", "val_seen", "backtracking.pct"): {"value": "50.0"},
        ("scans", "house", "splits"): {"value": "train val_seen"},
        ("scans", "house", "radius"): {"value": ""},
    },
    ("pairs", 2, "local-detour"): {
        ("2", "train", "sets.candidates"): {"value": "6"},
        ("2", "train", "sets.histogram.2"): {"value": "1"},
        ("2", "train", "sets.rejected_by_reason.goal_unreachable"): {"value": "2"},
        ("2", "train", "sets.bins.1.pct"): {"value": repr(200 / 3)},
        ("3", "train", "deleted_steps.count"): {"value": "8"},
        ("detours", "train", "detour_length.mean"): {"value": "3.25"},
        ("detours", "train", "detours_per_episode_histogram.2"): {"value": "4"},
    },
}


@pytest.mark.parametrize("inputs, k, policy", list(CSV_CELLS))
def test_csv(house, inputs, k, policy):
    stats = dataset_stats(house(inputs, k, policy), connectivity=house.conn)
    rows = list(csv.DictReader(io.StringIO(render_csv(stats, compare="paper"))))
    assert tuple(rows[0]) == CSV_COLUMNS
    cell = {(r["table"], r["group"], r["metric"]): r for r in rows}
    for key, want in CSV_CELLS[inputs, k, policy].items():
        assert {c: cell[key][c] for c in want} == want
    # every number of the JSON is a CSV row, at full precision
    for s in stats["splits"]:
        assert float(cell["2", s["name"], "deletable_steps.mean"]["value"]) == \
            s["table2"]["deletable_steps"]["mean"]
    only2 = list(csv.DictReader(io.StringIO(render_csv(stats, table="2"))))
    assert {r["table"] for r in only2} == {"2"}


@pytest.mark.parametrize("inputs, k, policy", [("house", 1, "rejoin"), ("pairs", 2, "rejoin"),
                                               ("pairs", 2, "local-detour")])
@pytest.mark.parametrize("table", ["1", "2", "3", "detours", "scans", "all"])
@pytest.mark.parametrize("compare", [None, "paper"])
def test_json_validates(house, inputs, k, policy, table, compare):
    stats = dataset_stats(house(inputs, k, policy), connectivity=house.conn)
    data = orjson.loads(render_json(stats, table, compare))
    jsonschema.validate(data, load_schema("stats"))
    assert ("comparison" in data) == (compare == "paper")
    assert data["config"].get("gt_policy", "rejoin") == policy
    if table == "scans":
        assert "table1" not in data["splits"][0] and data["scans"][0]["scan"] == "house"
    if table == "all":
        assert data == {**select(stats), **({"comparison": compare_with_paper(stats)}
                                            if compare else {})}


def test_schema_has_id_and_version():
    schema = load_schema("stats")
    assert schema["$id"] == "https://pp-r2r.github.io/schemas/1.0.0/stats.schema.json"
    assert schema["schema_version"] == "1.0.0"
    jsonschema.Draft202012Validator.check_schema(schema)


def test_schema_rejects_a_half_setting(house):
    data = orjson.loads(render_json(dataset_stats(house("pairs", 2))))
    del data["config"]["gt_policy"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, load_schema("stats"))


def check_latex(text):
    """A booktabs table body: balanced environments and braces, rules in order, full rows."""
    body = [ln for ln in text.splitlines() if not ln.startswith("%")]
    assert text.count(r"\begin{tabular}") == text.count(r"\end{tabular}") >= 1
    no_escapes = re.sub(r"\\[{}%&_#$]", "", "\n".join(body))
    assert no_escapes.count("{") == no_escapes.count("}")
    assert "%" not in no_escapes and "_" not in no_escapes.replace(r"\_", "")
    blocks = re.findall(r"\\begin\{tabular\}\{([lr]+)\}\n(.*?)\\end\{tabular\}", "\n".join(body),
                        re.S)
    assert len(blocks) == text.count(r"\begin{tabular}")
    for align, inner in blocks:
        lines = inner.strip().splitlines()
        assert lines[0] == r"\toprule" and lines[2] == r"\midrule" and lines[-1] == r"\bottomrule"
        assert sum(ln in (r"\toprule", r"\bottomrule") for ln in lines) == 2
        for row in [lines[1], *lines[3:-1]]:
            assert row.endswith(r" \\")
            assert len(re.findall(r"(?<!\\)&", row)) == len(align) - 1
    return blocks


@pytest.mark.parametrize("inputs, k, policy, n_tables, line", [
    ("house", 1, "rejoin", 10, r"val\_seen & 1 & 3.0 (3 / 3 / 3)"),
    ("pairs", 2, "local-detour", 11, r"% Table 2b. Qualifying deletion sets per perturbable path "
                                    "(K = 2 deletions per episode, ground truth local-detour)"),
])
def test_latex(house, inputs, k, policy, n_tables, line):
    stats = dataset_stats(house(inputs, k, policy), connectivity=house.conn)
    text = render(stats, "latex", compare="paper")
    assert len(check_latex(text)) == n_tables
    assert line in text
    assert check_latex(render_latex(display_tables(stats, "2")))


@pytest.mark.parametrize("inputs, k", [("house", 1), ("pairs", 2)])
def test_outputs_are_deterministic(house, inputs, k):
    a, b = (dataset_stats(house(inputs, k), connectivity=house.conn) for _ in range(2))
    for fmt in ("markdown", "csv", "latex", "json"):
        assert render(a, fmt, compare="paper") == render(b, fmt, compare="paper")


def test_write_atomic(tmp_path):
    target = tmp_path / "t.md"
    write_atomic(target, b"x\n")
    write_atomic(target, b"y\n")
    assert target.read_text() == "y\n" and [p.name for p in tmp_path.iterdir()] == ["t.md"]
    with pytest.raises(OutputError, match="does not exist"):
        write_atomic(tmp_path / "no" / "t.md", b"x")
    with pytest.raises(OutputError, match="is a folder"):
        write_atomic(tmp_path, b"x")


# --- bad datasets --------------------------------------------------------------------------------

BUILT_BY = " - not as pp-r2r build writes it (pp-r2r validate lists every problem)"


@pytest.mark.parametrize("inputs, k, change, message", [
    ("house", 1, lambda d: d[1].pop("distance"),
     "entry 1: \"distance\" is a required property" + BUILT_BY),
    ("house", 1, lambda d: d[0].update(distance="5"),
     "entry 0: field 'distance': \"5\" is not of type \"number\"" + BUILT_BY),
    ("pairs", 2, lambda d: d[1]["perturbation"]["detours"][0].pop("rejoin_index"),
     "entry 1: field 'perturbation.detours[0]': \"rejoin_index\" is a required property"
     + BUILT_BY),
    ("pairs", 2, lambda d: d[0]["perturbation"]["detours"][1].update(step=0),
     "entry 0: field 'perturbation.detours[1].step' is 0, before the previous detour's rejoin "
     "index 1"),
])
def test_bad_entry_names_file_entry_and_field(house, inputs, k, change, message):
    directory = house(inputs, k)
    split = directory / "R2R_train.json"
    rewrite(split, change)
    with pytest.raises(InputError) as err:
        dataset_stats(directory, verify=False)  # changed on purpose, after the build
    assert str(err.value) == f"{split}: {message}"


@pytest.mark.parametrize("k, change, message", [
    (1, lambda d: d[0]["steps"][1].update(deletable="yes"),
     "entry 0: field 'steps[1].deletable': \"yes\" is not of type \"boolean\"" + BUILT_BY),
    (1, lambda d: d[0]["steps"].pop(), "entry 0: field 'steps' has 2 items for a path of 4 "
                                       "viewpoints"),
    (1, lambda d: d[0]["steps"][1].update(step=2), "entry 0: field 'steps[1].step' is 2, "
                                                   "expected 1"),
    (2, lambda d: d[0]["sets"][0].update(steps=[1, 2]),   # step 2 of P1 is a bridge
     "entry 0: field 'sets[0].steps' holds step 2, which field 'steps' does not mark deletable"),
    (2, lambda d: d[0]["sets"][0].update(steps=[0]), "entry 0: field 'sets[0].steps': [0] has "
                                                     "less than 2 items" + BUILT_BY),
    (2, lambda d: d[0]["sets"][0].update(steps=[1, 0]), "entry 0: field 'sets[0].steps' is "
     "[1, 0], expected 2 increasing step numbers (the manifest's config.deletions is 2)"),
    (2, lambda d: d[1].pop("sets"), "entry 1: field 'sets' is missing (the manifest's "
                                    "config.deletions is 2, so the table lists each path's "
                                    "candidate sets)"),
])
def test_bad_table_record_names_file_entry_and_field(house, k, change, message):
    directory = house("pairs", k)
    table = directory / "deletable_edges" / "R2R_train.json"
    rewrite(table, change)
    with pytest.raises(InputError) as err:
        dataset_stats(directory, verify=False)  # changed on purpose, after the build
    assert str(err.value) == f"{table}: {message}"


@pytest.mark.parametrize("inputs, k", [("house", 1), ("pairs", 2)])
def test_bad_manifest_names_the_field(house, inputs, k):
    directory = house(inputs, k)
    rewrite(directory / "manifest.json", lambda m: m["splits"][0].update(num_examples="4"))
    with pytest.raises(InputError) as err:
        dataset_stats(directory)
    assert str(err.value) == (f"{directory / 'manifest.json'}: field 'splits[0].num_examples': "
                              '"4" is not of type "integer"')


@pytest.mark.parametrize("inputs, k, file, change, message", [
    # its episode is still there
    ("house", 1, "deletable_edges/R2R_train.json", lambda d: d[0]["steps"][0].update(
        deletable=False), "R2R_train.json: entry 0: expected the episode of step 1 of "
     "R2R_train.json entry 0 - "),
    # swap P4's two episodes: entry 2 is then (1, 2) where the table expects (0, 2)
    ("pairs", 2, "R2R_train.json", lambda d: d.__setitem__(slice(2, 4), [d[3], d[2]]),
     "R2R_train.json: entry 2: expected the episode of steps [0, 2] of R2R_train.json entry 3 - "),
])
def test_split_disagreeing_with_its_table(house, inputs, k, file, change, message):
    directory = house(inputs, k)
    rewrite(directory / file, change)
    with pytest.raises(InputError) as err:
        dataset_stats(directory, verify=False)  # changed on purpose, after the build
    assert str(err.value).startswith(f"{directory / 'R2R_train.json'}: entry")
    assert message in str(err.value)
    assert str(err.value).endswith("the split file and its deletable-edge table disagree "
                                   "(pp-r2r validate tells where)")


def test_manifest_sets_rejected_must_match_the_table(house):
    directory = house("pairs", 2)
    manifest = directory / "manifest.json"
    rewrite(manifest, lambda m: m["splits"][0].update(sets_rejected={"goal_unreachable": 3}))
    with pytest.raises(InputError) as err:
        dataset_stats(directory)
    assert str(err.value) == (
        f"{manifest}: split 'train': field 'sets_rejected' is {{'goal_unreachable': 3}}, but "
        "the sets of R2R_train.json reject {'goal_unreachable': 2} - the directory is "
        "inconsistent (pp-r2r validate tells where)")


@pytest.mark.parametrize("k, what", [(1, "a deletable step"), (2, "a qualifying set")])
def test_manifest_perturbable_paths_must_match_the_table(house, k, what):
    directory = house("pairs", k)
    manifest = directory / "manifest.json"
    rewrite(manifest, lambda m: m["splits"][0].update(num_perturbable_paths=9))
    with pytest.raises(InputError) as err:
        dataset_stats(directory)
    n = 5 if k == 1 else 3
    assert str(err.value) == (f"{manifest}: split 'train': num_perturbable_paths is 9, but "
                              f"R2R_train.json has {n} paths with {what}")


# --- the command ---------------------------------------------------------------------------------


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.mark.parametrize("inputs, k, policy, options", [
    ("house", 1, "rejoin", ()), ("pairs", 2, "replan", ("--compare", "paper"))])
def test_cli_dataset(house, inputs, k, policy, options):
    directory = house(inputs, k, policy)
    result = invoke("stats", directory, "--connectivity", house.conn, *options)
    assert result.exit_code == 0, result.output
    assert result.stderr == ""
    assert result.stdout == render(dataset_stats(directory, connectivity=house.conn),
                                   compare="paper" if options else None)
    data = orjson.loads(invoke("stats", directory, "--format", "json", "-q").stdout)
    jsonschema.validate(data, load_schema("stats"))
    assert data["config"].get("deletions", 1) == k


def test_cli_dataset_notes(house, tmp_path):
    directory, pairs = house(), house("pairs", 2, "replan")
    found = invoke("stats", directory, "--table", "1")  # the graphs the build read, found
    assert found.exit_code == 0 and found.stderr == ""
    house.conn.rename(tmp_path / "moved")
    quiet = invoke("stats", directory, "-q", "--table", "1")
    assert quiet.exit_code == 0 and quiet.stderr == ""
    noted = invoke("stats", directory, "--table", "1")
    assert noted.stderr.startswith("Note: R2R distance unknown where paths were not perturbed")
    table1 = md_tables(noted.stdout)["Table 1. R2R and PP-R2R: trajectories, steps and distance"]
    assert table1[1][:4] == ["train", "3", "3.0 (2 / 3 / 4)", "n/a"]
    assert "(K = 2 deletions per episode, ground truth replan)" in invoke(
        "stats", pairs).stdout


@pytest.mark.parametrize("inputs, k, policy, options", [
    ("house", 1, "rejoin", ("--compare", "paper")),
    ("pairs", 2, "replan", ("-k", "2", "--gt-policy", "replan")),
])
def test_cli_r2r_input_json(house, inputs, k, policy, options):
    result = invoke("stats", "--connectivity", house.conn, *house.files(inputs), "--radius",
                    "none", "--format", "json", *options)
    assert result.exit_code == 0, result.output
    data = orjson.loads(result.stdout)
    jsonschema.validate(data, load_schema("stats"))
    assert data["source"]["kind"] == "r2r" and data["config"]["radius"] == "none"
    built = dataset_stats(house(inputs, k, policy), connectivity=house.conn)
    assert strip(data, "source", "comparison") == strip(built, "source")
    assert ("comparison" in data) == ("--compare" in options)


def test_cli_out_file(house, tmp_path):
    out = tmp_path / "report" / "table2.tex"
    out.parent.mkdir()
    result = invoke("stats", house(), "--table", "2", "--format", "latex", "--out", out)
    assert result.exit_code == 0, result.output
    assert (result.stdout, result.stderr) == ("", f"Wrote {out}\n")
    check_latex(out.read_text())
    assert [p.name for p in out.parent.iterdir()] == ["table2.tex"]


def test_cli_missing_dataset(tmp_path):
    missing = tmp_path / "nope"
    out = tmp_path / "stats.md"
    result = invoke("stats", missing, "--out", out)
    assert result.exit_code == 1
    assert result.stderr == (f"Error: {missing}: dataset directory not found - pass the "
                             "OUT/NAME/VERSION folder that pp-r2r build wrote\n")
    assert not out.exists()


def test_cli_missing_dataset_with_connectivity(house, tmp_path):
    """A mistyped dataset directory with --connectivity is a missing dataset, exit 1 as for the
    other commands, not an R2R file (issue 17, point 2); a missing R2R file is still one."""
    missing = tmp_path / "out" / "pp_r2r" / "1.0.0"
    result = invoke("stats", missing, "--connectivity", house.conn)
    assert (result.exit_code, result.stdout) == (1, "")
    assert result.stderr == (f"Error: {missing}: dataset directory not found - pass the "
                             "OUT/NAME/VERSION folder that pp-r2r build wrote\n")
    assert input_kind([str(missing)], house.conn) == "dataset"
    r2r = tmp_path / "R2R_val_seen.json"
    result = invoke("stats", r2r, "--connectivity", house.conn)
    assert (result.exit_code, result.stderr) == (1, f"Error: {r2r}: annotation file not found\n")
    assert input_kind([f"val_seen={r2r}.gz"], house.conn) == "r2r"


def test_cli_invalid_dataset(tmp_path, house):
    empty = tmp_path / "empty"
    empty.mkdir()
    result = invoke("stats", empty)
    assert result.exit_code == 1
    assert result.stderr == (f"Error: {empty}: not a dataset directory (no manifest.json) - pass "
                             "the OUT/NAME/VERSION folder that pp-r2r build wrote, or a split "
                             "file\n")
    directory = house()
    (directory / "deletable_edges" / "R2R_val_seen.json").unlink()
    result = invoke("stats", directory)
    assert result.exit_code == 1
    assert result.stderr == (
        f"Error: {directory / 'deletable_edges' / 'R2R_val_seen.json'}: file not found - the "
        f"manifest lists it as a file; check the dataset with pp-r2r validate {directory}\n")
    (directory / "manifest.json").write_text("{")
    result = invoke("stats", directory)
    assert result.exit_code == 1
    assert result.stderr.startswith(f"Error: {directory / 'manifest.json'}: cannot read the "
                                    "manifest: ")


def test_cli_out_folder_missing(house, tmp_path):
    out = tmp_path / "no" / "stats.md"
    result = invoke("stats", house(), "-q", "--out", out)
    assert result.exit_code == 1
    assert result.stderr == f"Error: cannot write {out}: folder {out.parent} does not exist\n"


@pytest.mark.parametrize("args, message", [
    ([], "give a dataset directory, or --connectivity DIR and R2R files"),
    (["a.json", "b.json"], "several inputs are R2R files, which need --connectivity DIR"),
    (["--radius", "none", "{dir}"], "--radius applies to R2R input only"),
    (["{dir}", "-k", "2"], "--deletions applies to R2R input only"),
    (["{dir}", "--table", "4"], "Invalid value for '--table'"),
    (["{dir}", "--format", "html"], "Invalid value for '--format'"),
    (["{dir}", "--compare", "r2r"], "Invalid value for '--compare'"),
    (["--connectivity", "{conn}", "x.json", "--radius", "-1"], "Invalid value for '--radius'"),
])
def test_cli_usage_errors(house, args, message):
    result = invoke("stats", *[a.format(dir=house(), conn=house.conn) for a in args])
    assert result.exit_code == 2
    assert message in result.stderr


def test_quiet_promises_no_bar_there_is_not():
    """Reading a dataset shows no progress bar, so -q does not say it hides one (issue 17,
    point 8); the build of R2R files shows one on a terminal, and -q hides that."""
    quiet = next(p for p in cli.get_command(None, "stats").params if p.name == "quiet")
    assert quiet.help == ("Print only errors on stderr: no notes, no 'Wrote FILE', and for R2R "
                          "files no progress bar while they are built (a dataset directory is "
                          "read without one).")


def test_cli_help_has_an_example():
    """The examples name the build make data writes in the paper's setting, and --compare says
    which build the published counts are those of (issue 17, point 1)."""
    result = invoke("stats", "--help")
    assert result.exit_code == 0
    assert "pp-r2r stats out/pp_r2r_radius-none/1.0.0 --compare paper" in result.stdout
    compare = next(p for p in cli.get_command(None, "stats").params if p.name == "compare")
    assert compare.help.endswith("(the published counts are those of a --radius none build).")


# --- real data: the acceptance numbers, and a recount from the graphs for every K -----------------


@pytest.fixture(scope="module")
def real_stats(real_data, golden_build):
    """The statistics of the four R2R splits built with --radius none (the session's build)."""
    directory = golden_build("none")
    return dataset_stats(directory, connectivity=real_data / "connectivity"), directory


@pytest.fixture(scope="module")
def real_k2(real_data, tmp_path_factory):
    source = real_data / "R2R" / "R2R_val_seen.json"
    built = build_dataset(real_data / "connectivity", [parse_annotation_arg(str(source))],
                          tmp_path_factory.mktemp("stats-k2"), radius="none", deletions=2)
    stats = dataset_stats(built.directory, connectivity=real_data / "connectivity")
    return stats, built.directory


@pytest.mark.realdata
@pytest.mark.oracle  # the published counts: test_realdata on the split files, and
def test_real_table1(real_stats):  # test_real_compare_paper on these statistics
    s = by_name(real_stats[0])
    got = {
        name: (t["r2r"]["trajectories"], round(t["r2r"]["steps"]["mean"], 1),
               round(t["r2r"]["distance"]["mean"], 1), t["pp_r2r"]["trajectories"],
               round(t["pp_r2r"]["steps"]["mean"], 1), round(t["pp_r2r"]["distance"]["mean"], 1))
        for name in ("train", "val_seen", "val_unseen") for t in [s[name]["table1"]]
    }
    assert got == {
        "train": (4675, 6.0, 9.9, 4623, 7.8, 13.3),
        "val_seen": (340, 6.1, 10.2, 335, 7.9, 13.6),  # the paper prints 14.6: see docs/stats.md
        "val_unseen": (783, 6.0, 9.5, 769, 9.0, 15.9),
    }


@pytest.mark.realdata
@pytest.mark.oracle  # as test_real_table1
@pytest.mark.parametrize("split, shares", [
    ("train", (12.72, 51.31, 35.97)), ("val_seen", (11.94, 48.06, 40.00)),
    ("val_unseen", (14.43, 54.10, 31.47)),
])
def test_real_table2(real_stats, split, shares):
    t = by_name(real_stats[0])[split]["table2"]
    d = t["deletable_steps"]
    assert (d["min"], d["max"], round(d["mean"])) == (1, 6, 4)
    assert tuple(round(t["bins"][b]["pct"], 2) for b in ("1-2", "3-4", "5+")) == shares


@pytest.mark.realdata
def test_real_compare_paper(real_stats):
    stats = real_stats[0]
    rows = compare_with_paper(stats)
    assert len(rows) == len(PUBLISHED) + 9  # and Table 3 by the partition found by search
    mismatched = {(r["split"], r["metric"]) for r in rows if r["table"] in "12" and not r["match"]}
    assert mismatched == {("val_seen", "pp_r2r.distance.mean")}
    text = render(stats, "markdown", table="3", compare="paper")
    assert TABLE3_DEFINITION in text
    paper3 = md_tables(text)["Table 3 beside the paper"]
    assert [r[3] for r in paper3[1:]] == [p.text for p in PUBLISHED if p.table == "3"]
    for s in map(by_name(stats).get, ("train", "val_seen", "val_unseen")):
        assert all(0 <= s["table3"][p]["pct"] <= 100 for p in (B, M, E))
    jsonschema.validate(orjson.loads(render_json(stats, compare="paper")), load_schema("stats"))
    assert math.isclose(by_name(stats)["test"]["table1"]["r2r"]["steps"]["mean"], 1.0)


ISSUE_17_COUNTS = {  # issue 17, point 11: perturbable paths, then B / M / E by the partition
    "train": (4623, 3957, 3843, 4252),
    "val_seen": (335, 283, 272, 317),
    "val_unseen": (769, 652, 624, 687),
}


def found_parts_by_hand(n):
    """The issue's partition, written out again: node parts by path length and the rule for
    the steps (B: starts in B; M: both ends in M; E: ends in E)."""
    sizes = {4: (2, 2, 0), 5: (1, 3, 1), 6: (2, 2, 2), 7: (2, 2, 3)}[n]
    nodes = "B" * sizes[0] + "M" * sizes[1] + "E" * sizes[2]
    return [{p for p, hit in (("B", nodes[t] == "B"), ("M", nodes[t] + nodes[t + 1] == "MM"),
                              ("E", nodes[t + 1] == "E")) if hit} for t in range(n - 1)]


@pytest.mark.realdata
def test_real_table3_by_the_partition_found_by_search(real_stats, real_data):
    """The issue's counts, measured again on the val splits from the R2R files and the graphs
    (networkx, no radius rule), then read from the statistics of every split and set beside the
    paper."""
    store = ConnectivityStore(real_data / "connectivity")
    for split, counts in ISSUE_17_COUNTS.items():
        if split != "train":  # the recount on a sample: train's 4,675 paths add nothing to it
            inputs = orjson.loads((real_data / "R2R" / f"R2R_{split}.json").read_bytes())
            deletable, _, _ = recount(store.graph, inputs, 1)
            paths = {e["path_id"]: e["path"] for e in inputs}
            hit = Counter()
            for pid, steps in deletable.items():
                parts = found_parts_by_hand(len(paths[pid]))
                hit.update(set().union(*(parts[t] for t in steps)))
            assert (len(deletable), hit["B"], hit["M"], hit["E"]) == counts
        found = by_name(real_stats[0])[split]["table3"]["found_partition"]
        assert (found["paths"], found[B], found[M], found[E]) == counts
    rows = [r for r in compare_with_paper(real_stats[0]) if r["metric"].startswith("found_")]
    assert [(r["count"], r["denominator"]) for r in rows] == [
        (c, d) for (_, *cs), d in zip(ISSUE_17_COUNTS.values(), (4623, 334, 768)) for c in cs]
    # 7 of the 9 published figures exactly, the other two to 0.01
    assert {(r["split"], r["metric"]) for r in rows if not r["match"]} == {
        ("val_seen", "found_partition.end.pct"), ("val_unseen", "found_partition.end.pct")}
    assert all(abs(float(fixed(r["computed"], 2)) - r["published"]) < 0.0101 for r in rows)
    assert render(real_stats[0], compare="paper").endswith(
        "\nAs pinned, 35 of 45 cells agree; Table 3 by the partition found by search: 7 of 9 "
        "cells agree.\n")


def thirds(n):
    """The thirds of each step of an n-viewpoint path: viewpoint i in floor((6i+3)/(2n))."""
    part = [(B, M, E)[(6 * i + 3) // (2 * n)] for i in range(n)]
    return [{part[t], part[t + 1]} for t in range(n - 1)]


def reaches(G, removed, sources, goal):
    """Whether ``goal`` is reachable from every one of ``sources`` in G without ``removed``."""
    view = nx.restricted_view(G, [], [e for u, v in removed for e in ((u, v), (v, u))])
    return all(nx.has_path(view, s, goal) for s in sources)


def recount(G_of, inputs, k):
    """Algorithm 1 and the joint rule straight from the graphs (radius none: reachability
    only): ``(deletable steps, qualifying sets, number of candidate sets)`` per path id."""
    deletable, qualifying, candidates = {}, {}, 0
    for entry in inputs:
        G, p = G_of(entry["scan"]), entry["path"]
        steps = [t for t in range(len(p) - 1)
                 if reaches(G, [(p[t], p[t + 1])], [p[t]], p[-1])]
        sets = list(combinations(steps, k))
        candidates += len(sets) if k > 1 else 0
        ok = [c for c in sets if reaches(G, [(p[t], p[t + 1]) for t in c], [p[t] for t in c],
                                         p[-1])]
        if ok:
            deletable[entry["path_id"]], qualifying[entry["path_id"]] = steps, ok
    return deletable, qualifying, candidates


@pytest.mark.realdata
@pytest.mark.parametrize("k", [1, 2])
def test_real_recount(real_stats, real_k2, real_data, k):
    stats, directory = real_stats if k == 1 else real_k2
    s = by_name(stats)["val_seen"]
    inputs = orjson.loads((real_data / "R2R" / "R2R_val_seen.json").read_bytes())
    episodes = read_entries(directory / "R2R_val_seen.json")
    cuts = [cuts_of(e["perturbation"]) for e in episodes]
    store = ConnectivityStore(real_data / "connectivity")
    deletable, qualifying, candidates = recount(store.graph, inputs, k)
    # ... and the split file agrees: one episode per qualifying set, in order
    by_path: dict = {}
    for e, c in zip(episodes, cuts):
        by_path.setdefault(e["original_path_id"], []).append(c.steps)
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
    assert min(ks) >= k
    if k > 1:
        n_sets = [len(v) for v in qualifying.values()]
        assert t2["sets"]["per_path"]["mean"] == pytest.approx(sum(n_sets) / len(n_sets))
        assert (t2["sets"]["per_path"]["min"], t2["sets"]["per_path"]["max"]) == \
            (min(n_sets), max(n_sets))
        assert t2["sets"]["histogram"] == [{"value": v, "count": n}
                                           for v, n in sorted(Counter(n_sets).items())]
        assert t2["sets"]["candidates"] == candidates
        assert t2["sets"]["rejected"]["count"] == candidates - len(episodes)
        assert sum(v["count"] for v in t2["sets"]["bins"].values()) == len(qualifying)
        assert s["paths_skipped"]["no_deletion_set"] == t2["sets"]["paths_without_set"]

    t3 = s["table3"]
    hit, steps_hit = Counter(), Counter()
    for e, c in zip(episodes, cuts):
        th = thirds(len(e["original_path"]))
        for t in c.steps:
            steps_hit.update(th[t])
    for pid, sets in qualifying.items():
        path = next(x["path"] for x in inputs if x["path_id"] == pid)
        th = thirds(len(path))
        hit.update(set().union(*(th[t] for c in sets for t in c)))
    assert {p: t3[p]["count"] for p in (B, M, E)} == {p: hit[p] for p in (B, M, E)}
    if k > 1:
        assert t3["deleted_steps"]["count"] == k * len(episodes)
        assert {p: t3["deleted_steps"][p]["count"] for p in (B, M, E)} == \
            {p: steps_hit[p] for p in (B, M, E)}

    d = s["detours"]
    detours = [(e, x) for e, c in zip(episodes, cuts) for x in c.detours]
    assert d.get("detours", d["episodes"]) == len(detours)
    assert len(episodes) <= len(detours) <= k * len(episodes)
    if k > 1:
        assert d["detour_length"]["mean"] == pytest.approx(
            sum(x.length for _, x in detours) / len(detours))
    assert d["rejoin_at_next"]["count"] == sum(x.rejoin_index == x.step + 1 for _, x in detours)
    assert d["rejoin_at_goal"]["count"] == sum(
        x.rejoin_index == len(e["original_path"]) - 1 for e, x in detours)
    back = 0
    for e, c in zip(episodes, cuts):  # the viewpoints the new path had left before each detour
        walked, pos = [], 0
        for x in c.detours:
            walked += e["original_path"][pos:x.step]
            back += any(v in walked for v in x.path[1:])
            walked += x.path[:-1]
            pos = x.rejoin_index
    assert d["backtracking"]["count"] == back


@pytest.mark.realdata
def test_real_k2_every_format(real_k2):
    stats, _ = real_k2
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
    assert len(check_latex(render(stats, "latex", compare="paper"))) == 11
    data = orjson.loads(render(stats, "json", compare="paper"))
    jsonschema.validate(data, load_schema("stats"))
    assert data["splits"][0]["table2"]["sets"] == s["table2"]["sets"]
    assert len(data["comparison"]) == len([p for p in PUBLISHED if p.split == "val_seen"]) + 3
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
