"""frames.table: rows to a stage's schema; frames.frame: Arrow or polars in, polars out."""

from __future__ import annotations

import math

import polars as pl
import pyarrow as pa

from schemas import arena
from stages.learn.frames import frame, table

SCHEMA = pa.schema([pa.field("map", pa.string(), nullable=False), pa.field("n", pa.int32()),
                    pa.field("w1", pa.float64()), pa.field("goals", pa.list_(pa.string()))])


def test_rows_take_the_schema_order_and_types_a_missing_key_is_null_nan_stays_nan():
    rows = [{"w1": 1, "map": "a", "n": 3, "extra": "dropped", "goals": ["x", "y"]},
            {"map": "b", "w1": float("nan")}]
    t = table(rows, SCHEMA)
    assert t.schema == SCHEMA
    assert t.column("n").to_pylist() == [3, None] and t.column("goals").to_pylist() == [["x", "y"], None]
    w1 = t.column("w1").to_pylist()
    assert w1[0] == 1.0 and math.isnan(w1[1]) and t.column("w1").null_count == 0


def test_no_rows_is_the_empty_table_of_the_schema():
    t = table([], arena.HUMANNESS)
    assert t.num_rows == 0 and t.schema == arena.HUMANNESS


def test_frame_passes_polars_through_and_reads_arrow():
    df = pl.DataFrame({"a": [1, 2]})
    assert frame(df) is df
    assert frame(df.to_arrow()).equals(df)
