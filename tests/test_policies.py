"""Ground-truth policies (``--gt-policy``): rejoin (Eq. 2-3), local-detour and replan.

The hand-worked cases use two small scans:

``loop`` (positions in metres; every edge is the Euclidean distance)::

    a(0,0) --- b(1,0) --- c(2,0) --- d(3,0)
        \\                /         /
         x(1,-1) -------'---------'        edges a-b, b-c, c-d, a-x, x-c, x-d

    a-b = b-c = c-d = 1, a-x = x-c = sqrt 2, x-d = sqrt 5

and the ``house`` of ``conftest.py`` (unit grid), where equal-length routes meet.
"""

from __future__ import annotations

import math

import networkx as nx
import orjson
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from pp_r2r.builder import build_dataset
from pp_r2r.core.ids import episode_id
from pp_r2r.cli import cli
from pp_r2r.core.nx_functions import perturbations, perturbed_gt_path
from pp_r2r.core.perturb import POLICIES, Perturber
from pp_r2r.core.search import LENGTH_TOL
from pp_r2r.stats import dataset_stats
from pp_r2r.validate import validate_dataset

from conftest import HOUSE, HOUSE_EDGES, house_entry, sources, write_json, write_scan

from test_perturb import graph_and_path
from test_validate import Dataset

S2, S5 = math.sqrt(2), math.sqrt(5)
LOOP = {"a": (0, 0), "b": (1, 0), "c": (2, 0), "d": (3, 0), "x": (1, -1)}
LOOP_EDGES = [("a", "b"), ("b", "c"), ("c", "d"), ("a", "x"), ("x", "c"), ("x", "d")]


def graph(positions, edges):
    G = nx.Graph()
    for n, (x, y) in positions.items():
        G.add_node(n, position=(x, y, 1.5))
    for a, b in edges:
        G.add_edge(a, b, weight=math.dist(positions[a], positions[b]))
    return G


def load(path):
    return orjson.loads(path.read_bytes())


# --- hand-worked paths ---------------------------------------------------------------------------

# loop, path a-b-c-d.
# Step 0, a-b cut. From a without a-b: x sqrt2, c 2 sqrt2 (via x), b 2 sqrt2 + 1 (via c),
#   d min(sqrt2 + sqrt5, 2 sqrt2 + 1) = sqrt2 + sqrt5 = 3.650 (via x).
#   rejoin: candidates b 3.828, c 2.828, d 3.650 -> c (index 2): a-x-c + d, 2 sqrt2 + 1.
#   local-detour: must reach b (index 1): a-x-c-b + c-d, 2 sqrt2 + 1 + 2.
#   replan: shortest a -> d: a-x-d, sqrt2 + sqrt5.
# Step 1, b-c cut. From b: a 1, x 1 + sqrt2, c 1 + 2 sqrt2 (via x), d 1 + sqrt2 + sqrt5.
#   rejoin: c 3.828 < d 4.650 -> c (index 2): a-b-a-x-c-d, 2 + 2 sqrt2 + 1; local-detour too.
#   replan: b-a-x-d: a-b-a-x-d, 2 + sqrt2 + sqrt5.
# Step 2, c-d cut: the goal is the only candidate, so every policy gives c-x-d: a-b-c-x-d.
LOOP_CASES = {
    "rejoin": [
        (0, ("a", "x", "c", "d"), 2, 2 * S2 + 1),
        (1, ("a", "b", "a", "x", "c", "d"), 2, 3 + 2 * S2),
        (2, ("a", "b", "c", "x", "d"), 3, 2 + S2 + S5),
    ],
    "local-detour": [
        (0, ("a", "x", "c", "b", "c", "d"), 1, 2 * S2 + 3),
        (1, ("a", "b", "a", "x", "c", "d"), 2, 3 + 2 * S2),
        (2, ("a", "b", "c", "x", "d"), 3, 2 + S2 + S5),
    ],
    "replan": [
        (0, ("a", "x", "d"), 3, S2 + S5),
        (1, ("a", "b", "a", "x", "d"), 3, 2 + S2 + S5),
        (2, ("a", "b", "c", "x", "d"), 3, 2 + S2 + S5),
    ],
}


@pytest.mark.parametrize("policy", POLICIES)
def test_loop_by_hand(policy):
    G = graph(LOOP, LOOP_EDGES)
    got = [(r.step, r.path, r.rejoin_index, r.length)
           for r in perturbations(G, ["a", "b", "c", "d"], policy=policy)]
    assert got == [(t, p, m, pytest.approx(length)) for t, p, m, length in LOOP_CASES[policy]]


def test_loop_detours_by_hand():
    G = graph(LOOP, LOOP_EDGES)
    r = perturbed_gt_path(G, ["a", "b", "c", "d"], 0, "local-detour")
    assert (r.rejoin_node, r.detour, r.detour_length) == (
        "b", ("a", "x", "c", "b"), pytest.approx(2 * S2 + 1))
    r = perturbed_gt_path(G, ["a", "b", "c", "d"], 0, "replan")
    assert (r.rejoin_node, r.detour, r.detour_length) == (
        "d", ("a", "x", "d"), pytest.approx(S2 + S5))


def test_house_ties_follow_dijkstra_order():
    G = graph(HOUSE, HOUSE_EDGES)
    # e-f-g, e-f cut. From e: a 1, b 2, then c and f both 3 (b's neighbours in file order:
    # a, c, f, so c is settled first), then g 4 via c (first) or via f. rejoin: f (3) beats
    # g (4): e-a-b-f-g. replan wants g: the tie goes to the first settled, via c: e-a-b-c-g.
    assert perturbed_gt_path(G, ["e", "f", "g"], 0, "rejoin").path == ("e", "a", "b", "f", "g")
    assert perturbed_gt_path(G, ["e", "f", "g"], 0, "local-detour").path == (
        "e", "a", "b", "f", "g")
    assert perturbed_gt_path(G, ["e", "f", "g"], 0, "replan").path == ("e", "a", "b", "c", "g")
    # f-b-c, f-b cut. From f: e and g 1, a and c 2, b 3 (via a, settled before c). rejoin
    # and replan: c (2), f-g-c. local-detour must reach b: f-e-a-b, then c: 4 m.
    assert perturbed_gt_path(G, ["f", "b", "c"], 0, "rejoin").path == ("f", "g", "c")
    assert perturbed_gt_path(G, ["f", "b", "c"], 0, "replan").path == ("f", "g", "c")
    r = perturbed_gt_path(G, ["f", "b", "c"], 0, "local-detour")
    assert (r.path, r.rejoin_index, r.length) == (("f", "e", "a", "b", "c"), 1, 4.0)


def test_local_detour_on_a_path_that_reuses_the_cut_edge():
    # a-b-c-b-d revisits b; cutting (b, c) at step 1, c (index 2) is no candidate: the rest
    # c-b-d walks the cut edge again. local-detour takes the first candidate, b at index 3:
    # from b to b is the empty detour, so the path is a-b-d.
    G = nx.Graph([("a", "b"), ("b", "c"), ("c", "y"), ("y", "b"), ("b", "d")], weight=1.0)
    r = perturbed_gt_path(G, ["a", "b", "c", "b", "d"], 1, "local-detour")
    assert (r.path, r.rejoin_index, r.detour) == (("a", "b", "d"), 3, ("b",))


def test_unknown_policy_is_an_error(house_inputs, tmp_path):
    G = graph(LOOP, LOOP_EDGES)
    with pytest.raises(ValueError, match="unknown ground-truth policy 'detour'"):
        Perturber(G, policy="detour")
    conn, files = house_inputs
    with pytest.raises(ValueError, match="expected one of rejoin, local-detour, replan"):
        build_dataset(conn, sources(files), tmp_path / "out", gt_policy="nearest")


def test_deletability_does_not_depend_on_the_policy():
    G = graph(HOUSE, HOUSE_EDGES)
    for path in (["a", "b", "c", "d", "t"], ["e", "f", "g", "c", "b"], ["f", "b", "c"]):
        steps = {q: [r.step for r in perturbations(G, path, 1.5, q)] for q in POLICIES}
        assert steps["rejoin"] == steps["local-detour"] == steps["replan"]


# --- properties ----------------------------------------------------------------------------------


@st.composite
def graph_and_walk(draw):
    """A random graph and a random walk on it (may revisit nodes and edges)."""
    G, path = draw(graph_and_path())
    walk = [path[0]]
    for _ in range(draw(st.integers(1, 8))):
        walk.append(draw(st.sampled_from(sorted(G[walk[-1]]))))
    return G, walk


def check_policies(G, path):
    ps = {q: Perturber(G, policy=q) for q in POLICIES}
    N = len(path) - 1
    simple = len(set(path)) == len(path)
    for t in range(N):
        u, v = path[t], path[t + 1]
        H = nx.restricted_view(G, [], [(u, v), (v, u)])
        got = {q: p.perturb(path, t) for q, p in ps.items()}
        # the same steps are deletable under every policy
        assert len({r is None for r in got.values()}) == 1
        if got["rejoin"] is None:
            continue
        for q, r in got.items():
            new, m = r.path, r.rejoin_index
            # a walk from the start to the goal that never uses the cut edge (a step along an
            # edge the walk took before is not deletable: p[0..t] is kept as it is)
            assert new[0] == path[0] and new[-1] == path[-1]
            assert all(G.has_edge(a, b) for a, b in zip(new, new[1:]))
            assert {u, v} not in [{a, b} for a, b in zip(new, new[1:])], q
            # p[0..t-1] + detour + p[m+1..N], the detour a shortest v_t - p[m] path without it
            assert new == (*path[:t], *r.detour, *path[m + 1:])
            assert r.detour[0] == u and r.detour[-1] == path[m] == r.rejoin_node
            assert r.detour_length == pytest.approx(nx.dijkstra_path_length(H, u, path[m]))
            assert r.length == pytest.approx(nx.path_weight(G, new, "weight"))
        if simple:
            assert got["local-detour"].rejoin_index == t + 1
        assert got["replan"].rejoin_index == N
        # rejoin's detour is the shortest to any candidate; replan's whole path the shortest
        # of all that follow p to v_t and then avoid the cut edge
        assert got["rejoin"].detour_length <= got["local-detour"].detour_length + LENGTH_TOL
        assert got["rejoin"].detour_length <= got["replan"].detour_length + LENGTH_TOL
        assert got["replan"].length <= got["rejoin"].length + 1e-6
        assert got["replan"].length <= got["local-detour"].length + 1e-6


@pytest.mark.slow  # many random graphs against networkx: make test-fast leaves it out
@settings(max_examples=200, deadline=None)
@given(graph_and_path())
def test_policy_properties_on_shortest_paths(case):
    check_policies(*case)


@pytest.mark.slow  # many random graphs against networkx: make test-fast leaves it out
@settings(max_examples=200, deadline=None)
@given(graph_and_walk())
def test_policy_properties_on_walks(case):
    check_policies(*case)


# --- the build, validate, stats, eval -------------------------------------------------------------


@pytest.fixture
def loop_inputs(tmp_path):
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    write_scan(conn, "loop", LOOP, LOOP_EDGES)
    train = write_json(tmp_path / "R2R_train.json", [
        house_entry(1, ["a", "b", "c", "d"]),
        house_entry(2, ["e", "f", "g"]),
        dict(house_entry(4, ["a", "b", "c", "d"]), scan="loop"),
    ])
    val = write_json(tmp_path / "R2R_val_seen.json", [house_entry(7, ["f", "b", "c"])])
    return conn, [train, val]


def build(inputs, tmp_path, policy, **kw):
    conn, files = inputs
    return build_dataset(conn, sources(files), tmp_path / policy, radius="none", gt_policy=policy,
                         **kw)


@pytest.mark.parametrize("policy", POLICIES)
def test_build_records_the_policy_and_validates(loop_inputs, tmp_path, policy):
    result = build(loop_inputs, tmp_path, policy)
    assert result.manifest["config"]["gt_policy"] == policy
    train = load(result.directory / "R2R_train.json")
    assert {e["perturbation"]["policy"] for e in train} == {policy}
    loop = {e["path_id"]: e for e in train if e["scan"] == "loop"}
    want = {episode_id(4, t): (list(p), m) for t, p, m, _ in LOOP_CASES[policy]}
    assert {k: (e["path"], e["perturbation"]["rejoin_index"]) for k, e in loop.items()} == want
    report = validate_dataset(result.directory, connectivity=loop_inputs[0],
                              annotations=tmp_path)
    assert report.problems == []


def test_cli_gt_policy(loop_inputs, tmp_path):
    conn, files = loop_inputs
    r = CliRunner().invoke(cli, ["build", "--connectivity", str(conn), *map(str, files),
                                 "--radius", "none", "--gt-policy", "replan", "--out",
                                 str(tmp_path / "out"), "--quiet"])
    assert r.exit_code == 0, r.output
    d = tmp_path / "out" / "pp_r2r" / "1.0.0"
    assert load(d / "manifest.json")["config"]["gt_policy"] == "replan"
    api = build(loop_inputs, tmp_path, "replan")
    assert (d / "R2R_train.json").read_bytes() == (api.directory / "R2R_train.json").read_bytes()
    r = CliRunner().invoke(cli, ["build", "--connectivity", str(conn), *map(str, files),
                                 "--gt-policy", "nearest", "--out", str(tmp_path / "bad")])
    assert r.exit_code == 2 and "'nearest' is not one of" in r.output


def test_policies_differ_only_where_expected(loop_inputs, tmp_path):
    built = {q: load(build(loop_inputs, tmp_path, q).directory / "R2R_train.json")
             for q in POLICIES}
    tables = {q: (tmp_path / q / "pp_r2r" / "1.0.0" / "deletable_edges" / "R2R_train.json")
              .read_bytes() for q in POLICIES}
    assert tables["rejoin"] == tables["local-detour"] == tables["replan"]
    ids = {q: [e["path_id"] for e in es] for q, es in built.items()}
    assert ids["rejoin"] == ids["local-detour"] == ids["replan"]


def test_validate_catches_a_policy_mismatch(loop_inputs, tmp_path):
    result = build(loop_inputs, tmp_path, "replan")
    ds = Dataset(result.directory, loop_inputs[0], tmp_path)
    assert ds.validate().problems == []
    # claim rejoin in the manifest (config_sha256 resealed): the loop's step 0 episode rejoins
    # at the goal d (index 3), but c (index 2) is nearer; every entry's policy now disagrees
    m = ds.manifest()
    m["config"]["gt_policy"] = "rejoin"
    import hashlib

    from pp_r2r.io.jsonio import dumps_meta
    m["config_sha256"] = hashlib.sha256(dumps_meta(m["config"])).hexdigest()
    ds.write_manifest(m)
    # Under rejoin (by hand): house a-b-c-d step 0 rejoins at b (1, replan: 3), step 1 at c
    # (2, replan: 3); e-f-g step 0 at f (1, replan: 2), step 1 at the goal g either way; loop
    # steps 0 and 1 at c (2, replan: 3), step 2 at the goal. val f-b-c: c, the goal, both steps.
    report = ds.validate()
    assert {p.rule for p in report.problems} == {"policy", "rejoin_not_nearest"}
    nearest = [p for p in report.problems if p.rule == "rejoin_not_nearest"]
    assert [p.id for p in nearest] == [episode_id(1, 0), episode_id(1, 1), episode_id(2, 0),
                                       episode_id(4, 0), episode_id(4, 1)]
    assert len([p for p in report.problems if p.rule == "policy"]) == 7 + 2


def test_validate_catches_a_wrong_rejoin_under_local_detour(loop_inputs, tmp_path):
    result = build(loop_inputs, tmp_path, "local-detour")
    ds = Dataset(result.directory, loop_inputs[0], tmp_path)
    train = load(ds.dir / "R2R_train.json")
    k = next(i for i, e in enumerate(train) if e["path_id"] == episode_id(4, 0))

    def rejoin_at_c(e):  # the rejoin policy's answer, a-x-c-d: right for rejoin, not here
        e["path"] = ["a", "x", "c", "d"]
        e["distance"] = 2 * S2 + 1
        e["perturbation"].update(rejoin_index=2, rejoin_node="c", detour=["a", "x", "c"],
                                 detour_length=2 * S2)

    ds.edit_entry(k, rejoin_at_c)
    report = ds.validate()
    assert [(p.rule, p.id, p.field) for p in report.problems] == [
        ("rejoin_not_nearest", episode_id(4, 0), "perturbation.rejoin_index")]
    assert "the local-detour policy rejoins at original_path[1] b" in report.problems[0].detail


def test_validate_reads_an_old_manifest_as_rejoin(loop_inputs, tmp_path):
    result = build(loop_inputs, tmp_path, "rejoin")
    ds = Dataset(result.directory, loop_inputs[0], tmp_path)
    m = ds.manifest()
    del m["config"]["gt_policy"]
    import hashlib

    from pp_r2r.io.jsonio import dumps_meta
    m["config_sha256"] = hashlib.sha256(dumps_meta(m["config"])).hexdigest()
    ds.write_manifest(m)

    def drop(entries):
        for e in entries:
            del e["perturbation"]["policy"]

    ds.edit("R2R_train.json", drop)
    assert ds.validate().problems == []


def test_stats_see_the_policy(loop_inputs, tmp_path):
    # train: house a-b-c-d steps 0, 1 (c-d is a bridge); e-f-g steps 0, 1; loop a-b-c-d
    # steps 0, 1, 2: 7 episodes
    stats = {q: dataset_stats(build(loop_inputs, tmp_path, q).directory) for q in POLICIES}
    det = {q: next(s for s in st_["splits"] if s["name"] == "train")["detours"]
           for q, st_ in stats.items()}
    assert {q: d["episodes"] for q, d in det.items()} == dict.fromkeys(POLICIES, 7)
    assert det["replan"]["rejoin_at_goal"] == {"count": 7, "pct": 100.0}
    assert det["local-detour"]["rejoin_at_next"] == {"count": 7, "pct": 100.0}
    # rejoin, by hand: rejoins at b, c; f, g; c (offset 2), c, d. At the next node: all but
    # the loop's step 0; at the goal: e-f-g step 1 and the loop's step 2.
    assert det["rejoin"]["rejoin_at_next"]["count"] == 6
    assert det["rejoin"]["rejoin_at_goal"]["count"] == 2


def test_eval_oracle_on_a_replan_build(loop_inputs, tmp_path):
    conn, _ = loop_inputs
    d = build(loop_inputs, tmp_path, "replan").directory
    r = CliRunner().invoke(cli, [
        "eval", "--dataset", str(d), "--split", "train", "--oracle", "--connectivity", str(conn),
        "--format", "json"])
    assert r.exit_code == 0, r.output
    s = orjson.loads(r.stdout)
    assert (s["metrics"]["SR"], s["metrics"]["NE"]) == (100.0, 0.0)


def test_render_a_local_detour_episode(loop_inputs, tmp_path):
    conn, _ = loop_inputs
    d = build(loop_inputs, tmp_path, "local-detour").directory
    out = tmp_path / "e.svg"
    r = CliRunner().invoke(cli, [
        "render", str(d), "--id", str(episode_id(4, 0)), "-o", str(out), "--connectivity",
        str(conn)])
    assert r.exit_code == 0, r.output
    assert "detour" in out.read_text()


# --- real data -----------------------------------------------------------------------------------


@pytest.mark.parametrize("policy", ["local-detour", "replan"])
def test_real_val_unseen_builds_validate_clean(real_data, tmp_path, policy):
    ann = real_data / "R2R" / "R2R_val_unseen.json"
    result = build_dataset(real_data / "connectivity", sources([ann]), tmp_path, radius="mean",
                           gt_policy=policy)
    report = validate_dataset(result.directory, connectivity=real_data / "connectivity")
    assert report.problems == []
    entries = load(result.directory / "R2R_val_unseen.json")
    if policy == "replan":
        assert all(e["perturbation"]["rejoin_index"] == len(e["original_path"]) - 1
                   for e in entries)
    else:
        assert all(e["perturbation"]["rejoin_index"] == e["perturbation"]["step"] + 1
                   for e in entries)


def test_a_walk_along_an_edge_twice():
    """House, a-b-f-b-c: the walk goes b-f and back.

    step 0 (a, b): from a, f is nearest (2 m, a-e-f): a-e-f-b-c.
    step 1 (b, f): the rest f-b-c walks the edge again, so the candidates start at index 3,
      b itself, 0 m away: the one-node detour (b), and the path a-b-c.
    step 2 (f, b): the walk went along this edge at step 1: edge_walked_before.
    step 3 (b, c): from b, c is 3 m away (b-f-g-c): a-b-f-b-f-g-c.
    """
    G = graph(HOUSE, HOUSE_EDGES)
    got = Perturber(G).evaluate_path(["a", "b", "f", "b", "c"])
    assert [reason for reason, _ in got] == [None, None, "edge_walked_before", None]
    assert [(r.path, r.rejoin_index, r.detour, r.length) for _, r in got if r] == [
        (("a", "e", "f", "b", "c"), 2, ("a", "e", "f"), 4.0),
        (("a", "b", "c"), 3, ("b",), 2.0),
        (("a", "b", "f", "b", "f", "g", "c"), 4, ("b", "f", "g", "c"), 6.0),
    ]
