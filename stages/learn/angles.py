"""Angles in degrees, wrapped to [-180, 180): the one formula every yaw and turn uses.

Python's, numpy's and polars' ``%`` all take the sign of the divisor, so the
same expression wraps a float, a numpy array or a polars expression; one copy
keeps the decoder's tables, the synthetic players and the bots bit-for-bit alike.
"""

from __future__ import annotations

from typing import TypeVar

A = TypeVar("A")  # float | np.ndarray | pl.Expr


def wrap180(a: A) -> A:
    """``a`` wrapped to [-180, 180) degrees (a float, a numpy array or a polars expression)."""
    return (a + 180.0) % 360.0 - 180.0
