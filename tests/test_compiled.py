"""The compiled core (``pp_r2r/core/_steps.c``) gives the pure-Python code's answers, float for
float: on random graphs whose equal lengths make ties, on walks that repeat edges, and on every
path of the R2R splits, for each ground-truth policy, with and without a radius."""

from __future__ import annotations

import os
import subprocess
import sys

import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pp_r2r.core import graph, perturb, search
from pp_r2r.core.perturb import POLICIES, Perturber
from pp_r2r.core.radius import scan_radius
from pp_r2r.io.connectivity import ConnectivityStore

pytestmark = pytest.mark.skipif(perturb._compiled is None and not os.environ.get("CI"),
                                reason="the compiled core is not built")


def both(make):
    """``(compiled, python)``: the same Perturber made with and without the compiled core."""
    saved = perturb._compiled
    try:
        compiled = make()
        perturb._compiled = None
        python = make()
    finally:
        perturb._compiled = saved
    assert compiled._core is not None and python._core is None
    return compiled, python


def same(a, b, path, steps=None):
    """Both give equal answers, with floats of the same value (``==`` on the tuples) and of the
    same types."""
    x, y = a._evaluate(path, steps), b._evaluate(path, steps)
    assert x == y
    assert [type(p) for _, p in x[0]] == [type(p) for _, p in y[0]]
    return x


def test_built_in_ci():
    """CI installs with a C compiler, so its tests run the compiled core."""
    if os.environ.get("CI"):
        assert perturb.COMPILED


def test_switched_off_by_the_environment():
    code = "from pp_r2r.core import perturb; print(perturb.COMPILED)"
    env = dict(os.environ, PP_R2R_PURE_PYTHON="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


@st.composite
def graphs(draw):
    """A random graph on 2-12 nodes, lengths from a few values (so that detours tie), some
    nodes on a line (so that alternatives tie too), and walks along its edges that may repeat
    edges and nodes."""
    n = draw(st.integers(3, 10))
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    edges = draw(st.sets(st.sampled_from(pairs), min_size=min(n, len(pairs)),
                         max_size=min(3 * n, len(pairs))))
    lengths = draw(st.lists(st.sampled_from([1.0, 1.0, 1.0, 2.0, 0.5]),
                            min_size=len(edges), max_size=len(edges)))
    adj: list[list] = [[] for _ in range(n)]
    for (i, j), w in zip(sorted(edges), lengths):
        adj[i].append((j, w))
        adj[j].append((i, w))
    positions = [(float(draw(st.integers(0, 2))), float(draw(st.integers(0, 2))), 1.5)
                 for _ in range(n)]
    walks = []
    for _ in range(draw(st.integers(1, 4))):
        x = draw(st.integers(0, n - 1))
        walk = [x]
        for _ in range(draw(st.integers(0, 8))):
            if not adj[x]:
                break
            x = draw(st.sampled_from(adj[x]))[0]
            walk.append(x)
        walks.append([f"v{k}" for k in walk])
    return [f"v{k}" for k in range(n)], positions, adj, walks


def scan_like(nodes, positions, adj, radius, policy):
    self = Perturber.__new__(Perturber)
    self._setup(list(nodes), list(positions), [list(r) for r in adj], radius, policy)
    return self


@settings(max_examples=300, deadline=None)
@given(graphs(), st.sampled_from(POLICIES), st.sampled_from([None, None, 1.0, 2.5]))
def test_random_graphs(graph, policy, radius):
    nodes, positions, adj, walks = graph
    a, b = both(lambda: scan_like(nodes, positions, adj, radius, policy))
    for walk in walks:
        same(a, b, walk)
        same(a, b, walk)  # asked again: the resumed searches answer the same
        if len(walk) > 2:
            same(a, b, walk, [len(walk) - 2, 0])


@settings(max_examples=200, deadline=None)
@given(graphs())
def test_bridges(graph):
    nodes, positions, adj, _ = graph
    a, _ = both(lambda: scan_like(nodes, positions, adj, None, "rejoin"))
    assert a._core.bridges() == search.bridges(adj)


def test_without_positions():
    """A networkx graph without positions: no alternatives, as in Python."""
    import networkx as nx

    G = nx.cycle_graph(5)
    a, b = both(lambda: Perturber(G))
    out = same(a, b, [0, 1, 2, 3])
    assert all(p.nearest_alternative is None for _, p in out[0])
    assert out[0][0][1].path == (0, 4, 3)


def test_errors_match():
    import networkx as nx

    a, b = both(lambda: Perturber(nx.path_graph(4)))
    for bad in ([0, 2], [0, 9]):
        with pytest.raises(nx.NetworkXException) as ea:
            a.evaluate_path(bad)
        with pytest.raises(nx.NetworkXException) as eb:
            b.evaluate_path(bad)
        assert type(ea.value) is type(eb.value) and str(ea.value) == str(eb.value)
    with pytest.raises(IndexError):
        a.evaluate([0, 1, 2], 2)


def test_every_r2r_path(real_data):
    """Every path of train, val_seen and val_unseen, also walked back (so that it repeats
    edges), with each policy, ``--radius none`` and ``mean``."""
    store = ConnectivityStore(real_data / "connectivity")
    paths: dict[str, list] = {}
    for split in ("train", "val_seen", "val_unseen"):
        for e in orjson.loads((real_data / "R2R" / f"R2R_{split}.json").read_bytes()):
            paths.setdefault(e["scan"], []).append(e["path"])
    checked = 0
    for scan, ps in sorted(paths.items()):
        sg = store.scan(scan)
        for policy in POLICIES:
            for mode in ("none", "mean"):
                r = scan_radius(sg, mode)
                a, b = both(lambda: Perturber.from_scan(sg, r, policy=policy))
                for p in ps:
                    same(a, b, p)
                    same(a, b, p + p[-2::-1])
                    checked += 2
    assert checked == 6 * 2 * (4675 + 340 + 783)


# --- connectivity files ---------------------------------------------------------------------

def python_scan(items):
    """graph.parse_scan without the compiled parse: its ScanGraph, or the error it raises."""
    saved, graph._scan_items = graph._scan_items, None
    try:
        return graph.parse_scan(orjson.dumps(items), "s")
    except Exception as err:  # noqa: BLE001 - compared by type
        return type(err)
    finally:
        graph._scan_items = saved


def compiled_scan(items):
    """The compiled parse's ScanGraph, ``None`` where it hands the file to the Python code."""
    fast = graph._scan_items(orjson.loads(orjson.dumps(items)))
    return None if fast is None else graph.ScanGraph("s", *fast[:3], fast[3], ())


BAD_VALUES = [None, True, 1, 1.5, "x", [], {}, 2**64 - 1]


@st.composite
def connectivity_items(draw):
    """2-6 viewpoints, mostly well formed, some with one field wrong, some pairs unobstructed
    one way only, some excluded."""
    n = draw(st.integers(1, 6))
    unob = [[False] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            unob[i][j] = unob[j][i] = draw(st.booleans())
    items = [{"image_id": f"v{i}", "included": draw(st.booleans()) or i == 0,
              "pose": [float(draw(st.integers(-3, 3))) if k in (3, 7, 11) else 0.0
                       for k in range(16)],
              "unobstructed": unob[i], "height": 1.5} for i in range(n)]
    for _ in range(draw(st.integers(0, 2))):
        item = items[draw(st.integers(0, n - 1))]
        kind = draw(st.sampled_from(["field", "pose", "unob", "one-way", "duplicate", "drop"]))
        if kind == "field":
            item[draw(st.sampled_from(["image_id", "included"]))] = draw(st.sampled_from(BAD_VALUES))
        elif kind == "pose":
            item["pose"] = list(item["pose"])
            item["pose"][draw(st.integers(0, 15))] = draw(st.sampled_from(BAD_VALUES))
        elif kind == "unob":
            item["unobstructed"] = list(item["unobstructed"])
            item["unobstructed"][draw(st.integers(0, n - 1))] = draw(st.sampled_from(BAD_VALUES))
        elif kind == "one-way" and n > 1:
            i, j = draw(st.sampled_from([(i, j) for i in range(n) for j in range(n) if i != j]))
            item = items[i]
            item["unobstructed"] = list(item["unobstructed"])
            item["unobstructed"][j] = not item["unobstructed"][j]
        elif kind == "duplicate" and n > 1:
            item["image_id"] = items[0]["image_id"] if item is not items[0] else items[1]["image_id"]
        elif kind == "drop":
            item.pop(draw(st.sampled_from(["image_id", "included", "pose", "unobstructed"])))
    return items


@settings(max_examples=400, deadline=None)
@given(connectivity_items())
def test_connectivity_items(items):
    fast, slow = compiled_scan(items), python_scan(items)
    if fast is not None:
        assert fast == slow
    elif isinstance(slow, graph.ScanGraph):  # handed over only for a one-way pair
        assert slow.asymmetric_pairs


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 10**400, True])
def test_poses_without_json_form_are_handed_over(bad):
    """Values that orjson never makes (it writes NaN as null) but a caller could pass."""
    item = {"image_id": "a", "included": True, "pose": [0.0] * 16, "unobstructed": [False]}
    assert graph._scan_items([item]) is not None
    item["pose"][3] = bad
    assert graph._scan_items([item]) is None


def test_every_connectivity_file(real_data):
    files = sorted((real_data / "connectivity").glob("*_connectivity.json"))
    for f in files:
        items = orjson.loads(f.read_bytes())
        assert compiled_scan(items) == python_scan(items)
    assert len(files) == 90
