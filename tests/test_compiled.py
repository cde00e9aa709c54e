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

from pp_r2r.core import perturb, search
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
