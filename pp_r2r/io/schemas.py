"""The JSON Schemas of ``schemas/``, as installed with the package."""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import NamedTuple

import orjson

__all__ = ["SCHEMA_NAMES", "SchemaProblem", "schema_dir", "load_schema", "schema_problems",
           "is_valid"]

SCHEMA_NAMES = ("entry", "manifest", "deletable_edges")


def schema_dir() -> Path:
    """``pp_r2r/schemas`` in an installed wheel; the repository's ``schemas/`` in a checkout."""
    installed = Path(__file__).parent.parent / "schemas"
    return installed if installed.is_dir() else Path(__file__).parent.parent.parent / "schemas"


@cache
def load_schema(name: str) -> dict:
    """The schema ``schemas/{name}.schema.json`` as a dict."""
    return orjson.loads((schema_dir() / f"{name}.schema.json").read_bytes())


class SchemaProblem(NamedTuple):
    """One way an instance breaks a schema."""

    path: str
    """Where, as a field path: ``perturbation.deleted_edge[0]`` (``""`` for the whole)."""
    message: str


def _field_path(parts) -> str:
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


@cache
def _validator(name: str):
    import jsonschema

    schema = load_schema(name)
    return jsonschema.validators.validator_for(schema)(schema)


def is_valid(name: str, instance) -> bool:
    """Whether ``instance`` satisfies the schema ``name`` (``entry``, ``manifest``...)."""
    return _validator(name).is_valid(instance)


def schema_problems(name: str, instance) -> list[SchemaProblem]:
    """Every way ``instance`` breaks the schema ``name``, the most relevant first; ``[]`` when
    it satisfies it.

    >>> schema_problems("manifest", {"name": 1})[0].path
    ''
    """
    import jsonschema

    errors = list(_validator(name).iter_errors(instance))
    errors.sort(key=jsonschema.exceptions.relevance, reverse=True)
    return [SchemaProblem(_field_path(e.absolute_path), e.message) for e in errors]


def first_problem(name: str, instance) -> SchemaProblem | None:
    """The one problem to name first when ``instance`` breaks the schema ``name``, or ``None``.

    The most relevant error (as :func:`schema_problems` orders them), followed into the
    alternatives of a ``oneOf`` down to the deepest failing field of the alternative that got
    furthest, so that a one-line message can name that field (``schema_problems`` reports such
    an error at the ``oneOf`` itself).

    >>> first_problem("manifest", {"name": 1}).message
    "'version' is a required property"
    """
    import jsonschema

    key = jsonschema.exceptions.relevance
    best = max(_validator(name).iter_errors(instance), key=key, default=None)
    if best is None:
        return None
    while best.context:
        best = min(best.context, key=key)
    return SchemaProblem(_field_path(best.absolute_path), best.message)
