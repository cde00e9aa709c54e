"""Loading connectivity JSON into navigation graphs."""

from __future__ import annotations

import hashlib
import math

import orjson
import pytest

from pp_r2r.core.graph import parse_connectivity, parse_scan
from pp_r2r.io.connectivity import ConnectivityStore, released_connectivity
from pp_r2r.errors import ConnectivityError

from conftest import connectivity_items, write_scan

TRIANGLE = {"a": (0, 0), "b": (3, 4), "c": (3, 0), "x": (9, 9)}


def parse(items, scan="s"):
    return parse_connectivity(orjson.dumps(items), scan, "s_connectivity.json")


def test_graph_nodes_edges_and_weights():
    items = connectivity_items(TRIANGLE, [("a", "b"), ("b", "c"), ("a", "x")], excluded={"x"})
    G = parse(items)
    assert list(G.nodes) == ["a", "b", "c"]  # x is excluded: no node, no edge
    assert G.nodes["b"]["position"] == (3.0, 4.0, 1.5)
    assert G["a"]["b"]["weight"] == 5.0  # the 3-4-5 triangle
    assert G["b"]["c"]["weight"] == 4.0
    assert not G.has_edge("a", "c")
    assert G.graph["excluded"] == {"x"}
    assert G.graph["asymmetric_pairs"] == []


def test_isolated_included_viewpoint_is_kept():
    G = parse(connectivity_items(TRIANGLE, [("a", "b")]))
    assert G.degree("c") == 0 and "c" in G


def test_asymmetric_pair_is_symmetrised_and_recorded():
    items = connectivity_items(TRIANGLE, [("a", "b")], one_way=[("c", "b")])
    G = parse(items)
    assert G.has_edge("b", "c")
    assert G.graph["asymmetric_pairs"] == [("b", "c")]


def test_self_loop_is_ignored():
    items = connectivity_items(TRIANGLE, [("a", "b")], one_way=[("a", "a")])
    assert not parse(items).has_edge("a", "a")


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda it: it[1].update(pose=[0.0] * 15), "viewpoint 1 (b): field 'pose' is not a list of 16"),
        (lambda it: it[1].update(pose=[float("nan")] * 16), "field 'pose' is not a list of 16 finite"),
        (lambda it: it[2].update(pose=["1"] * 16), "viewpoint 2 (c): field 'pose'"),
        (lambda it: it[0].update(unobstructed=[True]), "viewpoint 0 (a): field 'unobstructed' is not a list of 4"),
        (lambda it: it[0]["unobstructed"].__setitem__(1, 1), "field 'unobstructed' holds a value that is not a boolean"),
        (lambda it: it[3].pop("included"), "viewpoint 3 (x): field 'included' is missing"),
        (lambda it: it[3].update(image_id="a"), "viewpoint 3 (a): field 'image_id' repeats viewpoint 0"),
        (lambda it: it.__setitem__(2, [1, 2]), "viewpoint 2: expected an object"),
    ],
)
def test_malformed_viewpoints(mutate, message):
    items = connectivity_items(TRIANGLE, [("a", "b")])
    mutate(items)
    with pytest.raises(ConnectivityError, match="^s_connectivity.json: ") as info:
        parse(items)
    assert message in str(info.value)


def test_truncated_and_wrong_top_level():
    with pytest.raises(ConnectivityError, match="s_connectivity.json: not valid JSON"):
        parse_connectivity(b'[{"image_id": "a"', "s", "s_connectivity.json")
    with pytest.raises(ConnectivityError, match="top level is a dict, expected an array"):
        parse_connectivity(b"{}", "s", "s_connectivity.json")


def test_store_is_lazy_and_records_files(tmp_path):
    write_scan(tmp_path, "one", TRIANGLE, [("a", "b")])
    (tmp_path / "broken_connectivity.json").write_text("not json")
    store = ConnectivityStore(tmp_path)
    assert store.files == []
    G = store.graph("one")
    assert store.graph("one") is G  # cached
    assert [f.scan for f in store.files] == ["one"]  # the broken file was never read
    assert store.files[0].num_bytes == (tmp_path / "one_connectivity.json").stat().st_size


def test_store_missing_scan_and_folder(tmp_path):
    with pytest.raises(ConnectivityError, match=r"scan nope: .*nope_connectivity.json not found"):
        ConnectivityStore(tmp_path).graph("nope")
    with pytest.raises(ConnectivityError, match="does not exist"):
        ConnectivityStore(tmp_path / "missing")


def test_real_connectivity_totals(real_data):
    """The facts ../shared/data/README.md states: 10,567 included viewpoints, 42,936 transitions."""
    conn = real_data / "connectivity"
    scans = (conn / "scans.txt").read_text().split()
    store = ConnectivityStore(conn)
    graphs = [store.graph(s) for s in scans]
    assert len(graphs) == 90
    assert sum(G.number_of_nodes() for G in graphs) == 10567
    assert sum(2 * G.number_of_edges() for G in graphs) == 42936
    assert max(G.number_of_nodes() for G in graphs) == 348
    assert sum(len(G.graph["asymmetric_pairs"]) for G in graphs) == 0
    G = graphs[0]
    u, v, w = next(iter(G.edges(data="weight")))
    assert w == pytest.approx(math.dist(G.nodes[u]["position"], G.nodes[v]["position"]))


def test_released_files_pass_every_check_that_their_reading_skips(real_data):
    """The store skips the per-value checks for a file whose SHA-256 is the simulator's
    release's: each of those files passes them, giving the same graph."""
    conn = real_data / "connectivity"
    released = released_connectivity()
    files = sorted(conn.glob("*_connectivity.json"))
    assert len(files) == 90 and len(released) == 90
    for f in files:
        data = f.read_bytes()
        assert hashlib.sha256(data).hexdigest() in released, f.name
        scan = f.name.removesuffix("_connectivity.json")
        assert parse_scan(data, scan, str(f), released=True) == parse_scan(data, scan, str(f))


def test_an_edited_released_file_is_checked(real_data, tmp_path):
    """The first value of a released file's ``unobstructed`` made ``0``: not the release's
    bytes, so checked."""
    name = "17DRP5sb8fy_connectivity.json"
    data = (real_data / "connectivity" / name).read_bytes()
    at = data.index(b'"unobstructed":[') + len(b'"unobstructed":[')
    value = b"false" if data.startswith(b"false", at) else b"true"
    (tmp_path / name).write_bytes(data[:at] + b"0" + data[at + len(value):])
    with pytest.raises(ConnectivityError, match="holds a value that is not a boolean"):
        ConnectivityStore(tmp_path).scan("17DRP5sb8fy")
