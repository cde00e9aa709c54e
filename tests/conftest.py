"""Shared fixtures: hand-drawn scans written in the connectivity format, and the real data."""

from __future__ import annotations

import os
from pathlib import Path

import orjson
import pytest

REAL_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


def pose(x: float, y: float, z: float = 1.5) -> list[float]:
    """A row-major 4x4 pose with translation (x, y, z)."""
    return [1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, z, 0, 0, 0, 1]


def connectivity_items(positions: dict, edges, excluded=(), one_way=()) -> list[dict]:
    """Connectivity-file objects for viewpoints ``positions`` (name -> (x, y[, z])).

    ``edges`` are listed as unobstructed both ways, ``one_way`` pairs ``(a, b)`` only in ``a``'s
    object; names in ``excluded`` get ``included: false``.
    """
    names = list(positions)
    index = {n: i for i, n in enumerate(names)}
    unob = [[False] * len(names) for _ in names]
    for a, b in edges:
        unob[index[a]][index[b]] = unob[index[b]][index[a]] = True
    for a, b in one_way:
        unob[index[a]][index[b]] = True
    return [
        {
            "image_id": n,
            "pose": pose(*positions[n]),
            "included": n not in excluded,
            "visible": unob[index[n]],
            "unobstructed": unob[index[n]],
            "height": 1.5,
        }
        for n in names
    ]


def write_scan(directory: Path, scan: str, positions: dict, edges, **kw) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{scan}_connectivity.json"
    path.write_bytes(orjson.dumps(connectivity_items(positions, edges, **kw)))
    return path


def sources(paths) -> list:
    """:class:`~pp_r2r.io.annotations.AnnotationFile` of each path, as the CLI reads its arguments."""
    from pp_r2r.io.annotations import parse_annotation_arg

    return [parse_annotation_arg(str(p)) for p in paths]


def write_json(path: Path, obj) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(orjson.dumps(obj))
    return path


# A hand-drawn scan "house" (unit grid, metres), used by the build tests:
#
#   a --- b --- c --- d --- t
#   |     |     |
#   e --- f --- g
#
# (d, t) and (c, d) are bridges; every other edge lies on a cycle.
HOUSE = {
    "a": (0, 0), "b": (1, 0), "c": (2, 0), "d": (3, 0), "t": (4, 0),
    "e": (0, -1), "f": (1, -1), "g": (2, -1),
}
HOUSE_EDGES = [
    ("a", "b"), ("b", "c"), ("c", "d"), ("d", "t"),
    ("a", "e"), ("b", "f"), ("c", "g"), ("e", "f"), ("f", "g"),
]


def house_entry(path_id: int, path: list[str], **extra) -> dict:
    entry = {"distance": float(len(path) - 1), "scan": "house", "path_id": path_id,
             "path": path, "heading": 1.25, "instructions": ["go", "walk", "move"]}
    entry.update(extra)
    return entry


@pytest.fixture
def house_inputs(tmp_path):
    """A connectivity folder with the house scan and two R2R-format splits."""
    conn = tmp_path / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    train = write_json(tmp_path / "R2R_train.json", [
        house_entry(1, ["a", "b", "c", "d"]),       # steps 0, 1 deletable; (c, d) a bridge
        house_entry(2, ["e", "f", "g"], extra_field={"kept": [1, 2]}),
        house_entry(3, ["d", "t"]),                 # only a bridge: not perturbable
    ])
    val = write_json(tmp_path / "R2R_val_seen.json", [house_entry(7, ["f", "b", "c"])])
    return conn, [train, val]


@pytest.fixture(scope="session")
def real_data() -> Path:
    """``../shared/data``: skipped when absent, except in CI, where it must be there."""
    if not (REAL_DATA / "connectivity").is_dir():
        if os.environ.get("CI"):
            pytest.fail(f"CI needs the real data at {REAL_DATA}")
        pytest.skip(f"real data not found at {REAL_DATA}")
    return REAL_DATA


@pytest.fixture(scope="session")
def golden_build(real_data, tmp_path_factory):
    """``golden_build(NAME)``: the dataset directory of case NAME of ``tests/golden.py``, built
    from the real data once per session and shared by every test that reads it (none may
    change it)."""
    from golden import build

    out = tmp_path_factory.mktemp("golden")
    built: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in built:
            built[name] = build(name, real_data, out)
        return built[name]

    return get


@pytest.fixture(scope="session")
def mattersim():
    """The Matterport3D simulator's Python module (``make mattersim``): skipped when it is not
    installed, except in CI, where it must be."""
    try:
        import MatterSim
    except ImportError as err:
        if os.environ.get("CI"):
            pytest.fail(f"CI needs MatterSim (make mattersim): {err}")
        pytest.skip(f"MatterSim is not installed (make mattersim builds it): {err}")
    return MatterSim


@pytest.fixture(autouse=True)
def _no_connectivity_env(monkeypatch):
    """No test sees a connectivity folder that the shell's $PP_R2R_CONNECTIVITY names."""
    monkeypatch.delenv("PP_R2R_CONNECTIVITY", raising=False)


def pytest_collection_modifyitems(config, items):
    """A test that asks for :func:`real_data` is a ``realdata`` test (``make test-fast`` leaves
    them out), marked or not."""
    for item in items:
        if "real_data" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.realdata)
