"""Picklable handles on upstream tables, for work that runs somewhere else.

A stage that fans out (``ctx.map``) hands its jobs ``ctx.ref(stage, table)``
instead of rows: each job reads just the columns and rows it needs where it
runs -- a pool worker, or a Dask worker on the shared disk -- so the stage
process never holds (or pickles) a copy per job.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds

#: column -> value (equal) or list/tuple of values (one of): rows meeting every term
Where = Mapping[str, Any] | None


def _is_set(value: Any) -> bool:
    return isinstance(value, (list, tuple, set, frozenset))


def _expression(where: Where, schema: pa.Schema) -> ds.Expression | None:
    expr = None
    for col, value in (where or {}).items():
        typ = schema.field(col).type
        term = (ds.field(col).isin(pa.array(sorted(value), typ)) if _is_set(value)
                else ds.field(col) == pa.scalar(value, typ))
        expr = term if expr is None else expr & term
    return expr


@dataclass(frozen=True)
class TableRef:
    """A table of a stage's version folder: a ``<table>.parquet`` or a folder of parts."""

    path: str
    schema: pa.Schema | None = None

    def read(self, columns: list[str] | None = None, where: Where = None) -> pa.Table:
        p = Path(self.path)
        if not p.exists():
            raise FileNotFoundError(p)
        data = ds.dataset(p, format="parquet", schema=self.schema if p.is_dir() else None)
        return data.to_table(columns=columns, filter=_expression(where, data.schema))


@dataclass(frozen=True)
class MemoryRef:
    """The same handle on an in-memory table (``pipeline.testing.MemoryContext``)."""

    table: pa.Table

    def read(self, columns: list[str] | None = None, where: Where = None) -> pa.Table:
        t = self.table
        for col, value in (where or {}).items():
            typ = t.schema.field(col).type
            t = t.filter(pc.is_in(t[col], pa.array(sorted(value), typ)) if _is_set(value)
                         else pc.equal(t[col], pa.scalar(value, typ)))
        return t.select(columns) if columns else t
