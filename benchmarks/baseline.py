"""PP-R2R the straightforward way: the baseline that `make bench` measures the build against.

Per deleted edge it copies the networkx graph, removes the edge, asks ``has_path``, and runs
one Dijkstra per candidate rejoin node, as a first script would. It writes the same split files
and deletable-edge tables as ``pp-r2r build`` (no manifest), so that
``tests/test_baseline.py`` can check that both give identical entries.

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
from pp_r2r.core.perturb import parse_radius
from pp_r2r.io.dataset import table_file
from pp_r2r.io.connectivity import ConnectivityStore
from pp_r2r.io.annotations import parse_annotation_arg, read_annotations
from pp_r2r.core.perturb import LENGTH_TOL, Perturbation, scan_radius


def path_length(G, path):
    return math.fsum(G[a][b]["weight"] for a, b in zip(path, path[1:]))


def baseline_step(G, path, t, r):
    """``(reason, Perturbation)`` for step ``t`` of ``path``: copy, remove, has_path, Dijkstras."""
    u, v = path[t], path[t + 1]
    if {u, v} in [{a, b} for a, b in zip(path[:t], path[1:t + 1])]:
        return "edge_walked_before", None
    H = G.copy()
    H.remove_edge(u, v)
    if not nx.has_path(H, u, path[-1]):
        return "goal_unreachable", None
    others = [math.dist(G.nodes[n]["position"], G.nodes[v]["position"]) for n in H[u]]
    alt = min(others) if others else None
    if r is not None and (alt is None or not alt < r):
        return "outside_radius", None
    lengths = {}
    for i in range(t + 1, len(path)):
        tail = list(zip(path[i:], path[i + 1:]))
        if (u, v) in tail or (v, u) in tail:
            continue  # its way on to the goal would use the deleted edge
        try:
            lengths[i] = nx.dijkstra_path_length(H, u, path[i])
        except nx.NetworkXNoPath:
            pass
    d_min = min(lengths.values())
    best = min(i for i, d in lengths.items() if d <= d_min + LENGTH_TOL)
    detour = tuple(nx.dijkstra_path(H, u, path[best]))
    new_path = tuple(path[:t]) + detour + tuple(path[best + 1:])
    return None, Perturbation(t, (u, v), best, path[best], detour, lengths[best], new_path,
                              path_length(G, new_path), alt)


def baseline_build(connectivity, annotation_args, out, radius="mean", id_field="path_id"):
    radius = parse_radius(radius)
    store = ConnectivityStore(connectivity)
    out = Path(out)
    (out / "deletable_edges").mkdir(parents=True, exist_ok=True)
    for arg in annotation_args:
        ann = read_annotations(parse_annotation_arg(str(arg)), id_field)
        episodes, table = [], []
        for entry in ann.entries:
            G = store.graph(entry["scan"])
            r = scan_radius(G, radius)
            path = entry["path"]
            original_length = path_length(G, path)
            steps = []
            for t in range(len(path) - 1):
                reason, p = baseline_step(G, path, t, r)
                nid = None
                if p is not None:
                    e = episode_entry(entry, id_field, t, p, original_length, r)
                    episodes.append(e)
                    nid = new_id(entry[id_field], t)
                steps.append({"step": t, "edge": [path[t], path[t + 1]], "deletable": p is not None,
                              "reason": reason, "new_path_id": nid})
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
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    baseline_build(args.connectivity, args.annotations, args.out, args.radius)


if __name__ == "__main__":
    main()
