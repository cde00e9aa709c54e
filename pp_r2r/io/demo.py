"""The bundled demo sample: three synthetic scans and R2R-format splits, made by this module.

Nothing here comes from Matterport3D or R2R. :func:`generate_demo` lays out each scan as a
jittered grid of viewpoints (one scan has two floors joined by a staircase), with a dead-end
corridor whose edges are bridges, one excluded viewpoint, and R2R-style shortest paths of 4-7
viewpoints with template instructions. The files in ``pp_r2r/demo_data/`` are its output
(``python -m pp_r2r.io.demo`` rewrites them; a test checks they are up to date).
"""

from __future__ import annotations

import hashlib
import math
import random
from pathlib import Path


from pp_r2r.io.annotations import AnnotationFile
from pp_r2r.io.jsonio import dumps_data

__all__ = ["DEMO_DIR", "demo_inputs", "generate_demo"]

DEMO_DIR = Path(__file__).parent.parent / "demo_data"

_SCANS = (
    # scan id, grid columns, rows, floors
    ("demoLoft001", 5, 4, 1),
    ("demoHouse02", 4, 3, 2),
    ("demoOffice3", 6, 3, 1),
)
_SPLITS = (("R2R_train.json", 10), ("R2R_val_seen.json", 4))
_TEST_PATHS = 3
_WORDS = (
    ("Walk past", "Go through", "Head towards", "Continue past"),
    ("the sofa", "the kitchen island", "the staircase", "the long table", "the plant"),
    ("and stop by the door.", "and wait near the window.", "then stop at the rug."),
)


def _vid(scan: str, i: int) -> str:
    return hashlib.md5(f"{scan}/{i}".encode()).hexdigest()


def _scan(scan: str, cols: int, rows: int, floors: int, rng: random.Random):
    """Viewpoint positions, included flags and the undirected edges of one synthetic scan."""
    import networkx as nx

    pos, index = [], {}
    for f in range(floors):
        for r in range(rows):
            for c in range(cols):
                index[f, r, c] = len(pos)
                pos.append(
                    (2.0 * c + rng.uniform(-0.4, 0.4), 2.0 * r + rng.uniform(-0.4, 0.4), 3.0 * f + 1.5)
                )
    edges = set()
    for (f, r, c), i in index.items():
        for dr, dc, keep in ((0, 1, 0.85), (1, 0, 0.85), (1, 1, 0.3)):
            j = index.get((f, r + dr, c + dc))
            if j is not None and rng.random() < keep:
                edges.add((i, j))
    for f in range(floors - 1):  # the staircase
        edges.add((index[f, rows - 1, cols - 1], index[f + 1, rows - 1, cols - 1]))
    # Reconnect whatever the random drop split off, along the grid.
    G = nx.Graph(edges)
    G.add_nodes_from(range(len(pos)))
    comps = sorted(nx.connected_components(G), key=min)
    for a, b in zip(comps, comps[1:]):
        i, j = min(((i, j) for i in a for j in b), key=lambda e: math.dist(pos[e[0]], pos[e[1]]))
        edges.add((min(i, j), max(i, j)))
    # A dead-end corridor of three viewpoints: each of its edges is a bridge.
    x, y, z = pos[index[0, 0, 0]]
    prev = index[0, 0, 0]
    for k in range(1, 4):
        pos.append((x - 1.8 * k, y + rng.uniform(-0.2, 0.2), z))
        edges.add((prev, len(pos) - 1))
        prev = len(pos) - 1
    # One viewpoint that is not included (as the real scans have), linked to its neighbour.
    pos.append((x + 0.7, y - 1.1, z))
    edges.add((index[0, 0, 0], len(pos) - 1))
    included = [True] * (len(pos) - 1) + [False]
    return pos, included, sorted(edges)


def _connectivity_bytes(scan, pos, included, edges) -> bytes:
    n = len(pos)
    unob = [[False] * n for _ in range(n)]
    for i, j in edges:
        unob[i][j] = unob[j][i] = True
    items = []
    for i, (x, y, z) in enumerate(pos):
        pose = [1, 0, 0, round(x, 4), 0, 1, 0, round(y, 4), 0, 0, 1, round(z, 4), 0, 0, 0, 1]
        items.append(
            {"image_id": _vid(scan, i), "pose": pose, "included": included[i],
             "visible": unob[i], "unobstructed": unob[i], "height": round(z, 4)}
        )
    return dumps_data(items)


def generate_demo(seed: int = 2023) -> dict[str, bytes]:
    """The demo sample as ``{relative path: bytes}``, the same for the same ``seed``."""
    import networkx as nx  # only the generator needs it; `pp-r2r build` only reads the files

    rng = random.Random(seed)
    out: dict[str, bytes] = {}
    graphs = {}
    for scan, cols, rows, floors in _SCANS:
        pos, included, edges = _scan(scan, cols, rows, floors, rng)
        out[f"connectivity/{scan}_connectivity.json"] = _connectivity_bytes(scan, pos, included, edges)
        G = nx.Graph()
        G.add_weighted_edges_from(
            (_vid(scan, i), _vid(scan, j), math.dist(pos[i], pos[j]))
            for i, j in edges
            if included[i] and included[j]
        )
        graphs[scan] = G
    out["connectivity/scans.txt"] = "".join(f"{s}\n" for s, *_ in _SCANS).encode()

    scans = [s for s, *_ in _SCANS]
    next_id = 1
    for file, count in _SPLITS:
        entries = []
        while len(entries) < count:
            scan = scans[len(entries) % len(scans)]
            G = graphs[scan]
            nodes = sorted(G)
            a, b = rng.sample(nodes, 2)
            path = nx.dijkstra_path(G, a, b)
            if not 4 <= len(path) <= 7:
                continue
            entries.append(_entry(scan, next_id, path, G, rng))
            next_id += 1
        if file == "R2R_train.json":  # a path along the corridor: no step can be deleted
            corridor = [_vid("demoLoft001", i) for i in (0, 20, 21, 22)]
            entries.append(_entry("demoLoft001", next_id, corridor, graphs["demoLoft001"], rng))
            next_id += 1
        out[f"R2R/{file}"] = dumps_data(entries)
    test = []
    for k in range(_TEST_PATHS):  # like R2R's test split: the start viewpoint only
        scan = scans[k % len(scans)]
        e = _entry(scan, next_id, [rng.choice(sorted(graphs[scan]))], graphs[scan], rng)
        del e["distance"]
        test.append(e)
        next_id += 1
    out["R2R/R2R_test.json"] = dumps_data(test)
    return out


def _entry(scan, path_id, path, G, rng) -> dict:
    length = sum(G[a][b]["weight"] for a, b in zip(path, path[1:]))
    instructions = [
        " ".join(rng.choice(words) for words in _WORDS) + " " for _ in range(3)
    ]
    return {"distance": round(length, 2), "scan": scan, "path_id": path_id, "path": path,
            "heading": round(rng.uniform(0, 2 * math.pi), 3), "instructions": instructions}


def demo_inputs() -> tuple[Path, list[AnnotationFile]]:
    """The demo's connectivity folder and its annotation files (train, val_seen, test)."""
    from pp_r2r.io.annotations import split_name

    files = sorted((DEMO_DIR / "R2R").glob("R2R_*.json"))
    return DEMO_DIR / "connectivity", [AnnotationFile(split_name(f), f) for f in files]


def write_demo(directory: Path = DEMO_DIR) -> None:
    """Write :func:`generate_demo`'s files under ``directory``."""
    for rel, data in generate_demo().items():
        target = directory / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)


if __name__ == "__main__":  # pragma: no cover
    write_demo()
