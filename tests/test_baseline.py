"""The fast build and the straightforward baselines of benchmarks/ (one networkx graph per scan
with the cut edge hidden, and a copy of the graph per cut) give identical entries."""

from __future__ import annotations

import sys
from pathlib import Path

import orjson
import pytest

from pp_r2r.builder import build_dataset
from pp_r2r.io.annotations import parse_annotation_arg

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from baseline import baseline_build  # noqa: E402

from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan  # noqa: E402


def compare(fast_dir, slow_dir, files):
    for name in files:
        for rel in (name, f"deletable_edges/{name}"):
            fast = orjson.loads((fast_dir / rel).read_bytes())
            slow = orjson.loads((slow_dir / rel).read_bytes())
            assert len(fast) == len(slow)
            assert fast == slow, rel


@pytest.mark.parametrize("method", ["networkx", "copy"])
def test_fixture(tmp_path, method):
    conn = write_scan(tmp_path / "c", "house", HOUSE, HOUSE_EDGES).parent
    f = write_json(tmp_path / "R2R_train.json", [
        house_entry(1, ["a", "b", "c", "d"]), house_entry(2, ["f", "b", "c"]),
        house_entry(3, ["e", "f", "g", "c", "b"]), house_entry(4, ["a", "b", "f", "b", "c"])])
    for radius in ("none", 1.5):
        fast = build_dataset(conn, [parse_annotation_arg(str(f))], tmp_path / "f", radius=radius,
                             force=True).directory
        baseline_build(conn, [f], tmp_path / "s", radius=radius, method=method)
        compare(fast, tmp_path / "s", [f.name])


# make test runs the networkx oracle on a sample (the val splits, with the radius rule); the
# golden digests (test_golden) pin the rest byte for byte, so the whole of the four splits and
# the copy-per-cut baseline are repeats, run by make test-oracle.
@pytest.mark.parametrize(
    "radius, splits, method",
    [pytest.param("none", ("train", "val_seen", "val_unseen", "test"), "networkx",
                  marks=pytest.mark.oracle),
     ("mean", ("val_seen", "val_unseen"), "networkx"),
     pytest.param("none", ("val_unseen",), "copy", marks=pytest.mark.oracle)],
)
def test_real_splits(real_data, tmp_path, radius, splits, method):
    files = [real_data / "R2R" / f"R2R_{s}.json" for s in splits]
    fast = build_dataset(real_data / "connectivity", [parse_annotation_arg(str(f)) for f in files],
                         tmp_path / "fast", radius=radius).directory
    baseline_build(real_data / "connectivity", files, tmp_path / "slow", radius=radius,
                   method=method)
    compare(fast, tmp_path / "slow", [f.name for f in files])
