"""The JSON Schemas of ``schemas/``, as installed with the package, and the one way to check
against them: **jsonschema-rs** (draft 2020-12), for the verdict and for the words of each
error. It checks an entry of the real build in a few microseconds; ``pp-r2r validate`` checks
every entry and record of a build (some 30,000 for R2R) within its time, which plain
jsonschema, at about a millisecond an entry, could not. Formats (``date-time``) are
annotations, not assertions, as draft 2020-12 has them by default.

>>> is_valid("manifest", {"name": 1})
False
>>> schema_problems("manifest", {"name": 1})[0].message
'"version" is a required property'
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import NamedTuple

import orjson

__all__ = ["SCHEMA_NAMES", "SchemaProblem", "schema_dir", "schema_names", "load_schema",
           "schema_problems", "first_problem", "is_valid", "clear_cache"]

SCHEMA_NAMES = ("entry", "manifest", "deletable_edges")


def schema_dir() -> Path:
    """``pp_r2r/schemas`` in an installed wheel; the repository's ``schemas/`` in a checkout."""
    installed = Path(__file__).parent.parent / "schemas"
    return installed if installed.is_dir() else Path(__file__).parent.parent.parent / "schemas"


def schema_names() -> list[str]:
    """The names of the schemas installed (``deletable_edges``, ``entry``, ...), sorted."""
    return sorted(p.name.removesuffix(".schema.json") for p in schema_dir().glob("*.schema.json"))


@cache
def load_schema(name: str) -> dict:
    """The schema ``schemas/{name}.schema.json`` as a dict."""
    path = schema_dir() / f"{name}.schema.json"
    if not path.is_file():
        raise RuntimeError(f"{path.name} is not in {schema_dir()}: a broken installation")
    return orjson.loads(path.read_bytes())


class SchemaProblem(NamedTuple):
    """One way an instance breaks a schema."""

    path: str
    """Where, as a field path: ``perturbation.deleted_edge[0]`` (``""`` for the whole)."""
    message: str
    """jsonschema-rs's message (the values in it written as JSON)."""
    parts: tuple[str | int, ...] = ()
    """The same place as keys and indices: ``("perturbation", "deleted_edge", 0)``."""


def field_path(parts) -> str:
    """``['perturbation', 'detour', 2]`` -> ``perturbation.detour[2]`` (``""`` for none).

    >>> field_path(["perturbation", "detour", 2]), field_path([3, "steps"]), field_path([])
    ('perturbation.detour[2]', '[3].steps', '')
    """
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


@cache
def _validator(name: str):
    """The jsonschema-rs validator of ``name`` (of :func:`without_lookahead`'s schema)."""
    import jsonschema_rs

    return jsonschema_rs.Draft202012Validator(without_lookahead(load_schema(name)),
                                              validate_formats=False)


_GUARD = "(?!\\n)$"


def without_lookahead(schema):
    r"""``schema`` with each pattern's ``(?!\n)`` before its final ``$`` dropped, for
    jsonschema-rs.

    The guard, in the installed schema for every reader of it, keeps engines whose ``$`` also
    matches before a final newline (Python's ``re``, among others) from accepting
    ``"17DRP5sb8fy\n"`` as an id. In jsonschema-rs's engine ``$`` matches only at the very end
    already, and the look-ahead would make it take its backtracking path: an entry of the real
    build is checked in about 9 us with the guard and 1.9 us without (the entry schema's two id
    patterns meet some 25 ids an entry). ``tests/test_schemas.py`` checks that ids with a
    newline are refused all the same.

    >>> without_lookahead({"items": {"pattern": "^[a-z]{1,4}(?!\\n)$"}})
    {'items': {'pattern': '^[a-z]{1,4}$'}}
    """
    if isinstance(schema, dict):
        return {k: (_unguarded(v) if k == "pattern" and isinstance(v, str)
                    else without_lookahead(v)) for k, v in schema.items()}
    if isinstance(schema, list):
        return [without_lookahead(v) for v in schema]
    return schema


def _unguarded(pattern: str) -> str:
    return pattern[:-len(_GUARD)] + "$" if pattern.endswith(_GUARD) else pattern


def clear_cache() -> None:
    """Forget the schemas read and the validators made (after :func:`schema_dir` changed)."""
    for fn in (load_schema, _validator):
        fn.cache_clear()


def is_valid(name: str, instance) -> bool:
    """Whether ``instance`` satisfies the schema ``name`` (``entry``, ``manifest``...)."""
    return _validator(name).is_valid(instance)


_WEAK = ("OneOfNotValid", "OneOfMultipleValid", "AnyOf")


def _relevance(error) -> tuple:
    """How relevant an error is, higher first: nearer the top of the instance, then not a
    ``oneOf``/``anyOf`` (whose alternatives say more), as jsonschema's ``best_match`` ranks."""
    return -len(error.instance_path), type(error.kind).__name__ not in _WEAK


def _problem(error) -> SchemaProblem:
    parts = tuple(error.instance_path)
    return SchemaProblem(field_path(parts), _message(error), parts)


def schema_problems(name: str, instance) -> list[SchemaProblem]:
    """Every way ``instance`` breaks the schema ``name``, the most relevant first; ``[]`` when
    it satisfies it.

    >>> [p.path for p in schema_problems("entry", {"scan": 1})][:2]
    ['', '']
    >>> schema_problems("deletable_edges", [])
    []
    """
    if is_valid(name, instance):
        return []
    errors = sorted(_validator(name).iter_errors(instance), key=_relevance, reverse=True)
    return [_problem(e) for e in errors]


def _message(error) -> str:
    """jsonschema-rs's message, but for an id of the wrong shape the words of
    :func:`pp_r2r.io.names.check_id` (what is accepted) rather than the regular expression.

    >>> [p.message for p in schema_problems("entry", {"scan": "../x"}) if p.path == "scan"]
    ["'../x' is not a Matterport3D id - letters, digits, '_' and '-' (1 to 64), as ...]
    """
    from pp_r2r.io.names import ID_PATTERN, ID_SHAPE, printable

    kind = error.kind
    if type(kind).__name__ == "Pattern" and kind.pattern in (ID_PATTERN, _unguarded(ID_PATTERN)):
        return f"{printable(repr(error.instance))} is not a Matterport3D id - {ID_SHAPE}"
    return error.message


def first_problem(name: str, instance) -> SchemaProblem | None:
    """The one problem to name first when ``instance`` breaks the schema ``name``, or ``None``.

    The most relevant error (as :func:`schema_problems` orders them), followed into the
    alternatives of a ``oneOf`` or ``anyOf`` down to the deepest failing field of the
    alternative that got furthest, so that a one-line message can name that field
    (``schema_problems`` reports such an error at the ``oneOf`` itself).

    >>> first_problem("manifest", {"name": 1}).message
    '"version" is a required property'
    """
    if is_valid(name, instance):
        return None
    best = max(_validator(name).iter_errors(instance), key=_relevance, default=None)
    if best is None:
        return None
    while type(best.kind).__name__ in _WEAK and getattr(best.kind, "context", None):
        inner = [e for alternative in best.kind.context for e in alternative]
        if not inner:
            break
        best = min(inner, key=_relevance)
    return _problem(best)
