"""Clustered frames as trajectories: ordering, continuity, and prototype changes.

Two consecutive rows belong to one move only when they share map, demo,
client and ``segment`` (extract starts a new segment at a respawn, teleport or
serverframe gap), so nothing learned from them crosses a trajectory break.
"""

from __future__ import annotations

import polars as pl
import pyarrow as pa

from .frames import frame

TRAJECTORY = ("map", "demo_id", "client", "segment")


def ordered(assignments: pa.Table | pl.DataFrame) -> pl.DataFrame:
    """Rows sorted by trajectory and frame, with a boolean ``cont`` column.

    ``cont`` is true when the row continues the previous row's segment.
    A missing ``segment`` column means one segment per (demo, client).
    """
    df = frame(assignments)
    if "segment" not in df.columns:
        df = df.with_columns(segment=pl.lit(0, pl.Int32))
    df = df.sort([*TRAJECTORY, "frame"])
    same = pl.lit(True)
    for k in TRAJECTORY:
        same = same & (pl.col(k) == pl.col(k).shift(1))
    return df.with_columns(cont=same.fill_null(False))


def changes(df: pl.DataFrame, col: str) -> pl.DataFrame:
    """(map, prev, next) for each continued row whose ``col`` changed."""
    return (df.with_columns(prev=pl.col(col).shift(1))
              .filter(pl.col("cont") & (pl.col("prev") != pl.col(col)))
              .select("map", pl.col("prev").alias("a"), pl.col(col).alias("b")))


def with_xyz(table: pa.Table | pl.DataFrame) -> pl.DataFrame:
    """A prototype table with its coordinates named x, y, z (also accepts origin_x, pos_x, ...)."""
    df = frame(table)
    rename = {}
    for axis in "xyz":
        if axis not in df.columns:
            for alt in (f"origin_{axis}", f"pos_{axis}", f"center_{axis}"):
                if alt in df.columns:
                    rename[alt] = axis
                    break
    return df.rename(rename)
