"""The build on the real Matterport3D graphs and R2R splits in ../shared/data.

These reproduce the published PP-R2R counts (paper Tables 1-2, SPEC section 4) with
``--radius none``; they are skipped when the data is absent, and never in CI.
"""

from __future__ import annotations

from collections import Counter
from types import SimpleNamespace

import jsonschema
import numpy as np
import orjson
import pytest

from pp_r2r.io.schemas import load_schema

SPLITS = ("train", "val_seen", "val_unseen", "test")


def _built(directory):
    """A dataset directory and its manifest."""
    return SimpleNamespace(directory=directory,
                           manifest=orjson.loads((directory / "manifest.json").read_bytes()))


@pytest.fixture(scope="module")
def built_none(golden_build):
    """The four R2R splits built with --radius none (the session's build, tests/golden.py)."""
    return _built(golden_build("none"))


@pytest.fixture(scope="module")
def built_mean(golden_build):
    """The four R2R splits built with --radius mean."""
    return _built(golden_build("mean"))


def _split(result, name):
    return next(s for s in result.manifest["splits"] if s["name"] == name)


def test_perturbable_path_counts(built_none):
    counts = {s: _split(built_none, s)["num_perturbable_paths"] for s in SPLITS}
    assert counts == {"train": 4623, "val_seen": 335, "val_unseen": 769, "test": 0}
    assert _split(built_none, "test")["paths_skipped"] == {"single_viewpoint": 1391}
    inputs = {s: _split(built_none, s)["num_input_paths"] for s in SPLITS}
    assert inputs == {"train": 4675, "val_seen": 340, "val_unseen": 783, "test": 1391}


@pytest.mark.parametrize(
    "split, shares",
    [("train", (12.72, 51.31, 35.97)), ("val_seen", (11.94, 48.06, 40.00)),
     ("val_unseen", (14.43, 54.10, 31.47))],
)
def test_table2_shares(built_none, split, shares):
    table = orjson.loads((built_none.directory / "deletable_edges" / f"R2R_{split}.json").read_bytes())
    k = [sum(s["deletable"] for s in r["steps"]) for r in table]
    k = [n for n in k if n > 0]
    assert (min(k), max(k), round(sum(k) / len(k))) == (1, 6, 4)
    bins = Counter("<=2" if n <= 2 else "3-4" if n <= 4 else ">=5" for n in k)
    got = tuple(round(100 * bins[b] / len(k), 2) for b in ("<=2", "3-4", ">=5"))
    assert got == shares


def test_mean_steps_table1(built_none):
    # Table 1's PP-R2R step means (to 0.1) over every perturbed episode
    for split, mean in (("train", 7.8), ("val_seen", 7.9), ("val_unseen", 9.0)):
        entries = orjson.loads((built_none.directory / f"R2R_{split}.json").read_bytes())
        assert round(sum(len(e["path"]) for e in entries) / len(entries), 1) == mean


@pytest.mark.oracle  # a second schema engine: validate checks every entry of these builds
def test_every_entry_matches_the_schema(built_none):  # (test_real_builds_validate_clean)
    schema = load_schema("entry")
    validator = jsonschema.Draft202012Validator(schema)
    entries = orjson.loads((built_none.directory / "R2R_val_unseen.json").read_bytes())
    assert [e.message for x in entries for e in validator.iter_errors(x)][:3] == []
    jsonschema.validate(built_none.manifest, load_schema("manifest"))


def test_default_radius_records_r_per_scan(built_mean, built_none, real_data):
    m = built_mean.manifest
    assert m["config"]["radius"] == "mean"
    used = {f["scan"] for f in m["inputs"]["connectivity"]}
    assert set(m["radius_per_scan"]) == used and len(used) == 90  # 61 train/val_seen, 11 val_unseen, 18 test scans
    # r is the mean length of the scan's edges, recomputed here from the raw file
    for scan in sorted(used)[:5]:
        items = orjson.loads((real_data / "connectivity" / f"{scan}_connectivity.json").read_bytes())
        pos = [np.array(it["pose"])[[3, 7, 11]] for it in items]
        lengths = [np.linalg.norm(pos[i] - pos[j]) for i, a in enumerate(items)
                   for j, b in enumerate(items) if i < j and a["included"] and b["included"]
                   and (a["unobstructed"][j] or b["unobstructed"][i])]
        assert m["radius_per_scan"][scan] == pytest.approx(np.mean(lengths), rel=1e-12)
    # the radius rule only removes episodes
    for s in SPLITS[:3]:
        assert 0 < _split(built_mean, s)["num_examples"] < _split(built_none, s)["num_examples"]
        assert _split(built_mean, s)["steps_rejected"]["outside_radius"] > 0
