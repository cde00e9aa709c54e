"""PP-R2R as Parquet, the way dataset hubs serve it (``pp-r2r export --to parquet``).

One Parquet file per split, ``data/{split}.parquet``, one row per entry and one column per
field, with the types Arrow infers from the entries: strings, integers and floats as such
(a field with integers in some entries and floats in others is a float column; JSON's ``0``
and ``0.0`` are the same number), paths and instructions as lists of strings, the
``perturbation`` as a struct. Every field of every entry is kept; a field that an entry lacks
reads back as null there. A field whose values no single column type can hold (a string in
one entry, a number in another) is refused, naming the file, the entry and the field.

``pyarrow`` is an optional dependency (the ``hub`` extra); its absence is a one-line
:class:`~pp_r2r.errors.MissingDependency`.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Sequence

from pp_r2r.errors import AnnotationError, MissingDependency

__all__ = ["require_pyarrow", "entries_table", "parquet_bytes", "describe_type"]


def require_pyarrow():
    """The ``pyarrow`` module (with ``pyarrow.parquet``), or a MissingDependency naming the
    extra."""
    try:
        import pyarrow
        import pyarrow.parquet  # noqa: F401
    except ImportError as err:
        raise MissingDependency(
            "export --to parquet needs pyarrow, which is not installed - pip install -e "
            "'.[hub]' in the pp-r2r repository folder (or pip install pyarrow)"
        ) from err
    return pyarrow


def describe_type(value) -> str:
    """A JSON value's kind, in words for an error message.

    >>> describe_type("x"), describe_type(1.5), describe_type([1]), describe_type(None)
    ('a string', 'a number', 'a list', 'null')
    """
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true or false"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        return "a list"
    return "an object" if isinstance(value, dict) else type(value).__name__


def _where(source: Path, k: int, entry) -> str:
    pid = entry.get("path_id") if isinstance(entry, dict) else None
    return f"{source}: entry {k}" + (f" (path_id {pid})" if pid is not None else "")


def _conflict(pa, entries: Sequence[dict], f: str, source: Path, err: Exception
              ) -> AnnotationError:
    """The first entry whose value of field ``f`` no one column type holds with the first
    entry's value (the first that is not null)."""
    first = None
    for k, e in enumerate(entries):
        v = e.get(f)
        if v is None:
            continue
        if first is None:
            first = (k, v)
            continue
        try:
            pa.array([first[1], v])
        except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError):
            return AnnotationError(
                f"{_where(source, k, e)}: field '{f}' is {describe_type(v)}, where entry "
                f"{first[0]} has {describe_type(first[1])} (or their items differ so) - a "
                "Parquet column holds one type")
    return AnnotationError(f"{source}: field '{f}': no Parquet column holds its values: {err}")


def entries_table(entries: Sequence, source: Path):
    """The ``pyarrow.Table`` of one split's entries (see the module's docstring).

    Raises :class:`~pp_r2r.errors.AnnotationError` for an entry that is not an object, or a
    field whose values no one column type holds.
    """
    pa = require_pyarrow()
    for k, e in enumerate(entries):
        if not isinstance(e, dict):
            raise AnnotationError(f"{_where(source, k, e)}: not an object")
    columns = {}
    for f in dict.fromkeys(f for e in entries for f in e):  # every field, in first-seen order
        try:
            columns[f] = pa.array([e.get(f) for e in entries])
        except (pa.ArrowInvalid, pa.ArrowTypeError, pa.ArrowNotImplementedError) as err:
            raise _conflict(pa, entries, f, source, err) from err
    table = pa.table(columns)
    for f in table.schema:
        if pa.types.is_struct(f.type) and f.type.num_fields == 0:
            raise AnnotationError(f"{source}: field '{f.name}' is an empty object in every "
                                  "entry - Parquet cannot store a struct without fields")
    return table


def parquet_bytes(table) -> bytes:
    """The Parquet file of ``table``: zstd-compressed, the same bytes for the same table and
    pyarrow version."""
    require_pyarrow()
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    return buf.getvalue()
