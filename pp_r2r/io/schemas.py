"""The JSON Schemas of ``schemas/``, as installed with the package."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import orjson

__all__ = ["SCHEMA_NAMES", "schema_dir", "load_schema"]

SCHEMA_NAMES = ("entry", "manifest", "deletable_edges")


def schema_dir() -> Path:
    """``pp_r2r/schemas`` in an installed wheel; the repository's ``schemas/`` in a checkout."""
    installed = Path(__file__).parent.parent / "schemas"
    return installed if installed.is_dir() else Path(__file__).parent.parent.parent / "schemas"


@cache
def load_schema(name: str) -> dict:
    """The schema ``schemas/{name}.schema.json`` as a dict."""
    return orjson.loads((schema_dir() / f"{name}.schema.json").read_bytes())
