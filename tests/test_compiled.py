"""The compiled core (``pp_r2r/core/_steps.c``) gives the pure-Python code's answers, float for
float: the steps on random graphs whose equal lengths make ties, on walks that repeat edges and
on every path of the R2R splits, for each ground-truth policy, with and without a radius; the
new paths' lengths as math.fsum sums them; and the graphs of connectivity files, the 90 real
ones and random ones, whole or damaged (where it does not take a file on, the Python code reads
it and says what is wrong)."""

from __future__ import annotations

import os
import re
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
try:
    from pp_r2r.core import _steps
except ImportError:  # not built: skipped above, except in CI (test_built_in_ci says why)
    _steps = None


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


@settings(max_examples=1000, deadline=None)
@given(st.lists(st.one_of(st.floats(0, 50), st.floats(allow_nan=False),
                          st.sampled_from([0.1, 0.2, 0.3, 1e16, -1e16, 1.0, 5e-324, -0.0,
                                           1.7e308])),
                max_size=80))
def test_lengths_summed_as_math_fsum(lengths):
    """The new path's length: the exactly rounded sum, as math.fsum, to the last bit (None
    where the compiled sum leaves it to math.fsum)."""
    import math

    total = _steps.fsum(lengths)
    if total is not None:
        assert total.hex() == math.fsum(lengths).hex()
    else:  # left to math.fsum: an infinite input, or partials beyond the floats' range
        assert not all(map(math.isfinite, lengths)) or max(map(abs, lengths)) > 1e307


# --- connectivity files ---------------------------------------------------------------------

def python_scan(data: bytes):
    """graph.parse_scan without the compiled reader: its ScanGraph, or the error it raises."""
    saved, graph._scan_bytes = graph._scan_bytes, None
    try:
        return graph.parse_scan(data, "s")
    except Exception as err:  # noqa: BLE001 - compared by type
        return type(err)
    finally:
        graph._scan_bytes = saved


def compiled_scan(data: bytes):
    """The compiled reader's ScanGraph, ``None`` where it hands the file to the Python code."""
    fast = graph._scan_bytes(data)
    return None if fast is None else graph.ScanGraph("s", *fast, ())


def agree(data: bytes) -> bool:
    """The compiled reader gives the Python code's graph, or hands the file over; it hands over
    a file the Python code takes only for a one-way pair, an escape or a byte beyond ASCII, or
    a long integer (the rest of what it leaves is refused by both). Whether it answered."""
    fast, slow = compiled_scan(data), python_scan(data)
    if fast is not None:
        assert fast == slow
        assert [tuple(map(float.hex, p)) for p in fast.positions] == \
            [tuple(map(float.hex, p)) for p in slow.positions]
    elif isinstance(slow, graph.ScanGraph):
        assert slow.asymmetric_pairs or re.search(rb'[\\\x7f-\xff]|\d{19}', data), data
    return fast is not None


BAD_VALUES = [None, True, 1, 1.5, "x", [], {}, 2**64 - 1, "\u00e9", "a\\b"]
FORMATS = [0, orjson.OPT_INDENT_2]


@st.composite
def connectivity_items(draw):
    """1-6 viewpoints, mostly well formed, some with one field wrong, some pairs unobstructed
    one way only, some excluded, poses of any finite floats."""
    n = draw(st.integers(1, 6))
    unob = [[False] * n for _ in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            unob[i][j] = unob[j][i] = draw(st.booleans())
    coordinate = st.one_of(st.integers(-3, 3), st.floats(-1e6, 1e6, allow_nan=False),
                           st.floats(allow_nan=False, allow_infinity=False))
    items = [{"image_id": f"v{i}", "included": draw(st.booleans()) or i == 0,
              "pose": [draw(coordinate) if k in (3, 7, 11) else 0.0 for k in range(16)],
              "unobstructed": unob[i], "visible": unob[i], "height": draw(coordinate)}
             for i in range(n)]
    for _ in range(draw(st.integers(0, 2))):
        item = items[draw(st.integers(0, n - 1))]
        kind = draw(st.sampled_from(["field", "pose", "unob", "one-way", "duplicate", "drop",
                                     "extra"]))
        if kind == "field":
            item[draw(st.sampled_from(["image_id", "included"]))] = draw(st.sampled_from(BAD_VALUES))
        elif kind == "pose" and "pose" in item:
            item["pose"] = list(item["pose"])
            item["pose"][draw(st.integers(0, 15))] = draw(st.sampled_from(BAD_VALUES))
        elif kind == "unob" and "unobstructed" in item:
            item["unobstructed"] = list(item["unobstructed"])
            item["unobstructed"][draw(st.integers(0, n - 1))] = draw(st.sampled_from(BAD_VALUES))
        elif kind == "one-way" and n > 1:
            i, j = draw(st.sampled_from([(i, j) for i in range(n) for j in range(n) if i != j]))
            item = items[i]
            if "unobstructed" in item:
                item["unobstructed"] = list(item["unobstructed"])
                item["unobstructed"][j] = not item["unobstructed"][j]
        elif kind == "duplicate" and n > 1:
            item["image_id"] = "v0" if item is not items[0] else "v1"  # another's id
        elif kind == "drop":
            item.pop(draw(st.sampled_from(["image_id", "included", "pose", "unobstructed"])),
                     None)
        elif kind == "extra":
            item["extra"] = draw(st.sampled_from(BAD_VALUES + [[[1, {"a": [None]}]]]))
    return orjson.dumps(items, option=draw(st.sampled_from(FORMATS)))


@settings(max_examples=500, deadline=None)
@given(connectivity_items())
def test_connectivity_files(data):
    agree(data)


@settings(max_examples=500, deadline=None)
@given(connectivity_items(), st.data())
def test_connectivity_files_edited(data, draw):
    """A byte of the text changed, deleted or inserted: the reader never takes a file that
    orjson refuses, nor reads it otherwise."""
    k = draw.draw(st.integers(0, len(data) - 1))
    byte = bytes([draw.draw(st.sampled_from(b' ,:[]{}"-+.0123456789eEtrufalsn\\\n\x01\xff'))])
    edit = draw.draw(st.sampled_from(["replace", "delete", "insert"]))
    data = data[:k] + (b"" if edit == "delete" else byte) + data[k + (edit != "insert"):]
    agree(data)


@pytest.mark.parametrize("text", [b"1e400", b"-1e400", b"1e+300", b"123456789012345678901",
                                  b"-0", b"1E+2", b"0.1e-400", b"01", b"1.", b"-", b".5"])
@pytest.mark.parametrize("where", [0, 3, "height"])
def test_numbers_as_orjson_reads_them(text, where):
    """In a coordinate of the position (pose[3]), in one that is not read (pose[0]), in a field
    that is only checked (height)."""
    pose = [b"0"] * 16
    if where != "height":
        pose[where] = text
    item = (b'{"image_id":"a","included":true,"unobstructed":[false],"pose":[%s],"height":%s}'
            % (b",".join(pose), text if where == "height" else b"1.5"))
    agree(b"[" + item + b"]")


def test_every_connectivity_file(real_data):
    files = sorted((real_data / "connectivity").glob("*_connectivity.json"))
    assert len(files) == 90
    assert all(agree(f.read_bytes()) for f in files)  # and every one is read here
