"""Table schemas as the framework enforces them: field helper and ``conform``.

Stages declare an Arrow schema per output table (the project keeps them in
``schemas/``); the framework checks every table a stage returns against its
declaration before writing it (``conform``), so a stage that writes the wrong
thing fails loudly. Units and meanings travel in field metadata (``f``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import pyarrow as pa

T = TypeVar("T")


def f(name: str, type_: pa.DataType, unit: str | None = None, doc: str | None = None,
      nullable: bool = True) -> pa.Field:
    """A field with optional ``unit`` and ``doc`` metadata."""
    meta = {}
    if unit:
        meta["unit"] = unit
    if doc:
        meta["doc"] = doc
    return pa.field(name, type_, nullable=nullable, metadata=meta or None)


def per_schema(fn: Callable[..., T]) -> Callable[..., T]:
    """``fn(schema, *key)`` worked out once per schema and (hashable) key: walking a
    pa.Schema builds new Field objects on every call, which costs more than a small table.
    The schema is held beside the result, so its id is never reused while cached."""
    cache: dict[tuple, tuple[pa.Schema, T]] = {}

    @functools.wraps(fn)
    def once(schema: pa.Schema, *key: Any) -> T:
        hit = cache.get((id(schema), *key))
        if hit is None:
            hit = cache[(id(schema), *key)] = (schema, fn(schema, *key))
        return hit[1]
    return once


@per_schema
def _required(schema: pa.Schema) -> tuple[int, ...]:
    """Positions of the non-null fields."""
    return tuple(i for i, f in enumerate(schema) if not f.nullable)


class SchemaError(ValueError):
    """A table does not match its declared schema."""


def conform(table: pa.Table, schema: pa.Schema, name: str = "table") -> pa.Table:
    """Return ``table`` with exactly ``schema``'s columns, order and types.

    Missing columns or columns that cannot be cast safely are errors: a stage
    that writes the wrong thing must fail loudly, not write something close.
    """
    if table.schema.equals(schema, check_metadata=True):  # built to the schema: check nulls only
        for i in _required(schema):
            nulls = table.column(i).null_count
            if nulls:
                raise SchemaError(f"{name}.{schema.names[i]}: {nulls} nulls in a non-null column")
        return table
    have = set(table.column_names)
    missing = [name for name in schema.names if name not in have]
    if missing:
        raise SchemaError(f"{name}: missing columns {missing}")
    names = set(schema.names)
    extra = [c for c in table.column_names if c not in names]
    if extra:
        raise SchemaError(f"{name}: undeclared columns {extra}")
    cols = []
    for fld in schema:
        col = table.column(fld.name)
        if not col.type.equals(fld.type):
            try:
                col = col.cast(fld.type, safe=True)
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
                raise SchemaError(f"{name}.{fld.name}: {col.type} is not {fld.type}: {exc}") from exc
        if not fld.nullable and col.null_count:
            raise SchemaError(f"{name}.{fld.name}: {col.null_count} nulls in a non-null column")
        cols.append(col)
    return pa.Table.from_arrays(cols, schema=schema)
