"""How human the bots move: distributions of bot and human frames, compared.

Per map, from ingest-style ``frames`` (living, valid frames only) and
``events`` tables of the bots' demos and of the humans' demos:

* ``speed``: horizontal speed |(vx, vy)| per frame (qu/s);
* ``yaw_rate``: |yaw change| between consecutive frames of a demo, wrapped
  to [-180, 180), per second (deg/s);
* ``pitch``: view pitch per frame (deg);
* ``jump_rate``: jumps per second in windows of ``WINDOW_S`` of a demo (a jump:
  vertical speed from at most ``GROUND_VZ`` to at least ``JUMP_VZ``; a baseq2
  jump starts at 270 qu/s);
* ``pickup_interval``: seconds between consecutive pickups of a demo.

Each metric gets the two-sample Kolmogorov-Smirnov statistic (shape, in
[0, 1]) and the 1-Wasserstein distance (in the metric's unit: how far mass
must move), plus both medians; a side without values gives nulls, never a guess.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from schemas.arena import HUMANNESS_METRICS

FRAME_S = 0.1
WINDOW_S = 10.0
GROUND_VZ, JUMP_VZ = 10.0, 200.0
UNITS = {"speed": "qu/s", "yaw_rate": "deg/s", "pitch": "deg", "jump_rate": "1/s",
         "pickup_interval": "s"}
ALIVE_PM_TYPE = 0


def _alive(frames: pl.DataFrame) -> pl.DataFrame:
    return (frames.filter(pl.col("valid") & (pl.col("pm_type") == ALIVE_PM_TYPE))
            .sort("demo_id", "frame"))


def features(frames: pl.DataFrame, events: pl.DataFrame | None = None) -> dict[str, np.ndarray]:
    """The five value arrays of one side (bot or human)."""
    f = _alive(frames)
    same = ((pl.col("demo_id") == pl.col("demo_id").shift(1))
            & (pl.col("frame") - pl.col("frame").shift(1) == 1))
    dyaw = ((pl.col("yaw") - pl.col("yaw").shift(1) + 180.0) % 360.0 - 180.0).abs() / FRAME_S
    jump = same & (pl.col("velocity_z").shift(1) <= GROUND_VZ) & (pl.col("velocity_z") >= JUMP_VZ)
    f = f.with_columns(speed=(pl.col("velocity_x") ** 2 + pl.col("velocity_y") ** 2).sqrt(),
                       yaw_rate=pl.when(same).then(dyaw), jump=jump.fill_null(False),
                       window=(pl.col("frame") * FRAME_S / WINDOW_S).floor().cast(pl.Int64))
    windows = (f.group_by("demo_id", "window").agg(pl.col("jump").sum(), pl.len().alias("n"))
               .filter(pl.col("n") >= WINDOW_S / FRAME_S / 2))
    out = {"speed": f["speed"].to_numpy(), "yaw_rate": f["yaw_rate"].drop_nulls().to_numpy(),
           "pitch": f["pitch"].to_numpy(),
           "jump_rate": (windows["jump"] / (windows["n"] * FRAME_S)).to_numpy()}
    out["pickup_interval"] = np.zeros(0)
    if events is not None and len(events):
        p = events.filter(pl.col("kind") == "pickup").sort("demo_id", "frame")
        gaps = p.with_columns(gap=(pl.col("frame") - pl.col("frame").shift(1).over("demo_id"))
                              * FRAME_S)["gap"].drop_nulls()
        out["pickup_interval"] = gaps.to_numpy()
    return {k: np.asarray(v, float)[np.isfinite(np.asarray(v, float))] for k, v in out.items()}


def distances(map_name: str, bot: dict[str, np.ndarray], human: dict[str, np.ndarray]) -> list[dict]:
    """One row per metric (``schemas.arena.HUMANNESS``)."""
    # imported here: scipy.stats takes 1.2 s, and every pipeline command loads this module
    from scipy.stats import ks_2samp, wasserstein_distance

    rows = []
    for m in HUMANNESS_METRICS:
        b, h = bot.get(m, np.zeros(0)), human.get(m, np.zeros(0))
        both = len(b) > 0 and len(h) > 0
        rows.append({"map": map_name, "metric": m, "unit": UNITS[m],
                     "ks": float(ks_2samp(b, h).statistic) if both else None,
                     "w1": float(wasserstein_distance(b, h)) if both else None,
                     "n_bot": len(b), "n_human": len(h),
                     "bot_median": float(np.median(b)) if len(b) else None,
                     "human_median": float(np.median(h)) if len(h) else None})
    return rows
