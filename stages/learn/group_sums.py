"""Float sums per group, added in row order.

polars' parallel ``group_by`` (and ``.over``) may add one group's floats in another
order from run to run (seen with polars 1.36), so a probability or an interval could
differ in its last bits between two runs on the same data. ``np.bincount`` adds in row
order: same rows in the same order, same bits.
"""

from __future__ import annotations

import numpy as np
import polars as pl


def group_codes(df: pl.DataFrame, keys: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(dense group id per row, in sorted key order; row index of each group's first row)."""
    code = np.zeros(df.height, np.int64)
    for k in keys:
        _, inv = np.unique(df[k].to_numpy(), return_inverse=True)
        code = code * (int(inv.max(initial=-1)) + 1) + inv
    _, first, code = np.unique(code, return_index=True, return_inverse=True)
    return code.reshape(-1), first


def group_totals(df: pl.DataFrame, keys: list[str], values: np.ndarray) -> np.ndarray:
    """Per row, the sum of ``values`` over its group (like ``pl.col(...).sum().over(keys)``)."""
    code, first = group_codes(df, keys)
    return np.bincount(code, weights=np.asarray(values, np.float64), minlength=len(first))[code]
