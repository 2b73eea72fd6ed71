"""The table builder's Arrow helpers build what pyarrow's own constructors would."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from stages.demo.arrays import dictionary_column, masked, repeated


@pytest.mark.parametrize("n", [0, 1, 7, 8, 9, 1000])
def test_dictionary_column_matches_take(n):
    rng = np.random.default_rng(n)
    values = pa.array(["a", "bb", "ccc"])
    index = rng.integers(-1, 3, n).astype(np.int32)
    missing = int((index < 0).sum())
    got = dictionary_column(index, missing, values)
    got.validate(full=True)
    assert got.null_count == missing
    # the same strings, null exactly where the index is -1 (the packed bitmap's bit order)
    want = values.take(pa.array(np.where(index < 0, 0, index), mask=index < 0))
    assert got.cast(pa.string()).equals(want)


def test_dictionary_column_without_missing():
    got = dictionary_column(np.array([2, 0, 1], np.int32), 0, pa.array(["x", "y", "z"]))
    assert got.null_count == 0 and got.to_pylist() == ["z", "x", "y"]


def test_repeated():
    r = repeated("id", 5)
    r.validate(full=True)
    assert r.to_pylist() == ["id"] * 5 and len(r.dictionary) == 1


@pytest.mark.parametrize("type_", [pa.int16(), pa.int32(), pa.int64(), pa.float32()])
@pytest.mark.parametrize("n", [0, 5, 64, 1001])
def test_masked_matches_pyarrow(type_, n):
    rng = np.random.default_rng(n)
    values = rng.integers(-3000, 3000, n) * (0.125 if type_ == pa.float32() else 1)
    null = rng.random(n) < 0.3
    got = masked(values, null, type_)
    got.validate(full=True)
    assert got.type == type_ and got.equals(pa.array(np.where(null, 0, values), type_, mask=null))
