"""PP-R2R the straightforward way: the baselines that `make bench` measures the build against.

``--method networkx`` (the default) is what a careful researcher writes with networkx: one
graph per scan, read once; for each step ``(u, v)`` of a path, ``nx.has_path`` on a restricted
view without the edge (Algorithm 1; no copy), the neighbour radius from the node positions, then
one single-source Dijkstra from ``u`` with a weight function that hides the edge (2-3x faster
than the same Dijkstra on the view), whose distances and paths give Eq. 2-3's nearest rejoin
node and the detour. ``--method copy`` copies the graph for every step and removes the
edge, then runs one Dijkstra per candidate rejoin node, as a first script would (the baseline
BENCHMARKS.md started from).

Both write the same split files and deletable-edge tables as ``pp-r2r build`` with the default
``rejoin`` policy (no manifest), so that ``tests/test_baseline.py`` can check that they give
identical entries:

    python benchmarks/baseline.py --connectivity DIR --radius none --out DIR R2R_*.json
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import networkx as nx
import orjson

from pp_r2r.core.entry import episode_entry
from pp_r2r.core.ids import new_id
from pp_r2r.core.radius import parse_radius, scan_radius
from pp_r2r.core.records import Perturbation
from pp_r2r.core.search import LENGTH_TOL
from pp_r2r.io.annotations import parse_annotation_arg, read_annotations
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.dataset import table_file


def path_length(G, path):
    return math.fsum(G[a][b]["weight"] for a, b in zip(path, path[1:]))


def walked_before(path, t):
    """Whether the walk went along the edge of step ``t`` before step ``t``."""
    u, v = path[t], path[t + 1]
    return {u, v} in [{a, b} for a, b in zip(path[:t], path[1:t + 1])]


def candidates(path, t):
    """The indices ``i > t`` whose way on to the goal avoids the edge of step ``t``."""
    u, v = path[t], path[t + 1]
    out = []
    for i in range(t + 1, len(path)):
        tail = list(zip(path[i:], path[i + 1:]))
        if (u, v) not in tail and (v, u) not in tail:
            out.append(i)
    return out


def nearest_alternative(G, u, v):
    pos = G.nodes
    others = [math.dist(pos[n]["position"], pos[v]["position"]) for n in G[u] if n != v]
    return min(others) if others else None


def step_networkx(G, path, t, r):
    """``(reason, Perturbation)`` for step ``t``: ``has_path`` on a view without the edge, one
    single-source Dijkstra with a weight function that hides it."""
    u, v = path[t], path[t + 1]
    if walked_before(path, t):
        return "edge_walked_before", None
    if not nx.has_path(nx.restricted_view(G, [], [(u, v)]), u, path[-1]):
        return "goal_unreachable", None
    alt = nearest_alternative(G, u, v)
    if r is not None and (alt is None or not alt < r):
        return "outside_radius", None

    def weight(a, b, data):  # None hides the edge
        return None if {a, b} == {u, v} else data["weight"]

    dist, paths = nx.single_source_dijkstra(G, u, weight=weight)
    lengths = {i: dist[path[i]] for i in candidates(path, t) if path[i] in dist}
    return None, rejoin(G, path, t, lengths, lambda node: paths[node], alt)


def step_copy(G, path, t, r):
    """``(reason, Perturbation)`` for step ``t``: copy, remove, has_path, one Dijkstra per
    candidate."""
    u, v = path[t], path[t + 1]
    if walked_before(path, t):
        return "edge_walked_before", None
    H = G.copy()
    H.remove_edge(u, v)
    if not nx.has_path(H, u, path[-1]):
        return "goal_unreachable", None
    alt = nearest_alternative(G, u, v)
    if r is not None and (alt is None or not alt < r):
        return "outside_radius", None
    lengths = {}
    for i in candidates(path, t):
        try:
            lengths[i] = nx.dijkstra_path_length(H, u, path[i])
        except nx.NetworkXNoPath:
            pass
    return None, rejoin(G, path, t, lengths, lambda node: nx.dijkstra_path(H, u, node), alt)


def rejoin(G, path, t, lengths, detour_to, alt):
    """Eq. 2-3: the earliest candidate within LENGTH_TOL of the nearest, and the new path."""
    d_min = min(lengths.values())
    best = min(i for i, d in lengths.items() if d <= d_min + LENGTH_TOL)
    detour = tuple(detour_to(path[best]))
    new_path = tuple(path[:t]) + detour + tuple(path[best + 1:])
    return Perturbation(t, (path[t], path[t + 1]), best, path[best], detour, lengths[best],
                        new_path, path_length(G, new_path), alt)


def baseline_build(connectivity, annotation_args, out, radius="mean", id_field="path_id",
                   method="networkx"):
    step = {"networkx": step_networkx, "copy": step_copy}[method]
    radius = parse_radius(radius)
    store = ConnectivityStore(connectivity)
    radii = {}
    out = Path(out)
    (out / "deletable_edges").mkdir(parents=True, exist_ok=True)
    for arg in annotation_args:
        ann = read_annotations(parse_annotation_arg(str(arg)), id_field)
        episodes, table = [], []
        for entry in ann.entries:
            G = store.graph(entry["scan"])
            if entry["scan"] not in radii:
                radii[entry["scan"]] = scan_radius(G, radius)
            r = radii[entry["scan"]]
            path = entry["path"]
            original_length = path_length(G, path)
            steps = []
            for t in range(len(path) - 1):
                reason, p = step(G, path, t, r)
                nid = None
                if p is not None:
                    episodes.append(episode_entry(entry, id_field, t, p, original_length, r))
                    nid = new_id(entry[id_field], t)
                steps.append({"step": t, "edge": [path[t], path[t + 1]],
                              "deletable": p is not None, "reason": reason, "new_path_id": nid})
            table.append({"path_id": entry[id_field], "scan": entry["scan"], "path": path,
                          "steps": steps})
        name = ann.source.path.name
        (out / name).write_bytes(orjson.dumps(episodes) + b"\n")
        (out / table_file(name)).write_bytes(orjson.dumps(table) + b"\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("annotations", nargs="+")
    ap.add_argument("--connectivity", required=True)
    ap.add_argument("--radius", default="mean")
    ap.add_argument("--method", choices=("networkx", "copy"), default="networkx",
                    help="one graph per scan, the edge hidden (default), or a copy per cut")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    baseline_build(args.connectivity, args.annotations, args.out, args.radius,
                   method=args.method)


if __name__ == "__main__":
    main()
