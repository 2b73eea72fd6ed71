"""schemas.conform: the contract every written table passes through."""

from __future__ import annotations

import pyarrow as pa
import pytest

from pipeline.schema import SchemaError, conform, f

SCHEMA = pa.schema([f("id", pa.string(), nullable=False), f("x", pa.float32(), unit="qu")])


def test_a_table_built_to_the_schema_is_returned_as_is():
    t = pa.Table.from_arrays([pa.array(["a", "b"]), pa.array([1.0, 2.0], pa.float32())], schema=SCHEMA)
    assert conform(t, SCHEMA) is t


def test_nulls_in_a_non_null_column_are_refused_even_with_the_exact_schema():
    t = pa.Table.from_arrays([pa.array(["a", None]), pa.array([1.0, 2.0], pa.float32())], schema=SCHEMA)
    with pytest.raises(SchemaError, match="id: 1 nulls"):
        conform(t, SCHEMA, "t")


def test_other_tables_are_cast_safely_reordered_and_given_the_metadata():
    t = pa.table({"x": pa.array([1, 2], pa.int64()), "id": ["a", "b"]})
    out = conform(t, SCHEMA)
    assert out.schema.equals(SCHEMA, check_metadata=True)
    assert out.column("x").to_pylist() == [1.0, 2.0]
    with pytest.raises(SchemaError, match="missing columns"):
        conform(t.drop_columns(["id"]), SCHEMA)
    with pytest.raises(SchemaError, match="x: string is not float"):
        conform(t.set_column(0, "x", pa.array(["p", "q"])), SCHEMA)
