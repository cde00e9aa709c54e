"""``pp_r2r.io.schemas``: the one schema engine (jsonschema-rs) accepts every document a build
writes and catches real errors in them, each at its field: a value of the wrong type, a key
removed, an id that could reach the file system, a oneOf followed to the field that broke it."""

from __future__ import annotations

from pathlib import Path

import jsonschema_rs
import orjson
import pytest

from pp_r2r.builder import build_dataset
from pp_r2r.io import schemas
from pp_r2r.io.schemas import SchemaProblem, first_problem, is_valid, schema_problems
from pp_r2r.stats import dataset_stats

from conftest import sources

ROOT = Path(__file__).resolve().parent.parent
def load(path: Path):
    return orjson.loads(path.read_bytes())


@pytest.fixture(scope="module")
def documents(house_inputs_module, tmp_path_factory):
    """Every kind of document a build writes, for one and for two deletions per episode."""
    conn, files = house_inputs_module
    out = {}
    for k in (1, 2):
        built = build_dataset(conn, sources(files), tmp_path_factory.mktemp(f"k{k}"),
                              radius="none", deletions=k)
        d = built.directory
        out[f"entry-k{k}"] = ("entry", load(d / "R2R_train.json")[0])
        out[f"table-k{k}"] = ("deletable_edges", load(d / "deletable_edges" / "R2R_train.json")[:2])
        out[f"manifest-k{k}"] = ("manifest", load(d / "manifest.json"))
        out[f"stats-k{k}"] = ("stats", dataset_stats(d, connectivity=conn))
    return out


@pytest.fixture(scope="module")
def house_inputs_module(tmp_path_factory):
    from conftest import HOUSE, HOUSE_EDGES, house_entry, write_json, write_scan

    tmp = tmp_path_factory.mktemp("house")
    conn = tmp / "connectivity"
    write_scan(conn, "house", HOUSE, HOUSE_EDGES)
    train = write_json(tmp / "R2R_train.json", [
        house_entry(1, list("abcd")), house_entry(2, list("efg")), house_entry(4, list("efgcd"))])
    return conn, [train]


KINDS = [f"{kind}-k{k}" for kind in ("entry", "table", "manifest", "stats") for k in (1, 2)]


@pytest.mark.parametrize("kind", KINDS)
def test_built_documents_are_valid(documents, kind):
    name, doc = documents[kind]
    assert is_valid(name, doc) and schema_problems(name, doc) == []
    assert first_problem(name, doc) is None


WRONG_TYPE = {"entry": ("distance", "5"), "deletable_edges": ("[0].path_id", None),
              "manifest": ("version", 1), "stats": ("splits", "x")}


def _set(doc, path: str, value):
    """A copy of ``doc`` with the value at field ``path`` (``a.b``, ``[0].c``) replaced."""
    doc = orjson.loads(orjson.dumps(doc))
    parts = [int(p) if p.isdigit() else p for p in path.replace("[", ".").replace("]", "")
             .strip(".").split(".")]
    target = doc
    for part in parts[:-1]:
        target = target[part]
    target[parts[-1]] = value
    return doc


@pytest.mark.parametrize("kind", KINDS)
def test_a_wrong_type_is_caught_at_its_field(documents, kind):
    name, doc = documents[kind]
    field, value = WRONG_TYPE[name]
    bad = _set(doc, field, value)
    assert not is_valid(name, bad)
    assert field in [p.path for p in schema_problems(name, bad)]
    assert first_problem(name, bad).path == field


@pytest.mark.parametrize("kind", KINDS)
def test_every_required_key_removed_is_caught(documents, kind):
    name, doc = documents[kind]
    top = doc[0] if isinstance(doc, list) else doc
    schema = load(ROOT / "schemas" / f"{name}.schema.json")
    schema = schema.get("items", schema)
    required = schema.get("required") or schema["else"]["required"]  # entry: R2R's form
    assert required
    for key in required:
        bad = {k: v for k, v in top.items() if k != key}
        bad = [bad] + doc[1:] if isinstance(doc, list) else bad
        problems = schema_problems(name, bad)
        assert any(f'"{key}" is a required property' in p.message for p in problems), key


@pytest.mark.parametrize("value", ["../x", "17DRP5sb8fy\n", "", "x" * 65, "a b"])
def test_an_id_that_could_reach_the_file_system_is_refused(documents, value):
    """The schema's id pattern, guard included: a newline before the end is refused too."""
    _, doc = documents["entry-k1"]
    for field in ("scan", "path[1]"):
        bad = _set(doc, field, value)
        p = first_problem("entry", bad)
        assert p is not None and p.path == field
        assert p.message.endswith("is not a Matterport3D id - letters, digits, '_' and '-' "
                                  "(1 to 64), as Matterport3D's 17DRP5sb8fy")


@pytest.mark.parametrize("kind, field, value", [
    ("entry-k1", "perturbation.deleted_edge", ["a"]),
    ("entry-k2", "perturbation.deleted_edges", []),
])
def test_first_problem_names_the_field_inside_a_one_of(documents, kind, field, value):
    """The perturbation is one of two forms: the one problem named is the broken field of the
    form the entry is in, not "not valid under any of the given schemas"."""
    _, doc = documents[kind]
    bad = _set(doc, field, value)
    assert [p.path for p in schema_problems("entry", bad)] == ["perturbation"]
    assert first_problem("entry", bad).path == field


def test_problems_carry_their_parts():
    (p, *_) = schema_problems("deletable_edges", [{"path_id": 1}])
    assert p == SchemaProblem("[0]", p.message, (0,))
    assert "required property" in p.message


def test_schemas_are_draft_2020_12_with_ids():
    for path in sorted((ROOT / "schemas").glob("*.schema.json")):
        schema = load(path)
        assert jsonschema_rs.meta.is_valid(schema)
        assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
        assert schema["$id"].endswith(f"/{schema['schema_version']}/{path.name}")


def test_schema_names_and_a_missing_schema():
    assert schemas.schema_names() == ["deletable_edges", "entry", "manifest", "stats"]
    with pytest.raises(RuntimeError, match="nope.schema.json is not in .*broken installation"):
        schemas.load_schema("nope")
