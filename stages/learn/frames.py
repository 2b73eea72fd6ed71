"""Between Arrow tables and polars frames, as the stages hand them to each other.

Stages store and pass Arrow tables; the code that computes works in polars.
:func:`frame` lets a function take either; :func:`table` turns rows built in
Python into a table of a stage's schema (types, order and docs from the schema).
"""

from __future__ import annotations

import polars as pl
import pyarrow as pa


def frame(table: pa.Table | pl.DataFrame) -> pl.DataFrame:
    """A polars frame of an Arrow or polars table."""
    return table if isinstance(table, pl.DataFrame) else pl.from_arrow(table)


def table(rows: list[dict], schema: pa.Schema) -> pa.Table:
    """``rows`` as a table of ``schema``: its columns in its order, a key a row lacks is
    null, other keys are dropped; the values are cast to the schema's types."""
    if not rows:
        return schema.empty_table()
    df = pl.DataFrame(rows, infer_schema_length=None)
    df = df.with_columns(pl.lit(None).alias(n) for n in schema.names if n not in df.columns)
    return df.select(schema.names).to_arrow().cast(schema)
