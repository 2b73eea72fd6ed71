import numpy as np
import polars as pl

from stages.learn.group_sums import group_codes, group_totals


def test_codes_follow_sorted_keys_and_first_rows():
    df = pl.DataFrame({"a": [2, 1, 2, 1, 2], "b": [5, 7, 5, 3, 9]})
    code, first = group_codes(df, ["a", "b"])
    assert code.tolist() == [2, 1, 2, 0, 3]          # (1,3) < (1,7) < (2,5) < (2,9)
    assert first.tolist() == [3, 1, 0, 4]


def test_totals_are_the_row_order_sums():
    rng = np.random.default_rng(0)
    df = pl.DataFrame({"src": rng.integers(0, 7, 5000)})
    v = rng.lognormal(0.0, 3.0, 5000)               # wide range: the order of addition shows
    got = group_totals(df, ["src"], v)
    for s in range(7):
        total = 0.0
        for x in v[df["src"].to_numpy() == s]:       # left to right, as the rows come
            total += x
        assert got[df["src"].to_numpy() == s][0] == total
    assert np.allclose(got, df.with_columns(v=v).select(pl.col("v").sum().over("src")).to_series().to_numpy(), rtol=1e-12)
