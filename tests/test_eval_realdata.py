"""``evaluate`` on the real val splits, built with one and with two deleted edges per episode:
ground-truth paths score full marks, every score equals an independent implementation (networkx
and plain loops), and walks along the original R2R paths meet every deleted edge."""

from __future__ import annotations

import math
import random

import networkx as nx
import orjson
import pytest

from conftest import write_json
from pp_r2r.builder import build_dataset
from pp_r2r.evaluate import evaluate
from pp_r2r.io.annotations import parse_annotation_arg
from pp_r2r.io.connectivity import ConnectivityStore

pytestmark = pytest.mark.realdata


@pytest.fixture(scope="module")
def real(real_data, tmp_path_factory):
    """``{K: dataset}``: val_seen and val_unseen with one deletion, val_seen with two, each
    with --radius none; ``{"k2-" + policy: dataset}`` for every ground-truth policy of K = 2."""
    r2r = real_data / "R2R"
    out = tmp_path_factory.mktemp("pp")
    conn = real_data / "connectivity"
    both = [parse_annotation_arg(str(r2r / f"R2R_{s}.json")) for s in ("val_seen", "val_unseen")]
    seen = both[:1]
    built = {1: build_dataset(conn, both, out / "k1", radius="none").directory}
    for policy in ("rejoin", "local-detour", "replan"):
        built[f"k2-{policy}"] = build_dataset(conn, seen, out / policy, radius="none",
                                              deletions=2, gt_policy=policy).directory
    built[2] = built["k2-rejoin"]
    return built


def steps(vps):
    return [[v, 0.0, 0.0] for v in vps]


def along(entries, field):
    return [{"instr_id": f"{e['path_id']}_{k}", "trajectory": steps(e[field])}
            for e in entries for k in range(len(e["instructions"]))]


def deleted_edges(entry):
    p = entry.get("perturbation")
    if p is None:
        return []
    return p["deleted_edges"] if "deleted_edges" in p else [p["deleted_edge"]]


@pytest.mark.parametrize("graph", ["episode", "full"])
def test_the_oracle_on_val_unseen(real_data, real, graph):
    conn = real_data / "connectivity"
    for dataset, split in ((real[1], "val_unseen"),
                           (real_data / "R2R" / "R2R_val_unseen.json", None)):
        s = evaluate(dataset, split, baseline="oracle", connectivity=conn, graph=graph).summary
        assert s["metrics"]["SR"] == 100.0 and s["metrics"]["NE"] == 0.0
        assert s["metrics"]["nDTW"] == 100.0 and s["invalid_moves"]["total"] == 0
        assert s["num_episodes"] == (3012 * 3 if split else 2349)


@pytest.mark.parametrize("name", ["k2-rejoin", "k2-local-detour", "k2-replan"])
def test_ground_truth_paths_of_two_deletions_score_full_marks(real_data, real, tmp_path, name):
    d = real[name]
    entries = orjson.loads((d / "R2R_val_seen.json").read_bytes())
    assert entries and all(len(e["perturbation"]["deleted_edges"]) == 2 for e in entries)
    preds = write_json(tmp_path / "gt.json", along(entries, "path"))
    # the deleted edges do not depend on the policy (only the ground truth does), so the
    # full graph is scored for one policy
    for graph in ("episode", "full") if name == "k2-rejoin" else ("episode",):
        s = evaluate(d, "val_seen", preds, connectivity=real_data / "connectivity",
                     graph=graph).summary
        m = s["metrics"]
        assert (m["SR"], m["NE"], m["SPL_gt"], m["nDTW"]) == (100.0, 0.0, 100.0, 100.0)
        assert s["invalid_moves"]["total"] == 0 and s["deleted_edge_moves"] == 0
        assert s["num_episodes"] == sum(len(e["instructions"]) for e in entries)
        want: dict = {}
        for e in entries:
            key = (2, len(e["perturbation"]["detours"]))
            want[key] = want.get(key, 0) + len(e["instructions"])
        assert {(g["deletions"], g["detours"]): g["num_episodes"] for g in s["groups"]} == want
        if name == "k2-replan":
            assert list(want) == [(2, 1)]


# The independent implementation: networkx and plain loops, sharing no code with pp_r2r.


def independent_scores(G, entry, vps, cut, policy):
    H = G.copy()
    if cut:
        H.remove_edges_from(deleted_edges(entry))
    blocked = {frozenset(e) for e in deleted_edges(entry)} if cut else set()
    rows = {}

    def d(a, b):
        if a not in rows:
            rows[a] = nx.single_source_dijkstra_path_length(H, a, weight="weight")
        return rows[a][b]

    P = [v for i, v in enumerate(vps) if i == 0 or v != vps[i - 1]]
    invalid = sum(not H.has_edge(a, b) for a, b in zip(P, P[1:]))
    if policy == "refuse":  # the walk ends where its first move along a deleted edge begins
        n = next((i for i in range(1, len(P)) if frozenset(P[i - 1:i + 1]) in blocked), len(P))
        P = P[:n]
    R = entry["path"]
    goal = R[-1]
    tl = sum(H[a][b]["weight"] if H.has_edge(a, b) else d(a, b) for a, b in zip(P, P[1:]))
    ne = d(P[-1], goal)
    oe = min(d(p, goal) for p in P)
    sr = ne < 3.0
    d_sg = d(R[0], goal)
    l_gt = sum(H[a][b]["weight"] for a, b in zip(R, R[1:]))
    table = [[math.inf] * (len(R) + 1) for _ in range(len(P) + 1)]
    table[0][0] = 0.0
    for i in range(1, len(P) + 1):
        for j in range(1, len(R) + 1):
            table[i][j] = d(P[i - 1], R[j - 1]) + min(
                table[i - 1][j], table[i][j - 1], table[i - 1][j - 1])
    ndtw = math.exp(-table[-1][-1] / (3.0 * len(R)))
    pc = sum(math.exp(-min(d(r, p) for p in P) / 3.0) for r in R) / len(R)
    epl = pc * l_gt
    return {
        "trajectory_length": tl, "nav_error": ne, "oracle_error": oe, "success": sr,
        "oracle_success": oe < 3.0, "spl": sr * d_sg / max(tl, d_sg),
        "spl_gt": sr * l_gt / max(tl, l_gt), "ndtw": ndtw, "sdtw": sr * ndtw,
        "cls": pc * epl / (epl + abs(epl - tl)), "num_invalid_moves": invalid,
    }


def make_trajectories(G, entry, rng):
    """Shortest on the full graph, shortest avoiding the deleted edges, and a random walk."""
    H = G.copy()
    cut = deleted_edges(entry)
    H.remove_edges_from(cut)
    start, goal = entry["path"][0], entry["path"][-1]
    walk = [start]
    for _ in range(rng.randint(0, 12)):
        here = walk[-1]
        x = rng.random()
        ends = [e for e in cut if here in e]
        if x < 0.15:
            walk.append(here)  # turn in place
        elif x < 0.25:
            walk.append(rng.choice(sorted(nx.node_connected_component(H, here))))  # a jump
        elif x < 0.35 and ends:
            u, v = rng.choice(ends)
            walk.append(v if here == u else u)  # along a deleted edge
        else:
            walk.append(rng.choice(sorted(H[here])))
    return [nx.dijkstra_path(G, start, goal), nx.dijkstra_path(H, start, goal), walk]


@pytest.mark.parametrize("kind, graph, policy", [
    (1, "episode", "refuse"), (1, "episode", "count"), (1, "full", "refuse"),
    ("r2r", "episode", "refuse"), (2, "episode", "refuse"), (2, "episode", "count"),
    (2, "full", "count")])
def test_val_seen_against_an_independent_implementation(real_data, real, tmp_path, kind,
                                                        graph, policy):
    rng = random.Random(f"{kind}-{graph}")
    source = (real_data / "R2R" / "R2R_val_seen.json" if kind == "r2r"
              else real[kind] / "R2R_val_seen.json")
    entries = rng.sample(orjson.loads(source.read_bytes()), 60 if kind == "r2r" else 100)
    split = write_json(tmp_path / "R2R_val_seen.json", entries)
    store = ConnectivityStore(real_data / "connectivity")
    preds, expected = [], []
    for entry in entries:
        G = store.graph(entry["scan"])
        trajs = make_trajectories(G, entry, rng)
        for k in range(len(entry["instructions"])):
            vps = trajs[k % 3]
            preds.append({"instr_id": f"{entry['path_id']}_{k}",
                          "trajectory": [[v, rng.uniform(0, 6.28), 0.0] for v in vps]})
            expected.append(independent_scores(G, entry, vps, graph == "episode", policy))
    r = evaluate(split, results=preds, connectivity=real_data / "connectivity", graph=graph,
                 invalid_moves=policy)
    assert len(r.episodes) == len(expected)
    assert sum(x["num_invalid_moves"] for x in expected) > 0  # jumps were exercised
    if kind != "r2r" and graph == "episode" and policy == "refuse":  # and refusals
        assert r.summary["invalid_moves"]["refused"] > 0
    for rec, exp in zip(r.episodes, expected):
        for key, value in exp.items():
            assert rec[key] == pytest.approx(value, abs=1e-9), (rec["instr_id"], key)
    n = len(expected)
    means = {k: sum(float(e[k]) for e in expected) / n for k in expected[0]}
    m = r.summary["metrics"]
    assert m["TL"] == pytest.approx(means["trajectory_length"], abs=1e-9)
    assert m["NE"] == pytest.approx(means["nav_error"], abs=1e-9)
    for key, field in [("SR", "success"), ("OSR", "oracle_success"), ("SPL", "spl"),
                       ("SPL_gt", "spl_gt"), ("nDTW", "ndtw"), ("SDTW", "sdtw"), ("CLS", "cls")]:
        assert m[key] == pytest.approx(100 * means[field], abs=1e-7), key


@pytest.mark.parametrize("k", [1, 2])
def test_the_original_path_walks_every_deleted_edge(real_data, real, tmp_path, k):
    """Every move along one of the deleted edges is an invalid ``deleted_edge`` move. Counted
    (``--invalid-moves count``), each is charged its shortest-path distance in the scan graph
    without them; refused (the default), the walk ends where the first one begins (networkx,
    on a sample). The deleted edges of a set do not depend on the policy: ``rejoin`` stands
    for all."""
    d = real[k]
    entries = orjson.loads((d / "R2R_val_seen.json").read_bytes())
    preds = write_json(tmp_path / "orig.json", along(entries, "original_path"))
    conn = real_data / "connectivity"
    r = evaluate(d, "val_seen", preds, connectivity=conn, invalid_moves="count")
    refused = evaluate(d, "val_seen", preds, connectivity=conn)
    by_id = {e["path_id"]: e for e in entries}
    total = 0
    for rec, cut_short in zip(r.episodes, refused.episodes):
        e = by_id[rec["path_id"]]
        pert = e["perturbation"]
        step_of = {frozenset(x): t for x, t in zip(deleted_edges(e), pert.get("steps",
                                                                          [pert.get("step")]))}
        p = e["original_path"]
        moves = [{"trajectory_step": i, "path_step": step_of[frozenset((a, b))], "from": a,
                  "to": b, "reason": "deleted_edge"}
                 for i, (a, b) in enumerate(zip(p, p[1:])) if frozenset((a, b)) in step_of]
        assert len(moves) >= k  # every deleted edge is a step of the original path
        # walking the original path, the deleted step t is the trajectory's step t
        assert set(step_of.values()) <= {m["trajectory_step"] for m in moves}
        assert rec["invalid_moves"] == moves and rec["deleted_edge_moves"] == len(moves)
        assert rec["success"] and rec["nav_error"] == 0.0 and rec["refused_moves"] == 0
        assert cut_short["invalid_moves"] == [dict(moves[0], refused=True), *moves[1:]]
        assert cut_short["refused_moves"] == 1
        total += len(moves)
    for s, refused_moves in ((r.summary, 0), (refused.summary, len(r.episodes))):
        assert s["invalid_moves"] == {
            "total": total, "episodes": len(r.episodes), "deleted_edge": total,
            "not_neighbour": 0, "refused": refused_moves,
            "policy": "count" if refused_moves == 0 else "refuse"}
        assert s["deleted_edge_moves"] == total
        assert s["deleted_edge_trajectories"] == len(r.episodes)
    store = ConnectivityStore(conn)
    counted = {x["path_id"]: x for x in r.episodes}
    stopped = {x["path_id"]: x for x in refused.episodes}
    for e in random.Random(0).sample(entries, 60):
        H = store.graph(e["scan"]).copy()
        H.remove_edges_from(deleted_edges(e))
        p = e["original_path"]
        tl = sum(H[a][b]["weight"] if H.has_edge(a, b)
                 else nx.dijkstra_path_length(H, a, b, weight="weight") for a, b in zip(p, p[1:]))
        rec = counted[e["path_id"]]
        assert rec["trajectory_length"] == pytest.approx(tl, abs=1e-9)
        assert rec["shortest_distance"] == pytest.approx(
            nx.dijkstra_path_length(H, p[0], p[-1], weight="weight"), abs=1e-9)
        assert rec["reference_length"] == pytest.approx(e["distance"], abs=1e-6)
        # refused: the walk up to the near end of the first deleted edge
        t = next(i for i in range(len(p) - 1) if not H.has_edge(p[i], p[i + 1]))
        rec = stopped[e["path_id"]]
        assert rec["trajectory_length"] == pytest.approx(
            sum(H[a][b]["weight"] for a, b in zip(p[:t], p[1:t + 1])), abs=1e-9)
        ne = nx.dijkstra_path_length(H, p[t], p[-1], weight="weight")
        assert rec["nav_error"] == pytest.approx(ne, abs=1e-9)
        assert rec["success"] == (ne < 3.0)
    # on the full graph the same walk is valid, and still counted along the deleted edges
    for policy in ("refuse", "count"):
        f = evaluate(d, "val_seen", preds, connectivity=conn, graph="full",
                     invalid_moves=policy).summary
        assert f["invalid_moves"]["total"] == f["invalid_moves"]["refused"] == 0
        assert f["deleted_edge_moves"] == total and f["metrics"]["SR"] == 100.0


def test_an_agent_that_walks_the_original_paths_of_val_unseen(real_data, real, tmp_path):
    """The acceptance case of the refusal: trajectories along the original R2R paths of the
    paper's val_unseen build scored SR 100 before; refused where the deleted edge begins they
    score under 10 %, each refusal counted and warned about. ``--invalid-moves count`` gives
    the numbers of before."""
    from click.testing import CliRunner

    from pp_r2r.cli import cli

    entries = orjson.loads((real[1] / "R2R_val_unseen.json").read_bytes())
    preds = write_json(tmp_path / "original.json", along(entries, "original_path"))
    base = ["eval", "--dataset", str(real[1]), "--split", "val_unseen", "--connectivity",
            str(real_data / "connectivity"), "--results", str(preds), "--format", "json", "-q"]

    def run(*options):
        result = CliRunner().invoke(cli, [*base, *options])
        assert result.exit_code == 0, result.output
        return orjson.loads(result.stdout), result.stderr

    s, stderr = run()
    assert s["num_episodes"] == 9036 and s["metrics"]["SR"] < 10.0
    assert s["invalid_moves"]["refused"] == s["invalid_moves"]["total"] == 9036
    assert s["invalid_moves"]["policy"] == "refuse"
    assert stderr.startswith("Warning: 9036 of 9036 trajectories move along a deleted edge "
                             "(9036 moves): ")
    assert "scored as if the agent had stopped where the move began" in stderr
    s, _ = run("--invalid-moves", "count")
    m = s["metrics"]
    assert (f"{m['SR']:.2f}", f"{m['SPL']:.2f}", s["invalid_moves"]["total"]) == (
        "100.00", "89.56", 9036)
    s, _ = run("--invalid-moves", "count", "--graph", "full")
    assert (f"{s['metrics']['SPL']:.2f}", s["invalid_moves"]["total"]) == ("99.83", 0)


def test_per_free_episodes_score_as_the_r2r_entries_they_come_from(real_data, real):
    """--results-free on real val_seen: each PP-R2R entry's per-free episode is its original
    R2R entry, so a trajectory scores there exactly as it scores on that R2R entry of
    R2R_val_seen.json (the first PP-R2R entry of each original is compared)."""
    from pp_r2r.results.runs import evaluate_settings

    conn = real_data / "connectivity"
    entries = orjson.loads((real[1] / "R2R_val_seen.json").read_bytes())
    r2r = orjson.loads((real_data / "R2R" / "R2R_val_seen.json").read_bytes())
    first = {}
    for e in entries:
        first.setdefault(e["original_path_id"], e)
    free = along(entries, "path")  # walked without the perturbation, the detour is a detour
    r2r_preds = [{"instr_id": f"{e['path_id']}_{k}",
                  "trajectory": steps(first[e["path_id"]]["path"] if e["path_id"] in first
                                      else e["path"][:1])}
                 for e in r2r for k in range(len(e["instructions"]))]
    both = evaluate_settings(real[1], "val_seen", along(entries, "path"), free,
                             connectivity=conn)
    plain = evaluate(real_data / "R2R" / "R2R_val_seen.json", None, r2r_preds,
                     connectivity=conn)
    by_id = {r["instr_id"]: r for r in plain.episodes}
    free_records = [r for r in both.episodes if r["setting"] == "per-free"]
    assert len(free_records) == both.summary["num_episodes"] == sum(
        len(e["instructions"]) for e in entries)
    pp_by_id = {str(e["path_id"]): e for e in entries}
    compared = 0
    for rec in free_records:
        pid, k = rec["instr_id"].rsplit("_", 1)
        original = pp_by_id[pid]["original_path_id"]
        if str(first[original]["path_id"]) != pid:
            continue
        other = by_id[f"{original}_{k}"]
        for field in ("trajectory_length", "nav_error", "success", "spl", "ndtw", "cls"):
            assert rec[field] == pytest.approx(other[field]), (rec["instr_id"], field)
        compared += 1
    assert compared == sum(len(e["instructions"]) for e in first.values())
    # the per-based half: the ground truth walked scores full marks
    assert both.summary["per-based"]["metrics"]["SR"] == 100.0


def test_groups_by_cut_on_val_unseen(real_data, real):
    """--by cut: the members of each third, counted by a plain loop over the entries (the
    middle of the cut step, in steps, over the original path's steps)."""
    s = evaluate(real[1], "val_unseen", baseline="oracle",
                 connectivity=real_data / "connectivity", by="cut").summary
    entries = orjson.loads((real[1] / "R2R_val_unseen.json").read_bytes())
    counts = {"first third": 0, "middle third": 0, "last third": 0}
    for e in entries:
        middle = (e["perturbation"]["step"] + 0.5) / (len(e["original_path"]) - 1)
        name = "first third" if middle < 1 / 3 else "middle third" if middle < 2 / 3 else \
            "last third"
        counts[name] += len(e["instructions"])
    groups = {g["group"]: g["num_episodes"] for g in s["by"]["groups"]}
    assert groups == counts and sum(groups.values()) == s["num_episodes"] == 9036
