"""Moments merged file by file against numpy over all rows at once (the gold)."""

from __future__ import annotations

import numpy as np
import pytest

from stages.export.stats import Moments, Stats


def test_merged_moments_equal_numpy_over_the_concatenation():
    rng = np.random.default_rng(0)
    parts = [rng.normal(1000.0, 50.0, (n, 3)) for n in (7, 1, 400, 30)]
    parts[2][5, 1] = np.nan  # a missing component is left out of its own figures only
    m = Moments()
    for p in parts:
        m.add(p)
    x = np.concatenate(parts)
    d = m.to_dict()
    np.testing.assert_allclose(d["mean"], np.nanmean(x, axis=0), rtol=1e-12)
    np.testing.assert_allclose(d["std"], np.nanstd(x, axis=0), rtol=1e-9)
    assert d["min"] == pytest.approx(np.nanmin(x, axis=0).tolist())
    assert d["max"] == pytest.approx(np.nanmax(x, axis=0).tolist())
    assert d["count"] == [438]


def test_a_scalar_feature_and_a_component_never_seen():
    s = Stats()
    s.add({"frame_index": np.arange(4), "v": np.array([[np.nan, 1.0], [np.nan, 3.0]])})
    s.add({"frame_index": np.arange(2), "v": np.array([[np.nan, 5.0]])})
    d = s.to_dict()
    assert d["frame_index"] == {"min": [0.0], "max": [3.0], "mean": [(6 + 1) / 6],
                                "std": [pytest.approx(np.std([0, 1, 2, 3, 0, 1]))], "count": [6]}
    assert d["v"]["mean"] == [None, 3.0] and d["v"]["min"] == [None, 1.0]
