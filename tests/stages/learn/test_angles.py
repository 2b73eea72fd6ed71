"""wrap180: one wrap for floats, numpy arrays and polars expressions, equal to the bit."""

from __future__ import annotations

import numpy as np
import polars as pl

from stages.learn.angles import wrap180

RAW = [0.0, 179.5, 180.0, -180.0, -180.5, 359.5, 540.0, -725.25, 1e-300, -1e-300]
WANT = [0.0, 179.5, -180.0, -180.0, 179.5, -0.5, -180.0, -5.25, 0.0, 0.0]  # tiny: absorbed by +180


def test_wrap_lands_in_the_half_open_range():
    assert [wrap180(a) for a in RAW] == WANT


def test_numpy_and_polars_agree_with_floats_bit_for_bit():
    floats = np.array([wrap180(a) for a in RAW])
    arr = wrap180(np.array(RAW))
    col = pl.DataFrame({"a": RAW}).select(wrap180(pl.col("a")))["a"].to_numpy()
    assert floats.tobytes() == arr.tobytes() == col.tobytes()
