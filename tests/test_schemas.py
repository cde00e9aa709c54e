"""``pp_r2r.io.schemas``: jsonschema-rs gives the verdict, plain jsonschema words the errors, and
the two agree: on every document a build writes and on every mutation of one (a value replaced
by a wrong one, a key removed), the problems are exactly plain jsonschema's, path and message."""

from __future__ import annotations

import functools
from pathlib import Path

import jsonschema
import orjson
import pytest

from pp_r2r.builder import build_dataset
from pp_r2r.io import schemas
from pp_r2r.io.schemas import SchemaProblem, first_problem, is_valid, schema_problems
from pp_r2r.stats import dataset_stats

from conftest import sources

ROOT = Path(__file__).resolve().parent.parent
WRONG = (None, "", -1, 2.5, True, [], {"x": 1}, ["x", 3], 1.0, "x" * 3, 10**20, "a\nb",
         "x" * 65)


def load(path: Path):
    return orjson.loads(path.read_bytes())


def mutations(instance, depth: int = 0):
    """Variants of ``instance`` with one value replaced by a wrong one, or one key removed (the
    first three items of each array are mutated)."""
    if isinstance(instance, dict):
        for key, value in instance.items():
            yield {k: v for k, v in instance.items() if k != key}
            for variant in mutations(value, depth + 1):
                yield {**instance, key: variant}
    elif isinstance(instance, list):
        for k, value in enumerate(instance[:3]):
            for variant in mutations(value, depth + 1):
                yield instance[:k] + [variant] + instance[k + 1:]
    if isinstance(instance, str):
        yield instance + "\n"  # Python's re lets a pattern's $ match before a final newline
    for w in WRONG:
        if w != instance or type(w) is not type(instance):
            yield w


@functools.cache
def plain_validator(name: str):
    return jsonschema.Draft202012Validator(load(ROOT / "schemas" / f"{name}.schema.json"))


def plain(name: str, instance) -> list[tuple[str, str]]:
    """Plain jsonschema's errors: (field path, message), sorted (an id of the wrong shape
    worded as io.schemas words it: what is accepted, not the regular expression)."""
    return sorted((schemas.field_path(e.absolute_path), schemas._message(e))
                  for e in plain_validator(name).iter_errors(instance))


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
    assert is_valid(name, doc) and schema_problems(name, doc) == [] and plain(name, doc) == []


def compared(name: str, doc) -> list:
    """The mutations of ``doc`` compared: all of them, every third one of the large stats
    documents (plain jsonschema takes milliseconds on each)."""
    variants = list(mutations(doc))
    return variants[::3] if name == "stats" else variants


@pytest.mark.slow  # make test-fast leaves it out
@pytest.mark.parametrize("kind", KINDS)
def test_mutated_documents_agree_with_plain_jsonschema(documents, kind):
    name, doc = documents[kind]
    variants = compared(name, doc)
    assert len(variants) > 100
    disagree = []
    for v in variants:
        want = plain(name, v)
        got = sorted((p.path, p.message) for p in schema_problems(name, v))
        if got != want or is_valid(name, v) != (want == []) or (
            first_problem(name, v) is None) != (want == []):
            disagree.append((v, got, want))
    assert disagree[:3] == []
    invalid = sum(not is_valid(name, v) for v in variants)
    assert len(variants) // 3 < invalid < len(variants)  # both verdicts are exercised


def test_the_mutations_are_many(documents):
    assert sum(len(compared(name, doc)) for name, doc in documents.values()) > 5000


def test_problems_carry_their_parts():
    (p, *_) = schema_problems("deletable_edges", [{"path_id": 1}])
    assert p == SchemaProblem("[0]", p.message, (0,))
    assert "required property" in p.message


def test_schemas_are_draft_2020_12_with_ids():
    for path in sorted((ROOT / "schemas").glob("*.schema.json")):
        schema = load(path)
        jsonschema.Draft202012Validator.check_schema(schema)
        assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
        assert schema["$id"].endswith(f"/{schema['schema_version']}/{path.name}")


def test_schema_names_and_a_missing_schema():
    assert schemas.schema_names() == ["deletable_edges", "entry", "manifest", "stats"]
    with pytest.raises(RuntimeError, match="nope.schema.json is not in .*broken installation"):
        schemas.load_schema("nope")
