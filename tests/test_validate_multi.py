"""``validate_dataset`` on ``--deletions K`` builds (``K >= 2``): clean builds pass, for every
ground-truth policy and with ``--consecutive``, and each corruption of a ``K = 2`` build is
named by the right rule."""

from __future__ import annotations

import copy
import hashlib
import math

import pytest

from pp_r2r.build import build_dataset
from pp_r2r.core.ids import episode_id, new_id
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.io.jsonio import dumps_meta
from pp_r2r.validate import RULES, format_text, validate_dataset

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan
from test_validate import Dataset, load, rules, sources

# A second hand-drawn scan, "kite" (metres): the path a-b-c runs along the x axis in 1 m edges,
# x = (0.5, 0.8) goes round (a, b), y = (1, -1) round both edges.
#
#         x
#        / \
#       a - b - c
#        \     /
#         `-y-'
#
# Without (a, b) and (b, c): from a, b is 2 * AX = 1.886796 m away (a-x-b), c 2 * AY =
# 2.828427 m (a-y-c), so the ground truth rejoins at b; from b the only way on is b-x-a-y-c
# (4.715223 m). Without (b, c) alone it would be b-a-y-c (3.828427 m), along (a, b).
KITE = {"a": (0, 0), "b": (1, 0), "c": (2, 0), "x": (0.5, 0.8), "y": (1, -1)}
KITE_EDGES = [("a", "b"), ("b", "c"), ("a", "x"), ("x", "b"), ("a", "y"), ("y", "c")]
AX = math.hypot(0.5, 0.8)
AY = math.sqrt(2)

# A 3 x 3 unit grid, "grid", for three deletions: the zigzag p-q-t-w-z keeps a way to z from
# every cut point whichever 2 or 3 of its 4 steps are deleted (6 and 4 episodes).
#
#   p - q - r
#   |   |   |
#   s - t - u
#   |   |   |
#   v - w - z
GRID = {n: (k % 3, -(k // 3)) for k, n in enumerate("pqrstuvwz")}
GRID_EDGES = [(a, b) for row in ("pqr", "stu", "vwz", "psv", "qtw", "ruz")
              for a, b in zip(row, row[1:])]

TRAIN, VAL, TABLE = "R2R_train.json", "R2R_val_seen.json", "deletable_edges/R2R_train.json"


@pytest.fixture
def multi_inputs(tmp_path):
    """The house scan (tests/conftest.py), the kite, and two splits whose K = 2 sets are
    worked out by hand (unit edges in the house):

    * 1 a-b-c-d: (c, d) is a bridge; set (0, 1) qualifies: detours a-e-f-b (3 m) and b-f-g-c.
    * 2 e-f-g: set (0, 1): detours e-a-b-f and f-b-c-g.
    * 3 d-t: a bridge, no deletable step.
    * 4 e-f-g-c-d: sets (0, 1) and (0, 2) qualify; (1, 2) leaves g without an edge.
    * 5 g-c-d: one deletable step, so no set of two.
    * 7 f-b-c: without (f, b) and (b, c), c (f-g-c, 2 m) is nearer to f than b (f-e-a-b, 3 m):
      one detour, past both cuts.
    * 8 a-b-c on the kite.
    * 9 p-q-t-w-z on the grid (a third split).
    """
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    write_scan(conn, "kite", KITE, KITE_EDGES)
    write_scan(conn, "grid", GRID, GRID_EDGES)
    train = write_json(tmp_path / TRAIN, [
        house_entry(1, list("abcd")), house_entry(2, list("efg")), house_entry(3, list("dt")),
        house_entry(4, list("efgcd")), house_entry(5, list("gcd")),
    ])
    val = write_json(tmp_path / VAL, [house_entry(7, list("fbc")),
                                      house_entry(8, list("abc"), scan="kite")])
    unseen = write_json(tmp_path / "R2R_val_unseen.json",
                        [house_entry(9, list("pqtwz"), scan="grid")])
    return conn, [train, val, unseen]


def make(multi_inputs, tmp_path, **kw) -> Dataset:
    conn, files = multi_inputs
    kw = {"radius": "none", "deletions": 2, **kw}
    result = build_dataset(conn, sources(files), tmp_path / "out", **kw)
    return Dataset(result.directory, conn, tmp_path)


@pytest.fixture
def ds(multi_inputs, tmp_path) -> Dataset:
    return make(multi_inputs, tmp_path)


def reseal_config(ds: Dataset, **config) -> None:
    """Change ``config`` in the manifest and its config_sha256 with it."""
    m = ds.manifest()
    m["config"].update(config)
    m["config_sha256"] = hashlib.sha256(dumps_meta(m["config"])).hexdigest()
    ds.write_manifest(m)


# --- clean builds --------------------------------------------------------------------------------


def test_clean_k2_build_is_valid(ds):
    report = ds.validate(annotations=ds.inputs)
    assert report.problems == [], format_text(report)
    assert (report.entries_checked, report.input_paths_checked, report.scans_checked) == (
        4 + 2 + 6, 8, 3)
    # the fixture is what the corruptions below assume
    train, val = load(ds.dir / TRAIN), load(ds.dir / VAL)
    assert [(e["path_id"], "".join(e["path"])) for e in train] == [
        (new_id(1, (0, 1)), "aefbfgcd"), (new_id(2, (0, 1)), "eabfbcg"),
        (new_id(4, (0, 1)), "eabfbcd"), (new_id(4, (0, 2)), "eabfgfbcd")]
    assert [len(e["perturbation"]["detours"]) for e in val] == [1, 2]
    assert "".join(val[1]["path"]) == "axbxayc"
    assert val[1]["distance"] == pytest.approx(4 * AX + 2 * AY)
    split = ds.manifest()["splits"][0]
    assert (split["paths_skipped"], split["sets_rejected"]) == (
        {"no_deletable_step": 1, "no_deletion_set": 1}, {"goal_unreachable": 1})


@pytest.mark.parametrize("deletions, policy, consecutive", [
    (2, "local-detour", False), (2, "replan", False), (2, "rejoin", True), (3, "rejoin", False),
    (3, "local-detour", True), (3, "replan", False),
])
def test_clean_builds_of_every_policy_are_valid(multi_inputs, tmp_path, deletions, policy,
                                                consecutive):
    ds = make(multi_inputs, tmp_path, deletions=deletions, gt_policy=policy,
              consecutive=consecutive)
    report = ds.validate(annotations=ds.inputs)
    assert report.problems == [], format_text(report)
    unseen = ds.manifest()["splits"][2]
    assert unseen["num_examples"] == {(2, False): 6, (2, True): 3, (3, False): 4,
                                      (3, True): 2}[deletions, consecutive]
    if deletions == 3 and not consecutive:  # e-f-g-c-d's only set (0, 1, 2) cuts g off
        assert ds.manifest()["splits"][0]["sets_rejected"] == {"goal_unreachable": 1}


def test_clean_build_with_string_ids(multi_inputs, tmp_path):
    conn, files = multi_inputs
    for f in files[:2]:
        entries = load(f)
        for e in entries:
            e["path_id"] = f"p{e['path_id']}"
        write_json(f, entries)
    ds = make(multi_inputs, tmp_path)
    assert ds.validate().problems == []
    assert [e["path_id"] for e in load(ds.dir / TRAIN)][2:] == ["p4-p0-1", "p4-p0-2"]
    ds.edit_entry(3, lambda e: e.update(path_id="p4-p1-2"))
    assert rules(ds.validate()) == {"id_scheme", "opa_mismatch"}


def test_clean_build_with_a_radius(multi_inputs, tmp_path):
    # r = 1.5 m: on the kite, the nearest other neighbour of b is x, 1.7 m from c - so the
    # kite path has one deletable step and no set
    ds = make(multi_inputs, tmp_path, radius=1.5)
    assert ds.validate().problems == []
    val = ds.manifest()["splits"][1]
    assert val["paths_skipped"] == {"no_deletion_set": 1}
    assert val["steps_rejected"] == {"outside_radius": 1}
    ds.edit_entry(0, lambda e: e["perturbation"]["nearest_alternatives"].__setitem__(1, 1.0))
    report = ds.validate()
    assert rules(report) == {"radius"}
    assert report.problems[0].detail == (
        "nearest_alternatives[1] is 1, but the nearest other neighbour of b lies 1.414214 m "
        "from c")


def test_tighter_radius_is_checked_per_deleted_step(multi_inputs, tmp_path):
    ds = make(multi_inputs, tmp_path, radius=1.5)
    reseal_config(ds, radius=1.2)
    m = ds.manifest()
    m["radius_per_scan"] = {"house": 1.2, "kite": 1.2, "grid": 1.2}
    ds.write_manifest(m)
    report = ds.validate()
    assert rules(report) == {"radius"}
    # house 1, a-b-c-d: both deleted steps have their alternative sqrt(2) m away
    assert report.problems[0].detail == (
        "perturbation.radius is 1.5, but the manifest's r for scan house is 1.2; no other "
        "neighbour of a lies within r = 1.2 m of b (the nearest: 1.414214 m); no other "
        "neighbour of b lies within r = 1.2 m of c (the nearest: 1.414214 m)")


# --- the corruption suite ------------------------------------------------------------------------


def _second_deleted_edge(ds):
    # house 1, a-b-c-d without (a, b) and (b, c): the path avoids (a, b) but walks along (b, c)
    def change(e):
        e["perturbation"]["detours"][1].update(path=["b", "c"], length=1.0)
        e["path"], e["distance"] = list("aefbcd"), 5.0
    ds.edit_entry(0, change)


def _detour_without_one_edge(ds):
    # the kite: the second detour shortest without (b, c) alone, b-a-y-c, which walks (a, b)
    def change(e):
        e["perturbation"]["detours"][1].update(path=list("bayc"), length=1 + 2 * AY)
        e["path"], e["distance"] = list("axbayc"), 2 * AX + 1 + 2 * AY
    ds.edit_entry(1, change, VAL)


def _rejoin_not_nearest(ds):
    # 7, f-b-c: rejoin at b (f-e-a-b, 3 m) and leave again at b (b-a-e-f-g-c, 5 m), though c
    # is nearer to f without both edges (f-g-c, 2 m): the local-detour ground truth
    def change(e):
        e["perturbation"]["detours"] = [
            {"step": 0, "rejoin_index": 1, "rejoin_node": "b", "path": list("feab"),
             "length": 3.0},
            {"step": 1, "rejoin_index": 2, "rejoin_node": "c", "path": list("baefgc"),
             "length": 5.0}]
        e["path"], e["distance"] = list("feabaefgc"), 8.0
    ds.edit_entry(0, change, VAL)


def _missing_detour(ds):
    # house 1: the second detour dropped, the path goes on along (b, c)
    def change(e):
        del e["perturbation"]["detours"][1]
        e["path"], e["distance"] = list("aefbcd"), 5.0
    ds.edit_entry(0, change)


def _detour_at_wrong_step(ds):
    # house 4 (0, 2): the second detour claims step 1, (f, g), which is not deleted
    ds.edit_entry(3, lambda e: e["perturbation"]["detours"][1].update(step=1))


def _deleted_edge_not_on_path(ds):
    ds.edit_entry(0, lambda e: e["perturbation"]["deleted_edges"].__setitem__(1, ["c", "g"]))


def _set_verdict(ds):
    # house 4, e-f-g-c-d: set (1, 2) leaves g without an edge; call it qualifying
    def change(table):
        table[3]["sets"][2].update(reason=None, new_path_id=new_id(4, (1, 2)))
    ds.edit(TABLE, change)


def _qualifying_set_rejected(ds):
    ds.edit(TABLE, lambda t: t[0]["sets"][0].update(reason="goal_unreachable", new_path_id=None))


def _set_id(ds):
    # house 4's set (0, 2) (colex rank 1) given the id of (1, 2) (rank 2)
    ds.edit(TABLE, lambda t: t[3]["sets"][1].update(new_path_id=new_id(4, (1, 2))))


def _episode_id(ds):
    ds.edit_entry(3, lambda e: e.update(path_id=new_id(4, (1, 2))))


def _missing_set(ds):
    ds.edit(TABLE, lambda t: t[3]["sets"].pop(1))


def _missing_rejected_set(ds):
    ds.edit(TABLE, lambda t: t[3]["sets"].pop(2))


def _per_step_id(ds):
    ds.edit(TABLE, lambda t: t[0]["steps"][0].update(new_path_id=episode_id(1, 0)))


def _sets_rejected_count(ds):
    m = ds.manifest()
    m["splits"][0]["sets_rejected"] = {}
    ds.write_manifest(m)


def _sets_rejected_missing(ds):
    m = ds.manifest()
    del m["splits"][0]["sets_rejected"]
    ds.write_manifest(m)


def _paths_skipped_count(ds):
    m = ds.manifest()
    m["splits"][0]["paths_skipped"] = {"no_deletable_step": 2}
    ds.write_manifest(m)


def _manifest_three_deletions(ds):
    reseal_config(ds, deletions=3)


def _manifest_consecutive(ds):
    reseal_config(ds, consecutive=True)


def _manifest_one_deletion(ds):
    reseal_config(ds, deletions=1)


def _singular_entry(ds):
    # house 1 in the one-deletion form: a-b deleted alone, a-e-f-b-c-d (the same id: rank 0)
    def change(e):
        e["perturbation"] = {
            "step": 0, "deleted_edge": ["a", "b"], "rejoin_index": 1, "rejoin_node": "b",
            "detour": list("aefb"), "detour_length": 3.0, "radius": None,
            "nearest_alternative": math.sqrt(2), "policy": "rejoin"}
        e["path"], e["distance"] = list("aefbcd"), 5.0
    ds.edit_entry(0, change)


def _policy(ds):
    ds.edit_entry(0, lambda e: e["perturbation"].update(policy="replan"))


def _detour_length(ds):
    ds.edit_entry(0, lambda e: e["perturbation"]["detours"][1].update(length=2.5))


CORRUPTIONS = {
    # name: (corruption, the rules it must be named by - exactly these)
    "path_uses_second_deleted_edge": (_second_deleted_edge, {"uses_deleted_edge"}),
    "detour_shortest_without_one_edge_only": (
        _detour_without_one_edge, {"uses_deleted_edge", "detour_not_shortest"}),
    "rejoin_not_nearest_without_both": (_rejoin_not_nearest, {"rejoin_not_nearest"}),
    "missing_detour": (_missing_detour, {"composition", "uses_deleted_edge"}),
    "detour_at_wrong_step": (_detour_at_wrong_step, {"composition"}),
    "deleted_edge_not_on_path": (_deleted_edge_not_on_path, {"deleted_edge_not_on_path"}),
    "set_verdict": (_set_verdict, {"reachability", "opa_mismatch", "count"}),
    "qualifying_set_rejected": (_qualifying_set_rejected, {"reachability", "opa_mismatch",
                                                           "count"}),
    "set_id": (_set_id, {"id_scheme", "opa_mismatch"}),
    "episode_id": (_episode_id, {"id_scheme", "opa_mismatch"}),
    "missing_set": (_missing_set, {"table", "opa_mismatch"}),
    "missing_rejected_set": (_missing_rejected_set, {"table", "count"}),
    "per_step_new_path_id": (_per_step_id, {"table"}),
    "sets_rejected_count": (_sets_rejected_count, {"count"}),
    "sets_rejected_missing": (_sets_rejected_missing, {"count"}),
    "paths_skipped_count": (_paths_skipped_count, {"count"}),
    "form_three_deletions": (_manifest_three_deletions, {"deletions", "table"}),
    "form_consecutive": (_manifest_consecutive, {"deletions", "table"}),
    "form_one_deletion": (_manifest_one_deletion, {"deletions", "table", "opa_mismatch",
                                                   "count"}),
    "form_singular_entry": (_singular_entry, {"deletions", "opa_mismatch"}),
    "policy": (_policy, {"policy"}),
    "detour_length": (_detour_length, {"detour_length"}),
}


@pytest.mark.parametrize("name", sorted(CORRUPTIONS))
def test_corruption_is_named(ds, name):
    corrupt, expected = CORRUPTIONS[name]
    corrupt(ds)
    report = ds.validate()
    assert rules(report) == expected, format_text(report)
    assert all(p.rule in RULES for p in report.problems)


def test_detour_through_another_deleted_edge_details(ds):
    _detour_without_one_edge(ds)
    problems = {p.rule: p for p in ds.validate().problems}
    p = problems["detour_not_shortest"]
    assert (p.file, p.index, p.field) == (VAL, 1, "perturbation.detours[1].path")
    assert p.detail == ("the detour from b to c walks along the deleted edge (b, a), so it is "
                        "no path without the deleted edges: the shortest is b -> x -> a -> y -> "
                        "c, 4.715223 m")
    assert problems["uses_deleted_edge"].detail == (
        "path[2] -> path[3] (b -> a) walks along a deleted edge")


def test_rejoin_details(ds):
    _rejoin_not_nearest(ds)
    (p,) = ds.validate().problems
    assert p.field == "perturbation.detours[0].rejoin_index"
    assert p.detail == ("rejoins at original_path[1] b, but original_path[2] c is nearer to f "
                        "without the deleted edges (2 m, the detour 3 m)")


def test_set_details(ds):
    _set_verdict(ds)
    report = ds.validate()
    assert [(p.file, p.index, p.rule, p.field) for p in report.problems] == [
        (TABLE, 3, "reachability", "sets[2]"), (TABLE, 3, "opa_mismatch", "sets[2]"),
        ("manifest.json", None, "count", "splits[0].sets_rejected")]
    assert report.problems[0].detail == (
        "set [1, 2] qualifies (reason null), but without its 2 edges the goal d cannot be "
        "reached from g, the cut point of step 2")


def test_missing_set_details(ds):
    _missing_set(ds)
    table = next(p for p in ds.validate().problems if p.rule == "table")
    assert table.detail == ("sets are not the sets of 2 of the deletable steps [0, 1, 2] in "
                            "lexicographic order: missing [0, 2]")


def test_episode_of_an_unreachable_set(ds):
    """An episode whose walk is sound, for a set that cuts a cut point off the goal: house 4
    without (f, g) and (g, c) rejoins at c (f-b-c, 2 m) past g, which has no edge left."""
    def add_episode(entries):
        e = copy.deepcopy(entries[2])
        e["path_id"] = new_id(4, (1, 2))
        e["path"], e["distance"] = list("efbcd"), 4.0
        e["perturbation"].update(
            steps=[1, 2], deleted_edges=[["f", "g"], ["g", "c"]],
            nearest_alternatives=[math.sqrt(2), math.sqrt(2)],
            detours=[{"step": 1, "rejoin_index": 3, "rejoin_node": "c", "path": list("fbc"),
                      "length": 2.0}])
        entries.append(e)

    ds.edit(TRAIN, add_episode)
    _set_verdict(ds)
    m = ds.manifest()
    m["splits"][0].update(num_examples=5, num_instructions=15, sets_rejected={})
    ds.write_manifest(m)
    report = ds.validate()
    assert [(p.file, p.index, p.rule) for p in report.problems] == [
        (TABLE, 3, "reachability"), (TRAIN, 4, "reachability")], format_text(report)
    assert report.problems[1].detail == (
        "without the 2 deleted edges the goal d cannot be reached from original_path[2] g, the "
        "cut point of step 2")


def test_without_graphs(ds):
    report = validate_dataset(ds.dir)
    assert report.valid and not report.graph_checks
    _rejoin_not_nearest(ds)
    assert validate_dataset(ds.dir).valid  # only the graph shows that c is nearer
    _detour_without_one_edge(ds)
    assert rules(validate_dataset(ds.dir)) == {"uses_deleted_edge"}


# --- the real data -------------------------------------------------------------------------------

REAL = [  # deletions, gt_policy, consecutive, splits, radius
    (2, "rejoin", False, ("val_seen", "val_unseen"), "none"),
    (3, "rejoin", False, ("val_seen", "val_unseen"), "mean"),
    (2, "local-detour", False, ("val_seen",), "mean"),
    (2, "replan", False, ("val_seen",), "none"),
    (3, "local-detour", False, ("val_seen",), "none"),
    (3, "replan", False, ("val_seen",), "mean"),
    (2, "rejoin", True, ("val_seen", "val_unseen"), "none"),
    (3, "local-detour", True, ("val_seen",), "mean"),
]


@pytest.mark.realdata
@pytest.mark.parametrize("deletions, policy, consecutive, splits, radius", REAL)
def test_real_builds_validate_clean(real_data, tmp_path, deletions, policy, consecutive, splits,
                                    radius):
    files = [parse_annotation_arg(str(real_data / "R2R" / f"R2R_{s}.json")) for s in splits]
    result = build_dataset(real_data / "connectivity", files, tmp_path, radius=radius,
                           deletions=deletions, gt_policy=policy, consecutive=consecutive)
    first = (deletions, policy, consecutive) == (2, "rejoin", False)
    report = validate_dataset(result.directory, connectivity=real_data / "connectivity",
                              annotations=real_data / "R2R" if first else None)
    assert report.problems[:5] == []
    episodes = sum(s["num_examples"] for s in result.manifest["splits"])
    assert report.entries_checked == episodes > 0
    assert report.input_paths_checked == sum(s["num_input_paths"]
                                             for s in result.manifest["splits"])
    entries = load(result.directory / "R2R_val_seen.json")
    assert {len(e["perturbation"]["steps"]) for e in entries} == {deletions}
    if (deletions, policy) == (2, "replan"):
        # the checks engage on real data: these episodes are not the rejoin policy's
        reseal_config(Dataset(result.directory, None, None), gt_policy="rejoin")
        report = validate_dataset(result.directory, connectivity=real_data / "connectivity")
        assert rules(report) == {"policy", "rejoin_not_nearest"}
        assert sum(p.rule == "policy" for p in report.problems) == episodes
