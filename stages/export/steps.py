"""The steps of one data file: extract's states and actions, cluster's waypoints and
situations, ingest's view angles, joined per frame for a run of whole episodes.

A job reads only its slice: the rows of its demos (``demo_id`` statistics skip the
other row groups and, in ingest's parts, the other files) and of its segments. The
state holds the *current* velocity (origin difference to the previous frame); the
action is what the player does next (extract's velocity to the next frame in the view
frame, and the view-angle change to the next frame), so no action leaks into its state
but on an episode's first frame, whose velocity is the next frame's (it has no previous).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline.context import item_parts, scan_table
from pipeline.schema import conform
from schemas.export import LEROBOT_INDEX, STEPS

from ..learn.angles import wrap180
from .layout import FPS

KEY = ["demo_id", "client", "frame"]
STATE_HEAD = ["x", "y", "z", "vel_x", "vel_y", "vel_z", "yaw", "pitch", "health", "armor"]
STATE_TAIL = ["waypoint", "situation"]
ACTION_NAMES = ["forward", "side", "up", "turn_yaw", "turn_pitch"]
INVENTORY_PREFIX = "inventory."


@dataclass(frozen=True)
class Sources:
    """The version folders an export reads (picklable: jobs get it as is)."""

    ingest: Path
    extract: Path
    cluster: Path

    def scan(self, stage: str, table: str) -> pl.LazyFrame:
        return scan_table(getattr(self, stage), table)

    def frames(self, demo_ids: Sequence[str]) -> pl.LazyFrame:
        """Ingest's frames of ``demo_ids``: only their parts where the version says which."""
        parts = item_parts(self.ingest, "frames", demo_ids)
        scan = (pl.scan_parquet([str(p) for p in parts]) if parts
                else self.scan("ingest", "frames"))
        return scan.filter(pl.col("demo_id").is_in(list(demo_ids)))


def state_names(items: Sequence[str]) -> list[str]:
    """Names of ``observation.state``'s components, the inventory's one per item."""
    return [*STATE_HEAD, *(INVENTORY_PREFIX + it for it in items), *STATE_TAIL]


def _velocity(axis: str) -> pl.Expr:
    """World velocity from the origin difference to the previous frame of the segment
    (to the next on its first frame; 0 for a one-frame segment). Rows in segment and frame
    order: a shift within the segment is a shift of the whole column, masked at its ends."""
    pos, t, seg = pl.col(axis).cast(pl.Float64), pl.col("time_s"), pl.col("segment")
    prev, after = seg.shift(1) == seg, seg.shift(-1) == seg
    back_dt, fwd_dt = t - t.shift(1), t.shift(-1) - t
    back = pl.when(prev & (back_dt > 0)).then((pos - pos.shift(1)) / back_dt)
    fwd = pl.when(after & (fwd_dt > 0)).then((pos.shift(-1) - pos) / fwd_dt)
    return back.fill_null(fwd).fill_null(0.0).cast(pl.Float32)


def build(src: Sources, eps: pl.DataFrame) -> pl.DataFrame:
    """The steps of the episodes ``eps`` (consecutive rows of :func:`plan.episodes` with
    ``task_index``), in episode and frame order, with the columns of ``schemas.export.STEPS``."""
    demos = eps["demo_id"].unique().sort()
    window = (pl.col("demo_id").is_between(pl.lit(demos[0]), pl.lit(demos[-1]))
              & pl.col("segment").is_between(eps["segment"].min(), eps["segment"].max()))
    states = (src.scan("extract", "states").filter(window)
              .select(*KEY, "segment", "time_s", "x", "y", "z", "health", "armor", "inventory"))
    frame_of_segment = ["segment", "frame"]  # (segment ids are unique over the table)
    actions = (src.scan("extract", "actions").filter(window)
               .select(*frame_of_segment, "forward", "side", "up", pl.col("yaw").alias("turn_yaw"),
                       pl.col("pitch").alias("turn_pitch"), "primitive"))
    places = (src.scan("cluster", "assignments").filter(window)
              .select(*frame_of_segment, "waypoint", "situation"))
    view = (src.frames(demos.to_list())
            .select(*KEY, wrap180(pl.col("yaw")).cast(pl.Float32).alias("yaw"),
                    wrap180(pl.col("pitch")).cast(pl.Float32).alias("pitch")))
    ep = eps.lazy().select("segment", "episode_index", "dataset_from_index", "task_index")
    # extract's rows are in segment and frame order; every join keeps it
    df = (states.join(ep, on="segment", maintain_order="left")
          .join(actions, on=frame_of_segment, how="left", maintain_order="left")
          .join(places, on=frame_of_segment, how="left", maintain_order="left")
          .join(view, on=KEY, how="left", maintain_order="left"))
    first = int(eps["dataset_from_index"].min())  # the episodes' steps are consecutive
    index = pl.int_range(pl.len(), dtype=pl.Int64) + first
    df = df.with_columns(index.alias("index"), *(_velocity(a).alias(f"vel_{a}") for a in "xyz"))
    frame_index = pl.col("index") - pl.col("dataset_from_index")
    df = df.with_columns(frame_index.alias("frame_index"),
                         (frame_index / FPS).cast(pl.Float32).alias("timestamp"))
    return df.select(STEPS.names).collect()


def flat(df: pl.DataFrame) -> pa.Table:
    """``df`` as the ``steps`` table of ``--format episodes``."""
    return conform(df.to_arrow(), STEPS, "export.steps")


def vectors(df: pl.DataFrame, items: Sequence[str]) -> dict[str, np.ndarray]:
    """``observation.state`` and ``action`` as float32 matrices (NaN where a value is
    missing: a frame without a waypoint), and ``action.primitive`` (-1 on the episode's
    last step, which has no next frame to act towards)."""
    held = [pl.col("inventory").list.contains(pl.lit(it)).fill_null(False) for it in items]
    state = df.select(*STATE_HEAD, *(h.alias(INVENTORY_PREFIX + it) for h, it in zip(held, items)),
                      *STATE_TAIL)
    return {"observation.state": state.cast(pl.Float32).fill_null(np.nan).to_numpy(),
            "action": df.select(ACTION_NAMES).cast(pl.Float32).fill_null(np.nan).to_numpy(),
            "action.primitive": df["primitive"].fill_null(-1).cast(pl.Int64).to_numpy()}


def lerobot(df: pl.DataFrame, vecs: dict[str, np.ndarray]) -> pa.Table:
    """A LeRobot data file: the vector features as fixed-size lists, then the index columns."""
    cols, fields = [], []
    for name, mat in vecs.items():
        if mat.ndim == 2:
            arr = pa.FixedSizeListArray.from_arrays(pa.array(mat.ravel(), pa.float32()), mat.shape[1])
        else:
            arr = pa.array(mat, pa.int64())
        cols.append(arr)
        fields.append(pa.field(name, arr.type, nullable=False))
    index = conform(df.select(LEROBOT_INDEX.names).to_arrow(), LEROBOT_INDEX, "export.data")
    return pa.Table.from_arrays([*cols, *index.columns],
                                schema=pa.schema([*fields, *LEROBOT_INDEX]))
