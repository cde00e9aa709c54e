"""``validate_dataset`` on builds of every K: a clean build passes (one deletion per episode, and
``--deletions K`` for every ground-truth policy and with ``--consecutive``), and each corruption
of it is named by the right rule, with its message. One deletion is the case ``K = 1`` of the
general checks: the corruptions of files, manifests, ids and walks run on a ``K = 1`` and a
``K = 2`` build alike; those of one entry form's fields on the form they corrupt."""

from __future__ import annotations

import copy
import hashlib
import math
import shutil
from pathlib import Path

import orjson
import pytest
from click.testing import CliRunner

from pp_r2r.builder import build_dataset
from pp_r2r.cli import cli
from pp_r2r.core.ids import episode_id, new_id
from pp_r2r.errors import ValidationError
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.io import schemas
from pp_r2r.io.jsonio import dumps_meta
from pp_r2r.validate import RULES, format_text, validate_dataset

from conftest import HOUSE, HOUSE_EDGES, house_entry, sources, write_json, write_scan

ROOT = Path(__file__).resolve().parent.parent


def load(path: Path):
    return orjson.loads(path.read_bytes())


def rules(report) -> set[str]:
    return {p.rule for p in report.problems}


class Dataset:
    """A freshly built dataset and the tools to corrupt it."""

    def __init__(self, directory: Path, connectivity: Path, inputs: Path, k: int = 1):
        self.dir, self.connectivity, self.inputs, self.k = directory, connectivity, inputs, k

    def validate(self, **kw):
        kw.setdefault("connectivity", self.connectivity)
        return validate_dataset(self.dir, **kw)

    def manifest(self) -> dict:
        return load(self.dir / "manifest.json")

    def write_manifest(self, m: dict) -> None:
        (self.dir / "manifest.json").write_bytes(dumps_meta(m))

    def edit(self, rel: str, change, reseal: bool = True) -> None:
        """Apply ``change`` to the JSON array in ``rel``; with ``reseal``, fix the manifest's
        size and SHA-256 of it, so that only the semantic rules can see the change."""
        data = load(self.dir / rel)
        change(data)
        raw = orjson.dumps(data) + b"\n"
        (self.dir / rel).write_bytes(raw)
        if reseal:
            m = self.manifest()
            for s in m["splits"]:
                for rec in (s, s["deletable_edges"]):
                    if rec["file"] == rel:
                        rec["num_bytes"], rec["sha256"] = len(raw), hashlib.sha256(raw).hexdigest()
            self.write_manifest(m)

    def edit_entry(self, index: int, change, rel: str = "R2R_train.json") -> None:
        def apply(entries):
            change(entries[index])

        self.edit(rel, apply)


def reseal_config(ds: Dataset, **config) -> None:
    """Change ``config`` in the manifest and its config_sha256 with it."""
    m = ds.manifest()
    m["config"].update(config)
    m["config_sha256"] = hashlib.sha256(dumps_meta(m["config"])).hexdigest()
    ds.write_manifest(m)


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
    """The house scan (tests/conftest.py), the kite, and three splits whose K = 2 sets are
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


def make_dataset(house_inputs, tmp_path, radius="none") -> Dataset:
    """The house build with one deletion per episode (tests/conftest.py's two splits)."""
    conn, files = house_inputs
    result = build_dataset(conn, sources(files), tmp_path / "out", radius=radius)
    return Dataset(result.directory, conn, tmp_path)


def make(multi_inputs, tmp_path, **kw) -> Dataset:
    """The build of :func:`multi_inputs`, with ``--deletions 2`` unless ``kw`` says otherwise."""
    conn, files = multi_inputs
    kw = {"radius": "none", "deletions": 2, **kw}
    result = build_dataset(conn, sources(files), tmp_path / "out", **kw)
    return Dataset(result.directory, conn, tmp_path, kw["deletions"])


@pytest.fixture
def ds(request, tmp_path) -> Dataset:
    """The house build for K = 1 (the default), the three-scan build for ``K >= 2``
    (``indirect`` parameter K)."""
    k = getattr(request, "param", 1)
    if k == 1:
        return make_dataset(request.getfixturevalue("house_inputs"), tmp_path)
    return make(request.getfixturevalue("multi_inputs"), tmp_path, deletions=k)


EVERY_K = pytest.mark.parametrize("ds", [1, 2], indirect=True, ids=["k1", "k2"])


# --- clean builds --------------------------------------------------------------------------------


def test_clean_build_is_valid(ds):
    report = ds.validate(annotations=ds.inputs)
    assert report.problems == []
    assert report.valid and report.graph_checks
    # 2 split files, 2 tables, the manifest, 2 inputs; 4 + 2 episodes; 3 + 1 input paths
    assert (report.files_checked, report.entries_checked, report.input_paths_checked) == (7, 6, 4)
    assert report.scans_checked == 1 and report.notes == []


def test_clean_build_with_a_radius_is_valid(house_inputs, tmp_path):
    ds = make_dataset(house_inputs, tmp_path, radius=1.5)
    assert len(load(ds.dir / "R2R_train.json")) == 4
    assert ds.validate(annotations=ds.inputs).problems == []
    mean = make_dataset(house_inputs, tmp_path / "mean", radius="mean")
    assert mean.validate().problems == []  # r = 1 m: every step rejected, and rightly so


@pytest.mark.parametrize("ds", [2], indirect=True)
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
    (1, "local-detour", False), (1, "replan", False),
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
    assert unseen["num_examples"] == {(1, False): 4, (2, False): 6, (2, True): 3, (3, False): 4,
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
    one = make(multi_inputs, tmp_path / "one", deletions=1)
    assert one.validate().problems == []
    assert [e["path_id"] for e in load(one.dir / TRAIN)][:2] == ["p1-p0", "p1-p1"]


@EVERY_K
def test_without_graphs_the_report_says_so(ds):
    report = validate_dataset(ds.dir)
    assert report.valid and not report.graph_checks
    assert report.notes == [
        "graph checks skipped (walks, deleted edge in the graph, distances, shortest detours, "
        "nearest rejoin nodes, Algorithm 1's verdicts) - pass --connectivity DIR, the folder of "
        "{scan}_connectivity.json files, to run them"]


# --- the corruption suite ------------------------------------------------------------------------

def _flip_heading(ds):
    raw = (ds.dir / "R2R_train.json").read_bytes()
    assert raw.count(b'"heading":1.25') == 4
    (ds.dir / "R2R_train.json").write_bytes(raw.replace(b'"heading":1.25', b'"heading":1.26', 1))


def _truncate(ds):
    raw = (ds.dir / "R2R_train.json").read_bytes()
    (ds.dir / "R2R_train.json").write_bytes(raw[: len(raw) // 2])


def _append_newline(ds):
    with open(ds.dir / "R2R_train.json", "ab") as f:
        f.write(b"\n")


def _remove_entry(ds):
    ds.edit("R2R_train.json", lambda es: es.pop(1))


def _duplicate_entry(ds):
    ds.edit("R2R_train.json", lambda es: es.append(copy.deepcopy(es[0])))


def _duplicate_id(ds):
    ds.edit("R2R_train.json", lambda es: es[1].update(path_id=es[0]["path_id"]))


def _through_deleted_edge(ds):
    # episode 0 deletes (a, b) of a-b-c-d; walk along it anyway, consistently recorded
    def change(e):
        e["path"], e["distance"] = ["a", "b", "c", "d"], 3.0
        e["perturbation"].update(detour=["a", "b"], detour_length=1.0, rejoin_index=1,
                                 rejoin_node="b")
    ds.edit_entry(0, change)


def _detour_not_shortest(ds):
    # episode 2 deletes (e, f) of e-f-g: e-a-b-c-g-f (5 m) instead of e-a-b-f (3 m)
    def change(e):
        e["path"], e["distance"] = ["e", "a", "b", "c", "g", "f", "g"], 6.0
        e["perturbation"].update(detour=["e", "a", "b", "c", "g", "f"], detour_length=5.0)
    ds.edit_entry(2, change)


def _wrong_distance(ds):
    ds.edit_entry(0, lambda e: e.update(distance=e["distance"] + 0.5))


def _rejoin_later(ds):
    # episode 0 (a-b-c-d without (a, b)): rejoin at c by a shortest detour (4 m), though b is
    # nearer (3 m); everything else consistent
    def change(e):
        e["path"], e["distance"] = ["a", "e", "f", "g", "c", "d"], 5.0
        e["perturbation"].update(detour=["a", "e", "f", "g", "c"], detour_length=4.0,
                                 rejoin_index=2, rejoin_node="c")
    ds.edit_entry(0, change)


def _rejoin_node_field(ds):
    ds.edit_entry(0, lambda e: e["perturbation"].update(rejoin_node="c"))


def _manifest_count(ds):
    m = ds.manifest()
    m["splits"][0]["num_examples"] += 1
    ds.write_manifest(m)


def _missing_split_file(ds):
    (ds.dir / "R2R_val_seen.json").unlink()


def _missing_table(ds):
    (ds.dir / "deletable_edges" / "R2R_train.json").unlink()


def _missing_manifest(ds):
    (ds.dir / "manifest.json").unlink()


def _schema_violation(ds):
    ds.edit_entry(0, lambda e: e["perturbation"].pop("detours" if ds.k > 1 else "detour"))


def _edge_not_on_path(ds):
    ds.edit_entry(0, lambda e: e["perturbation"].update(deleted_edge=["c", "g"]))


def _wrong_end(ds):
    def change(e):
        e["path"], e["distance"] = ["a", "e", "f", "b", "c"], 4.0
    ds.edit_entry(0, change)


def _not_a_walk(ds):
    ds.edit_entry(0, lambda e: e["path"].__setitem__(1, "g"))  # a-g is no edge


def _table_verdict(ds):
    # step 2 of a-b-c-d deletes the bridge (c, d): call it deletable
    def change(table):
        table[0]["steps"][2].update(deletable=True, reason=None, new_path_id=episode_id(1, 2))
    ds.edit("deletable_edges/R2R_train.json", change)


def _unknown_original(ds):
    def change(e):
        steps = e["perturbation"].get("steps", [e["perturbation"].get("step")])
        e.update(original_path_id=99, path_id=new_id(99, tuple(steps)))
    ds.edit_entry(0, change)


def _schema_version(ds):
    m = ds.manifest()
    m["schema_version"] = "9.9.9"
    ds.write_manifest(m)


def _config_edited(ds):
    m = ds.manifest()
    m["config"]["radius"] = "mean"
    ds.write_manifest(m)


def _path_escapes(ds):
    m = ds.manifest()
    m["splits"][0]["file"] = "../R2R_train.json"
    ds.write_manifest(m)


def _format_mismatch(ds):
    m = ds.manifest()
    m["splits"][0]["format"] = "jsonl"
    ds.write_manifest(m)


def _unlisted_scan(ds):
    m = ds.manifest()
    m["inputs"]["connectivity"] = []
    ds.write_manifest(m)




# K = 2 (tests/test_validate.py's multi_inputs)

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




GENERIC = {
    # name: (corruption, the rules it must be named by - exactly these, for K = 1 and K = 2)
    "flipped_byte": (_flip_heading, {"checksum"}),
    "truncated_file": (_truncate, {"size", "checksum", "unreadable"}),
    "appended_byte": (_append_newline, {"size", "checksum"}),
    "removed_entry": (_remove_entry, {"count", "opa_mismatch"}),
    "duplicated_entry": (_duplicate_entry, {"duplicate_id", "count"}),
    "duplicated_id": (_duplicate_id, {"duplicate_id", "id_scheme", "opa_mismatch"}),
    "wrong_distance": (_wrong_distance, {"distance"}),
    "changed_manifest_count": (_manifest_count, {"count"}),
    "missing_split_file": (_missing_split_file, {"missing_file"}),
    "missing_table": (_missing_table, {"missing_file"}),
    "missing_manifest": (_missing_manifest, {"missing_file"}),
    "schema_violation": (_schema_violation, {"schema"}),
    "not_a_walk": (_not_a_walk, {"walk", "composition"}),
    "unknown_original": (_unknown_original, {"unknown_original", "opa_mismatch"}),
    "schema_version": (_schema_version, {"schema_version"}),
    "config_edited": (_config_edited, {"checksum", "manifest"}),
    "path_escapes": (_path_escapes, {"manifest"}),
    "format_mismatch": (_format_mismatch, {"manifest"}),
    "unlisted_scan": (_unlisted_scan, {"unknown_scan"}),
}

ONE = {
    # the singular form's fields (a-b-c-d without (a, b), e-f-g without (e, f), ...)
    "path_through_deleted_edge": (_through_deleted_edge, {"uses_deleted_edge"}),
    "detour_not_shortest": (_detour_not_shortest, {"detour_not_shortest"}),
    "wrong_rejoin_node": (_rejoin_later, {"rejoin_not_nearest"}),
    "rejoin_node_field": (_rejoin_node_field, {"composition"}),
    "deleted_edge_not_on_path": (_edge_not_on_path, {"deleted_edge_not_on_path"}),
    "wrong_endpoint": (_wrong_end, {"endpoints", "composition"}),
    "table_verdict": (_table_verdict, {"reachability", "opa_mismatch", "count"}),
}

MULTI = {
    # the plural form's fields, sets and K = 2 manifests
    "wrong_endpoint": (_wrong_end, {"endpoints", "composition", "uses_deleted_edge"}),
    "table_verdict": (_table_verdict, {"reachability", "table", "count"}),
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
    # the manifest says K = 1 but records the id scheme of K >= 2, which is said too
    "form_one_deletion": (_manifest_one_deletion, {"deletions", "table", "opa_mismatch",
                                                   "count", "id_scheme"}),
    # a singular entry in a K = 2 build: its form, and its id is not that of one step
    "form_singular_entry": (_singular_entry, {"deletions", "opa_mismatch", "id_scheme"}),
    "policy": (_policy, {"policy"}),
    "detour_length": (_detour_length, {"detour_length"}),
}

CASES = ([(k, name) for name in GENERIC for k in (1, 2)] + [(1, name) for name in ONE]
         + [(2, name) for name in MULTI])


def _corrupted(ds, name: str):
    """``ds`` with corruption ``name`` made; the rules it must raise."""
    corrupt, expected = (GENERIC.get(name) if name in GENERIC else (ONE if ds.k == 1
                                                                    else MULTI)[name])
    corrupt(ds)
    return expected


_EACH_CASE = pytest.mark.parametrize("ds, name", [pytest.param(k, name, id=f"k{k}-{name}")
                                                  for k, name in sorted(CASES)], indirect=["ds"])


@_EACH_CASE
def test_corruption_is_named(ds, name):
    expected = _corrupted(ds, name)
    report = ds.validate(workers=1)
    assert rules(report) == expected, format_text(report)
    assert all(p.rule in RULES for p in report.problems)
    r = CliRunner().invoke(cli, ["validate", str(ds.dir), "--connectivity", str(ds.connectivity)])
    assert r.exit_code == 1
    n = len(report.problems)
    assert r.stderr == f"Error: {n} problem{'s' * (n != 1)} found in {ds.dir}\n"


@pytest.mark.slow  # three processes for each corruption: make test-fast leaves it out
@_EACH_CASE
def test_corruption_is_reported_the_same_by_three_processes(ds, name):
    """Shared out by scan over three processes: the same problems, in the same order."""
    _corrupted(ds, name)
    assert ds.validate(workers=3).problems == ds.validate(workers=1).problems


def test_suite_covers_many_rules():
    named = set().union(*(rules for _, rules in [*GENERIC.values(), *ONE.values(),
                                                  *MULTI.values()]))
    assert len(CASES) >= 60 and len(named) >= 25
    assert named | {"input_checksum", "input_mismatch", "id_clash", "radius", "table",
                    "deleted_edge_not_in_graph"} == set(RULES)


# --- details -------------------------------------------------------------------------------------


def test_problem_names_file_entry_id_and_field(ds):
    _wrong_distance(ds)
    (p,) = ds.validate().problems
    assert (p.file, p.index, p.id, p.field, p.rule) == (
        "R2R_train.json", 0, episode_id(1, 0), "distance", "distance")
    assert p.describe() == (
        "R2R_train.json: entry 0 (path_id 1000000001000): distance: distance is 5.5, but the "
        "path is 5 m long")


def test_every_problem_is_reported_not_just_the_first(ds):
    _wrong_distance(ds)
    ds.edit_entry(3, lambda e: e.update(distance=0.0))
    _manifest_count(ds)
    report = ds.validate()
    assert [(p.file, p.index, p.rule) for p in report.problems] == [
        ("R2R_train.json", 0, "distance"), ("R2R_train.json", 3, "distance"),
        ("manifest.json", None, "count")]


def test_rejoin_and_detour_details(ds):
    _rejoin_later(ds)
    (p,) = ds.validate().problems
    assert p.detail == ("rejoins at original_path[2] c, but original_path[1] b is nearer to a "
                        "without the edge (3 m, the detour 4 m)")
    assert p.field == "perturbation.rejoin_index"


def test_wrong_graph_is_noticed(ds, tmp_path):
    # the same house without (a, b): the deleted edge of episode 0 is then no edge at all
    conn = tmp_path / "other"
    write_scan(conn, "house", HOUSE, [e for e in HOUSE_EDGES if e != ("a", "b")])
    report = validate_dataset(ds.dir, connectivity=conn)
    assert {"input_checksum", "deleted_edge_not_in_graph", "walk", "reachability"} <= rules(report)
    (p,) = [p for p in report.problems if p.rule == "input_checksum"]
    assert p.file == str(conn / "house_connectivity.json")


def test_missing_scan_file(ds, tmp_path):
    (tmp_path / "empty").mkdir()
    report = validate_dataset(ds.dir, connectivity=tmp_path / "empty")
    assert rules(report) == {"unknown_scan"} and len(report.problems) == 1


def test_annotation_inputs(ds):
    assert ds.validate(annotations=ds.inputs).valid
    train = ds.inputs / "R2R_train.json"
    entries = load(train)
    entries[1]["instructions"][0] = "go left"
    train.write_bytes(orjson.dumps(entries))
    report = ds.validate(annotations=ds.inputs)
    assert rules(report) == {"input_checksum", "input_mismatch"}
    mismatched = [p for p in report.problems if p.rule == "input_mismatch"]
    assert [(p.index, p.detail) for p in mismatched] == [
        (2, "field 'instructions' is not the input entry's"),
        (3, "field 'instructions' is not the input entry's")]


def test_annotation_input_not_there_is_a_note(ds, tmp_path):
    (tmp_path / "none").mkdir()
    report = ds.validate(annotations=tmp_path / "none")
    assert report.valid
    assert report.notes[0] == (f"split train: R2R_train.json is not in {tmp_path / 'none'}, so "
                               "it was not checked against its input")


def test_radius_rule(house_inputs, tmp_path):
    ds = make_dataset(house_inputs, tmp_path, radius=1.5)
    m = ds.manifest()  # claim a tighter r: sqrt(2) m alternatives no longer pass
    m["config"]["radius"] = 1.2
    m["config_sha256"] = hashlib.sha256(dumps_meta(m["config"])).hexdigest()
    m["radius_per_scan"] = {"house": 1.2}
    ds.write_manifest(m)
    report = ds.validate()
    assert rules(report) == {"radius"} and len(report.problems) == 6  # every episode
    assert report.problems[0].detail == (
        "perturbation.radius is 1.5, but the manifest's r for scan house is 1.2; no other "
        "neighbour of a lies within r = 1.2 m of b (the nearest: 1.414214 m)")


def test_nearest_alternative_is_recomputed(house_inputs, tmp_path):
    ds = make_dataset(house_inputs, tmp_path, radius=1.5)
    ds.edit_entry(0, lambda e: e["perturbation"].update(nearest_alternative=1.0))
    report = ds.validate()
    assert rules(report) == {"radius"}
    assert validate_dataset(ds.dir).valid  # without the graph, 1.0 < r is all one can see


def test_mean_radius_per_scan_is_recomputed(house_inputs, tmp_path):
    ds = make_dataset(house_inputs, tmp_path, radius="mean")
    m = ds.manifest()
    m["radius_per_scan"]["house"] = 1.1
    ds.write_manifest(m)
    report = ds.validate()
    assert rules(report) == {"radius"}
    assert report.problems[0].detail == (
        "radius_per_scan gives r = 1.1 m for scan house, but the mean edge length of its graph "
        "is 1 m")


def test_extra_file_is_a_note(ds):
    (ds.dir / "README.txt").write_text("hello")
    report = ds.validate()
    assert report.valid and report.notes == ["not listed in manifest.json: README.txt"]


def test_raise_if_invalid(ds):
    ds.validate().raise_if_invalid()
    _wrong_distance(ds)
    with pytest.raises(ValidationError, match=r"^1 problem found in "):
        ds.validate().raise_if_invalid()


# --- stats.json ----------------------------------------------------------------------------------


@pytest.fixture
def stats_schema(tmp_path, monkeypatch):
    """An installation whose stats schema asks for a schema_version and a source."""
    d = tmp_path / "schemas"
    d.mkdir()
    for name in ("entry", "manifest", "deletable_edges"):
        shutil.copy(ROOT / "schemas" / f"{name}.schema.json", d)
    (d / "stats.schema.json").write_bytes(orjson.dumps({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://example.org/stats.schema.json",
        "type": "object", "required": ["schema_version", "source"],
        "properties": {"schema_version": {"type": "string"}},
    }))
    monkeypatch.setattr(schemas, "schema_dir", lambda: d)
    schemas.clear_cache()
    yield d
    schemas.clear_cache()


def test_stats_json_is_checked(ds, stats_schema):
    sha = hashlib.sha256((ds.dir / "manifest.json").read_bytes()).hexdigest()
    stats = {"schema_version": "1.0.0", "source": {"manifest_sha256": sha}}
    (ds.dir / "stats.json").write_bytes(orjson.dumps(stats))
    assert ds.validate().valid
    (ds.dir / "stats.json").write_bytes(orjson.dumps({"schema_version": 1, "source": {
        "manifest_sha256": "0" * 64}}))
    report = ds.validate()
    assert [(p.file, p.rule, p.field) for p in report.problems] == [
        ("stats.json", "schema", "schema_version"),
        ("stats.json", "checksum", "source.manifest_sha256")]


def test_stats_json_without_a_stats_schema_is_a_note(ds, stats_schema):
    (stats_schema / "stats.schema.json").unlink()
    schemas.clear_cache()
    (ds.dir / "stats.json").write_text("{}")
    report = ds.validate()
    assert report.valid
    assert report.notes == ["stats.json not checked: this pp_r2r has no stats schema"]


# --- the schemas -------------------------------------------------------------------------------


def test_manifest_names_the_installed_schemas(ds):
    m = ds.manifest()
    assert m["schema"] == load(ROOT / "schemas" / "manifest.schema.json")["$id"]
    assert m["entry_schema"] == load(ROOT / "schemas" / "entry.schema.json")["$id"]


# --- K >= 2 in detail ---------------------------------------------------------------------------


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


@pytest.mark.parametrize("ds", [2], indirect=True)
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


@pytest.mark.parametrize("ds", [2], indirect=True)
def test_rejoin_details_k2(ds):
    _rejoin_not_nearest(ds)
    (p,) = ds.validate().problems
    assert p.field == "perturbation.detours[0].rejoin_index"
    assert p.detail == ("rejoins at original_path[1] b, but original_path[2] c is nearer to f "
                        "without the deleted edges (2 m, the detour 3 m)")


@pytest.mark.parametrize("ds", [2], indirect=True)
def test_set_details(ds):
    _set_verdict(ds)
    report = ds.validate()
    assert [(p.file, p.index, p.rule, p.field) for p in report.problems] == [
        (TABLE, 3, "reachability", "sets[2]"), (TABLE, 3, "opa_mismatch", "sets[2]"),
        ("manifest.json", None, "count", "splits[0].sets_rejected")]
    assert report.problems[0].detail == (
        "set [1, 2] qualifies (reason null), but without its 2 edges the goal d cannot be "
        "reached from g, the cut point of step 2")


@pytest.mark.parametrize("ds", [2], indirect=True)
def test_missing_set_details(ds):
    _missing_set(ds)
    table = next(p for p in ds.validate().problems if p.rule == "table")
    assert table.detail == ("sets are not the sets of 2 of the deletable steps [0, 1, 2] in "
                            "lexicographic order: missing [0, 2]")


@pytest.mark.parametrize("ds", [2], indirect=True)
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


@pytest.mark.parametrize("ds", [2], indirect=True)
def test_what_only_the_graphs_show(ds):
    report = validate_dataset(ds.dir)
    assert report.valid and not report.graph_checks
    _rejoin_not_nearest(ds)
    assert validate_dataset(ds.dir).valid  # only the graph shows that c is nearer
    _detour_without_one_edge(ds)
    assert rules(validate_dataset(ds.dir)) == {"uses_deleted_edge"}


@pytest.mark.parametrize("k", [1, 2])
def test_walk_along_an_edge_twice_validates_clean(tmp_path, k):
    """a-b-f-b-c: step 2 (f, b) is edge_walked_before; a table that says otherwise is caught."""
    write_scan(tmp_path / "conn", "house", HOUSE, HOUSE_EDGES)
    f = write_json(tmp_path / "R2R_train.json", [house_entry(1, ["a", "b", "f", "b", "c"])])
    r = build_dataset(tmp_path / "conn", [parse_annotation_arg(str(f))], tmp_path / "out",
                      radius="none", deletions=k)
    report = validate_dataset(r.directory, connectivity=tmp_path / "conn")
    assert report.valid, format_text(report)
    table = r.directory / "deletable_edges" / "R2R_train.json"
    records = orjson.loads(table.read_bytes())
    assert records[0]["steps"][2]["reason"] == "edge_walked_before"
    records[0]["steps"][1]["reason"] = "edge_walked_before"  # step 1 is the edge's first walk
    records[0]["steps"][1]["deletable"] = False
    table.write_bytes(orjson.dumps(records))
    report = validate_dataset(r.directory, connectivity=tmp_path / "conn")
    assert any(p.rule == "table" and "first at step 1" in p.detail for p in report.problems)


# --- the real data -------------------------------------------------------------------------------

_REPEAT = pytest.mark.oracle  # a further combination of options that validates as clean as the
# others do: make test-oracle runs them (the policies' real builds are test_policies' too). make
# test keeps the paper's build, the replan build with its engaged checks, and --consecutive.
REAL = [  # deletions, gt_policy, consecutive, splits, radius
    (1, "rejoin", False, ("train", "val_seen", "val_unseen", "test"), "none"),
    pytest.param(1, "rejoin", False, ("train", "val_seen", "val_unseen", "test"), "mean",
                 marks=_REPEAT),
    pytest.param(2, "rejoin", False, ("val_seen", "val_unseen"), "none", marks=_REPEAT),
    pytest.param(3, "rejoin", False, ("val_seen", "val_unseen"), "mean", marks=_REPEAT),
    pytest.param(2, "local-detour", False, ("val_seen",), "mean", marks=_REPEAT),
    (2, "replan", False, ("val_seen",), "none"),
    pytest.param(3, "local-detour", False, ("val_seen",), "none", marks=_REPEAT),
    pytest.param(3, "replan", False, ("val_seen",), "mean", marks=_REPEAT),
    (2, "rejoin", True, ("val_seen", "val_unseen"), "none"),
    pytest.param(3, "local-detour", True, ("val_seen",), "mean", marks=_REPEAT),
]


@pytest.mark.realdata
@pytest.mark.parametrize("deletions, policy, consecutive, splits, radius", REAL)
def test_real_builds_validate_clean(real_data, golden_build, tmp_path, deletions, policy,
                                    consecutive, splits, radius):
    if (deletions, policy, consecutive, len(splits)) == (1, "rejoin", False, 4):
        directory = golden_build(radius)  # the session's build of tests/golden.py: not changed
    else:
        files = [parse_annotation_arg(str(real_data / "R2R" / f"R2R_{s}.json")) for s in splits]
        directory = build_dataset(real_data / "connectivity", files, tmp_path, radius=radius,
                                  deletions=deletions, gt_policy=policy,
                                  consecutive=consecutive).directory
    manifest = orjson.loads((directory / "manifest.json").read_bytes())
    with_inputs = (deletions, policy, consecutive) in ((1, "rejoin", False), (2, "rejoin", False))
    report = validate_dataset(directory, connectivity=real_data / "connectivity",
                              annotations=real_data / "R2R" if with_inputs else None)
    assert report.problems[:5] == []
    episodes = sum(s["num_examples"] for s in manifest["splits"])
    assert report.entries_checked == episodes > 0
    assert report.input_paths_checked == sum(s["num_input_paths"]
                                             for s in manifest["splits"])
    if deletions == 1:
        assert report.scans_checked == 90 and report.input_paths_checked == 4675 + 340 + 783 + 1391
        assert episodes == (22981 if radius == "none" else 16723)
    entries = load(directory / "R2R_val_seen.json")
    assert {len(e["perturbation"].get("steps", [0])) for e in entries} == {deletions}
    if (deletions, policy) == (2, "replan"):
        # the checks engage on real data: these episodes are not the rejoin policy's
        reseal_config(Dataset(directory, None, None), gt_policy="rejoin")
        report = validate_dataset(directory, connectivity=real_data / "connectivity",
                                  workers=1)
        assert rules(report) == {"policy", "rejoin_not_nearest"}
        # two processes: the same problems, in the same order
        assert validate_dataset(directory, connectivity=real_data / "connectivity",
                                workers=2).problems == report.problems
        assert sum(p.rule == "policy" for p in report.problems) == episodes
