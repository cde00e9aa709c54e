"""PP-NDH on CVDN's real val splits (``../shared/data/NDH``): counts measured independently with
networkx, pinned counts per path field and radius, validated clean, and the baselines."""

from __future__ import annotations

import math

import networkx as nx
import orjson
import pytest

from conftest import sources
from pp_r2r.builder import build_dataset
from pp_r2r.evaluate import evaluate
from pp_r2r.validate import validate_dataset

SPLITS = ("val_seen", "val_unseen")
# (path field, radius) -> split -> (perturbable entries, episodes), as `build` reports them
COUNTS = {
    ("planner_path", "none"): {"val_seen": (359, 1258), "val_unseen": (845, 2590)},
    ("planner_path", "mean"): {"val_seen": (331, 905), "val_unseen": (720, 1677)},
    ("player_path", "none"): {"val_seen": (371, 1816), "val_unseen": (852, 3787)},
    ("player_path", "mean"): {"val_seen": (351, 1281), "val_unseen": (757, 2490)},
    ("trusted_path", "none"): {"val_seen": (369, 1766), "val_unseen": (859, 3739)},
    ("trusted_path", "mean"): {"val_seen": (347, 1264), "val_unseen": (764, 2456)},
}


def _graph(conn, scan) -> nx.Graph:
    """The scan's graph as load_nav_graphs builds it, straight from the JSON."""
    items = orjson.loads((conn / f"{scan}_connectivity.json").read_bytes())
    G = nx.Graph()
    for a in items:
        for j, free in enumerate(a["unobstructed"]):
            b = items[j]
            if free and a["included"] and b["included"]:
                pa, pb = a["pose"], b["pose"]
                G.add_edge(a["image_id"], b["image_id"], weight=math.dist(
                    (pa[3], pa[7], pa[11]), (pb[3], pb[7], pb[11])))
    return G


GOLDEN = {("planner_path", "mean"): "ndh", ("planner_path", "none"): "ndhn",
          ("player_path", "mean"): "ndhp", ("trusted_path", "mean"): "ndht"}
"""The builds that are cases of tests/golden.py (the session builds them once)."""


@pytest.fixture(scope="module")
def builds(real_data, golden_build, tmp_path_factory):
    """(path field, radius) -> the dataset directory of the NDH val splits built so."""
    out = tmp_path_factory.mktemp("ndh")
    files = [real_data / "NDH" / f"{s}.json" for s in SPLITS]
    return {key: golden_build(GOLDEN[key]) if key in GOLDEN else
            build_dataset(real_data / "connectivity", sources(files), out, radius=key[1],
                          path_field=key[0], name=f"{key[0]}_{key[1]}").directory
            for key in COUNTS}


def test_planner_path_counts_measured_with_networkx(real_data):
    """Algorithm 1 with no radius rule: a step is deletable when, without its edge, the path's
    last viewpoint is reachable from its near end."""
    graphs: dict = {}
    found = {}
    for split in SPLITS:
        entries = orjson.loads((real_data / "NDH" / f"{split}.json").read_bytes())
        perturbable = 0
        for e in entries:
            G = graphs.get(e["scan"]) or graphs.setdefault(
                e["scan"], _graph(real_data / "connectivity", e["scan"]))
            p, ok = e["planner_path"], False
            for t in range(len(p) - 1):
                w = G[p[t]][p[t + 1]]["weight"]
                G.remove_edge(p[t], p[t + 1])
                ok = ok or nx.has_path(G, p[t], p[-1])
                G.add_edge(p[t], p[t + 1], weight=w)
            perturbable += ok
        found[split] = (perturbable, len(entries))
    assert found == {"val_seen": (359, 382), "val_unseen": (845, 907)}


def test_counts_per_path_field_and_radius_validate_clean(builds, real_data):
    """Each build's counts, and validate (two processes on one build, one on the others: that
    the two give the same report is test_validate_parallel's) finds nothing wrong."""
    for key, want in COUNTS.items():
        manifest = orjson.loads((builds[key] / "manifest.json").read_bytes())
        got = {s["name"]: (s["num_perturbable_paths"], s["num_examples"])
               for s in manifest["splits"]}
        assert got == want, key
        workers = 2 if key == ("planner_path", "none") else 1
        report = validate_dataset(builds[key], connectivity=real_data / "connectivity",
                                  annotations=real_data / "NDH", workers=workers)
        assert report.valid, (key, workers, report.problems[:3])


# val_unseen repeats on a second split what val_seen shows: make test-oracle runs it
@pytest.mark.parametrize("split", [
    "val_seen", pytest.param("val_unseen", marks=pytest.mark.oracle)])
def test_baselines_on_both_graphs(builds, real_data, split):
    """Stop makes no progress; the oracle walks the chosen path to its end (SR 100) and gains
    more on the episode's graph, where the cut lengthens the way from the start."""
    directory = builds[("planner_path", "none")]
    conn = real_data / "connectivity"
    s = {(b, g): evaluate(directory, split, baseline=b, connectivity=conn, graph=g).summary
         for b in ("oracle", "stop") for g in ("episode", "full")}
    for g in ("episode", "full"):
        assert s["stop", g]["ndh"]["GP"] == 0.0 and s["oracle", g]["metrics"]["SR"] == 100.0
    assert s["oracle", "episode"]["ndh"]["GP"] > s["oracle", "full"]["ndh"]["GP"] > 0
