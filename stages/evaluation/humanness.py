"""How human the agents move: their distributions next to the humans', in one place.

Two sides of one comparison. The ``evaluate`` stage's simulated paths, on the
fold's waypoint graph (:func:`samples`), runs from the human's own start (SP 0)
against the held-out humans' walks of the same tasks:

* ``path_length``: qu walked per task (solved or not, up to the time limit);
* ``revisit_rate``: per path, the share of waypoint entries into a waypoint
  already entered on that path (loops, dithering);
* ``turn_angle``: at every pass through a junction (a waypoint with three or
  more observed exits), the angle between the way in and the way out, 0-180
  degrees in the horizontal plane.

The ``arena``'s bots in a real server (:func:`features`), from ingest-style
``frames`` (living, valid frames only) and ``events`` of the bots' and the
humans' demos on a map (``schemas.arena.HUMANNESS_METRICS``):

* ``speed``: horizontal speed |(vx, vy)| per frame (qu/s);
* ``yaw_rate``: |yaw change| between consecutive frames of a demo, wrapped
  to [-180, 180), per second (deg/s);
* ``pitch``: view pitch per frame (deg);
* ``jump_rate``: jumps per second in windows of ``WINDOW_S`` of a demo (a jump:
  vertical speed from at most ``GROUND_VZ`` to at least ``JUMP_VZ``; a baseq2
  jump starts at 270 qu/s);
* ``pickup_interval``: seconds between consecutive pickups of a demo.

Each metric is a distribution; :func:`distances` gives the Kolmogorov-Smirnov
distance (0 = same distribution, 1 = disjoint) and the 1-Wasserstein distance
(in the metric's units: how far mass must move), with both medians and sample
sizes. One missing-value convention for both: a side without values gives NaN
distances and a NaN median, never a guess.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from schemas.arena import HUMANNESS_METRICS
from stages.demo.protocol import FRAME_TIME_S, PM_NORMAL
from stages.learn.angles import wrap180

METRICS = ("path_length", "revisit_rate", "turn_angle")
WINDOW_S = 10.0
GROUND_VZ, JUMP_VZ = 10.0, 200.0
UNITS = {"speed": "qu/s", "yaw_rate": "deg/s", "pitch": "deg", "jump_rate": "1/s",
         "pickup_interval": "s"}


def path_length(path, xyz: np.ndarray) -> float:
    p = np.asarray(path, np.int64)
    return float(np.linalg.norm(np.diff(xyz[p], axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def revisit_rate(path) -> float:
    p = np.asarray(path, np.int64)
    if len(p) < 2:
        return 0.0
    p = p[np.r_[True, p[1:] != p[:-1]]]
    return float(1.0 - len(np.unique(p)) / len(p))


def turn_angles(path, xyz: np.ndarray, junction: np.ndarray) -> list[float]:
    p = np.asarray(path, np.int64)
    p = p[np.r_[True, p[1:] != p[:-1]]] if len(p) else p
    out = []
    for a, j, b in zip(p[:-2], p[1:-1], p[2:]):
        if junction[j]:
            u, v = xyz[j, :2] - xyz[a, :2], xyz[b, :2] - xyz[j, :2]
            nu, nv = np.linalg.norm(u), np.linalg.norm(v)
            if nu > 0 and nv > 0:
                out.append(float(np.degrees(np.arccos(np.clip(u @ v / (nu * nv), -1.0, 1.0)))))
    return out


def samples(paths: list[list[int]], xyz: np.ndarray, junction: np.ndarray) -> dict[str, list[float]]:
    return {"path_length": [path_length(p, xyz) for p in paths],
            "revisit_rate": [revisit_rate(p) for p in paths],
            "turn_angle": [a for p in paths for a in turn_angles(p, xyz, junction)]}


def _alive(frames: pl.DataFrame) -> pl.DataFrame:
    return (frames.filter(pl.col("valid") & (pl.col("pm_type") == PM_NORMAL))
            .sort("demo_id", "frame"))


def features(frames: pl.DataFrame, events: pl.DataFrame | None = None) -> dict[str, np.ndarray]:
    """The five value arrays of one side of the arena (bot or human)."""
    f = _alive(frames)
    same = ((pl.col("demo_id") == pl.col("demo_id").shift(1))
            & (pl.col("frame") - pl.col("frame").shift(1) == 1))
    dyaw = wrap180(pl.col("yaw") - pl.col("yaw").shift(1)).abs() / FRAME_TIME_S
    jump = same & (pl.col("velocity_z").shift(1) <= GROUND_VZ) & (pl.col("velocity_z") >= JUMP_VZ)
    f = f.with_columns(speed=(pl.col("velocity_x") ** 2 + pl.col("velocity_y") ** 2).sqrt(),
                       yaw_rate=pl.when(same).then(dyaw), jump=jump.fill_null(False),
                       window=(pl.col("frame") * FRAME_TIME_S / WINDOW_S).floor().cast(pl.Int64))
    windows = (f.group_by("demo_id", "window").agg(pl.col("jump").sum(), pl.len().alias("n"))
               .filter(pl.col("n") >= WINDOW_S / FRAME_TIME_S / 2))
    out = {"speed": f["speed"].to_numpy(), "yaw_rate": f["yaw_rate"].drop_nulls().to_numpy(),
           "pitch": f["pitch"].to_numpy(),
           "jump_rate": (windows["jump"] / (windows["n"] * FRAME_TIME_S)).to_numpy()}
    out["pickup_interval"] = np.zeros(0)
    if events is not None and len(events):
        p = events.filter(pl.col("kind") == "pickup").sort("demo_id", "frame")
        gaps = p.with_columns(gap=(pl.col("frame") - pl.col("frame").shift(1).over("demo_id"))
                              * FRAME_TIME_S)["gap"].drop_nulls()
        out["pickup_interval"] = gaps.to_numpy()
    return {k: np.asarray(v, float)[np.isfinite(np.asarray(v, float))] for k, v in out.items()}


def distances(model, human) -> dict:
    """KS and W1 distances, medians and sizes of two samples (NaN where one is empty)."""
    from scipy.stats import ks_2samp, wasserstein_distance  # 1.2 s to load: only when used

    out = {"n_model": len(model), "n_human": len(human),
           "model_median": float(np.median(model)) if len(model) else float("nan"),
           "human_median": float(np.median(human)) if len(human) else float("nan")}
    if len(model) and len(human):
        out.update(ks=float(ks_2samp(model, human).statistic),
                   w1=float(wasserstein_distance(model, human)))
    else:
        out.update(ks=float("nan"), w1=float("nan"))
    return out


def arena_rows(map_name: str, bot: dict[str, np.ndarray], human: dict[str, np.ndarray]) -> list[dict]:
    """One ``schemas.arena.HUMANNESS`` row per metric: :func:`distances` of bot and human."""
    rows = []
    for m in HUMANNESS_METRICS:
        d = distances(bot.get(m, np.zeros(0)), human.get(m, np.zeros(0)))
        rows.append({"map": map_name, "metric": m, "unit": UNITS[m], "ks": d["ks"], "w1": d["w1"],
                     "n_bot": d["n_model"], "n_human": d["n_human"],
                     "bot_median": d["model_median"], "human_median": d["human_median"]})
    return rows
