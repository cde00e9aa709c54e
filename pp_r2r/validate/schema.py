"""Schema problems as ``validate`` reports them (:func:`pp_r2r.io.schemas.schema_problems`:
jsonschema-rs's verdict and words)."""

from __future__ import annotations

from pp_r2r.io.schemas import SchemaProblem, schema_problems
from pp_r2r.validate.registry import Subject

__all__ = ["short", "schema_check", "describe"]


def short(text: str, limit: int = 200) -> str:
    """``text``, cut to ``limit`` characters.

    >>> short("abcdef", 5)
    'ab...'
    """
    return text if len(text) <= limit else text[: limit - 3] + "..."


def describe(p: SchemaProblem, path: str | None = None) -> str:
    """``field: message`` (``top level: ...`` for the whole document)."""
    where = p.path if path is None else path
    return f"{where or 'top level'}: {short(p.message)}"


def schema_check(sub: Subject, name: str, instance, **where) -> int:
    """Report each way ``instance`` breaks the schema ``name`` on ``sub``; how many."""
    problems = schema_problems(name, instance)
    for p in problems:
        sub.add("schema", describe(p), p.path or None, **where)
    return len(problems)
