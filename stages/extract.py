"""The ``extract`` stage: per-frame states and actions, and k-means movement primitives.

Input is ingest's ``frames`` (valid frames only), ``events`` (pickups) and
``demos`` (map name). Every (demo, client) trajectory is cut into *segments*:
a new segment starts at the first frame, at a respawn (health rising from <= 0,
or pm_type becoming normal), at a death (pm_type leaving normal: a segment is
all alive or all not, so keeping living frames never joins two), at a teleport (``PMF_TIME_TELEPORT`` rising,
or a jump longer than ``teleport_factor`` x the speed allows in the elapsed time
plus ``teleport_slack_qu``), and after a gap of more than ``max_gap_frames``
serverframes. Nothing is differenced across segments; ``segment`` ids are
unique over the table so graph builders never link across a break.

Tables
------
``states``: position, health, armor, the held weapon, the inventory (holdable
items picked up since the last respawn, plus the weapon in the hand, see
:mod:`stages.learn.inventory`), and ``has_weapon`` (holds ``weapon_of_interest``):
the situation variables of Thurau et al. 2004 and the 5-d state (x, y, z,
has_weapon, armor) of Thurau et al. 2005.

``actions``: the 2005 paper's action vector per frame: yaw and pitch change to
the next frame (wrapped to [-180, 180)), and the velocity in the player's view
frame (``forward`` along the horizontal view direction, ``side`` to the right,
``up``) from origin differences to the next frame, the same source for every
demo format (the demo's own velocity, where it has one, is kept as ``demo_*``).
Angle *changes* are used because a movement primitive should mean the
same motion wherever the player looks: an absolute yaw of 90 vs 270 degrees is
the same turn-free run, and k-means over absolute angles would split identical
motions by compass direction (and treat 359 and 0 degrees as far apart).
``angles="absolute"`` keeps the absolute view angles instead (wrapped the same
way). The last frame of a segment has no next frame: its angle change is 0 and
``terminal`` is true.

``primitives``: k-means (``n_primitives`` = 175, the 2005 paper's choice in its
150-200 range) over the z-scored action vectors of alive, non-terminal frames;
MiniBatchKMeans above ``minibatch_above`` rows, on a seeded sample of at most
``max_fit_rows`` of them (as the cluster stage's fits; 0 = all). Centroids are
stored in original units; every action row gets the id of its nearest primitive.

Cost: O(N log N) in frames for the sorts by trajectory, the rest linear
(per-frame column expressions, MiniBatchKMeans passes, the nearest-primitive
search over k = 175 centroids in chunks).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline.stage import Stage
from schemas.extract import ACTIONS, PRIMITIVES, STATES, TABLES

from .demo.protocol import PM_NORMAL, PMF_TIME_TELEPORT
from .learn.angles import wrap180
from .learn.inventory import canonical_item, canonical_name, is_holdable, weapon_item
from .learn.primitives import fit_primitives

KEY = ["demo_id", "client"]
ACTION_COLUMNS = ["yaw", "pitch", "forward", "side", "up"]


@dataclass(frozen=True)
class Params:
    weapon_of_interest: str = "Railgun"
    angles: Literal["delta", "absolute"] = "delta"
    n_primitives: int = 175
    minibatch_above: int = 50_000
    max_fit_rows: int = 200_000
    max_gap_frames: int = 1
    teleport_factor: float = 2.0
    teleport_slack_qu: float = 64.0
    seed: int = 0


def _prev(col: str) -> pl.Expr:
    return pl.col(col).shift(1).over(KEY)


def segments(frames: pl.DataFrame, p: Params) -> pl.DataFrame:
    """Sort valid frames, flag trajectory breaks, number segments and lives."""
    step = ((pl.col("origin_x") - _prev("origin_x")) ** 2 + (pl.col("origin_y") - _prev("origin_y")) ** 2
            + (pl.col("origin_z") - _prev("origin_z")) ** 2).sqrt().fill_nan(None)
    dt = pl.col("time_s") - _prev("time_s")
    speed = (pl.col("velocity_x") ** 2 + pl.col("velocity_y") ** 2
             + pl.col("velocity_z") ** 2).sqrt().fill_nan(None)
    # neighbouring steps' speeds too: .mvd2 frames carry no velocity, and a teleport's
    # jump is flanked by ordinary steps
    step_speed = pl.when(dt > 0).then(step / dt)
    around = pl.max_horizontal(speed, speed.shift(1).over(KEY), step_speed.shift(1).over(KEY),
                               step_speed.shift(-1).over(KEY))
    allowed = around.fill_null(0.0) * dt * p.teleport_factor + p.teleport_slack_qu
    tele_flag = (pl.col("pm_flags").fill_null(0) & PMF_TIME_TELEPORT) != 0
    alive = pl.col("pm_type").fill_null(PM_NORMAL) == PM_NORMAL
    was_alive = alive.shift(1).over(KEY)
    respawn = (((_prev("health") <= 0) & (pl.col("health") > 0)) | (~was_alive & alive))
    reason = (pl.when(_prev("frame").is_null()).then(pl.lit("start"))
              .when(pl.col("frame") - _prev("frame") > p.max_gap_frames).then(pl.lit("gap"))
              .when(respawn).then(pl.lit("respawn"))
              .when(was_alive & ~alive).then(pl.lit("death"))
              # a step to or from a non-finite position (null here) is cut like a teleport,
              # spelled out because polars' NaN comparisons differ between releases
              .when((tele_flag & ~tele_flag.shift(1).over(KEY).fill_null(False)) | (step > allowed)
                    | step.is_null())
              .then(pl.lit("teleport"))
              .otherwise(None))
    df = frames.sort([*KEY, "frame"]).with_columns(reason.alias("break_reason"))
    new_life = pl.col("break_reason").is_in(["start", "respawn"]).fill_null(False)
    return df.with_columns(
        (pl.col("break_reason").is_not_null().cast(pl.Int64).cum_sum() - 1).alias("segment"),
        new_life.cast(pl.Int32).cum_sum().over(KEY).alias("_life"),
        pl.col("break_reason").is_not_null().shift(-1).over(KEY).fill_null(True).alias("terminal"),
    )


def inventory(df: pl.DataFrame, pickups: pl.DataFrame, p: Params) -> pl.DataFrame:
    """Add ``weapon``, ``inventory`` and ``has_weapon`` (items held since the last respawn)."""
    df = df.with_columns(weapon_item(pl.col("weapon")).alias("weapon"))
    starts = df.group_by([*KEY, "_life"]).agg(pl.col("frame").min().alias("_start"))
    got = (pickups.with_columns(canonical_item(pl.col("item")).alias("item"))
           .filter(is_holdable(pl.col("item"))).select([*KEY, "frame", "item"])
           .join(starts, on=KEY).filter(pl.col("_start") <= pl.col("frame"))
           .group_by([*KEY, "frame", "item"]).agg(pl.col("_life").max()))  # life the pickup fell in
    held = df.filter(pl.col("weapon").is_not_null()).select([*KEY, "frame", "_life", pl.col("weapon").alias("item")])
    acq = (pl.concat([got.select(held.columns), held]).group_by([*KEY, "_life", "item"])
           .agg(pl.col("frame").min()))
    woi_name = canonical_name(p.weapon_of_interest)
    items = sorted(set(acq["item"].to_list()) | {woi_name})
    wide = acq.pivot(on="item", index=[*KEY, "_life"], values="frame") if acq.height else None
    cols = {it: f"_acq{i}" for i, it in enumerate(items)}
    if wide is not None:
        df = df.join(wide.rename({it: cols[it] for it in wide.columns if it in cols}),
                     on=[*KEY, "_life"], how="left")
    df = df.with_columns([pl.lit(None, pl.Int32).alias(c) for it, c in cols.items() if c not in df.columns])
    has = [(pl.col(cols[it]) <= pl.col("frame")).fill_null(False) for it in items]
    inv = pl.concat_list([pl.when(h).then(pl.lit(it)) for it, h in zip(items, has)]).list.drop_nulls()
    woi = has[items.index(woi_name)]
    return df.with_columns(inv.alias("inventory"), woi.alias("has_weapon")).drop(list(cols.values()))


def _motion(axis: str) -> pl.Expr:
    """Velocity from origin differences, the same for every demo format.

    Forward difference (the motion the player makes from this frame on, like the
    angle change), backward difference on a segment's last frame, 0 for a
    one-frame segment. ``.dm2`` demos carry the server's velocity too, ``.mvd2``
    do not: using it for some demos only would split one motion into two
    vocabularies, so it is kept beside the action (``demo_*``), not in it.
    """
    pos, t = pl.col(f"origin_{axis}").cast(pl.Float64), pl.col("time_s")
    back_dt, fwd_dt = t - t.shift(1).over("segment"), t.shift(-1).over("segment") - t
    back = pl.when(back_dt > 0).then((pos - pos.shift(1).over("segment")) / back_dt)
    fwd = pl.when(fwd_dt > 0).then((pos.shift(-1).over("segment") - pos) / fwd_dt)
    return fwd.fill_null(back).fill_null(0.0)


def _view_frame(vx: pl.Expr, vy: pl.Expr, yaw_r: pl.Expr) -> tuple[pl.Expr, pl.Expr]:
    """(forward, side) of a horizontal velocity in the player's view frame."""
    return vx * yaw_r.cos() + vy * yaw_r.sin(), vx * yaw_r.sin() - vy * yaw_r.cos()


def action_vectors(df: pl.DataFrame, p: Params) -> pl.DataFrame:
    """Add the five action columns (angle change or absolute angles; view-frame velocity)
    and the demo's own velocity in the view frame (``demo_*``, null where it has none)."""
    yaw_r = pl.col("yaw").cast(pl.Float64).radians()
    if p.angles == "delta":
        turn = [wrap180(pl.col(a).shift(-1).over(KEY) - pl.col(a)).fill_null(0.0) for a in ("yaw", "pitch")]
        turn = [pl.when(pl.col("terminal")).then(0.0).otherwise(t) for t in turn]
    else:
        turn = [wrap180(pl.col(a).cast(pl.Float64)) for a in ("yaw", "pitch")]
    forward, side = _view_frame(_motion("x"), _motion("y"), yaw_r)
    demo_v = [pl.col(f"velocity_{a}").cast(pl.Float64) for a in "xyz"]
    demo_forward, demo_side = _view_frame(demo_v[0], demo_v[1], yaw_r)
    cols = [turn[0].alias("a_yaw"), turn[1].alias("a_pitch"), forward.alias("forward"),
            side.alias("side"), _motion("z").alias("up"), demo_forward.alias("demo_forward"),
            demo_side.alias("demo_side"), demo_v[2].alias("demo_up")]
    # stored as float32: fit on exactly the stored values so centroids stay inside their bounds
    return df.with_columns([c.cast(pl.Float32) for c in cols])


def run(ctx, params: Params) -> dict[str, pa.Table]:
    frames = pl.from_arrow(ctx.table("ingest", "frames")).filter(pl.col("valid").fill_null(False))
    frames = frames.drop("stats", strict=False)
    demos = pl.from_arrow(ctx.table("ingest", "demos", columns=["demo_id", "map"]))
    events = pl.from_arrow(ctx.table("ingest", "events", columns=["demo_id", "frame", "kind", "client", "item"]))
    df = segments(frames.join(demos.unique("demo_id"), on="demo_id", how="left"), params)
    df = inventory(df, events.filter(pl.col("kind") == "pickup"), params)
    df = action_vectors(df, params)
    x = df.select(["a_yaw", "a_pitch", "forward", "side", "up"]).to_numpy().astype(np.float64)
    alive = (df["pm_type"].fill_null(PM_NORMAL) == PM_NORMAL).to_numpy()
    fit_mask = alive & ~df["terminal"].to_numpy() if params.angles == "delta" else alive
    prims, labels = fit_primitives(x, fit_mask, k=params.n_primitives,
                                   minibatch_above=params.minibatch_above, seed=params.seed,
                                   max_fit_rows=params.max_fit_rows,
                                   warn=lambda msg: ctx.warn(f"extract: {msg}"))
    ctx.record("primitives", {"train_rows": int(fit_mask.sum()),
                              "fit_rows": int(min(fit_mask.sum(), params.max_fit_rows or fit_mask.sum()))})
    centers = prims.centers
    df = df.with_columns(
        pl.Series("primitive", labels, pl.Int32).replace(-1, None),
        pl.col("origin_x").alias("x"), pl.col("origin_y").alias("y"), pl.col("origin_z").alias("z"),
        (pl.col("pm_type").fill_null(PM_NORMAL) == PM_NORMAL).alias("alive"),
        pl.col("a_yaw").alias("yaw_action"), pl.col("a_pitch").alias("pitch_action"),
    )
    states = df.select(STATES.names).to_arrow()
    actions = (df.drop("yaw", "pitch").rename({"yaw_action": "yaw", "pitch_action": "pitch"})
               .select(ACTIONS.names).to_arrow())
    counts = np.bincount(labels[labels >= 0], minlength=len(centers))
    prims = pa.table({"primitive": np.arange(len(centers), dtype=np.int32),
                      **{c: centers[:, i].astype(np.float32) for i, c in enumerate(ACTION_COLUMNS)},
                      "count": counts.astype(np.int64)}, schema=PRIMITIVES)
    return {"states": states, "actions": actions, "primitives": prims}


# 4: k-means on one OpenMP thread (the centroids' last bits followed the thread count);
# 3: velocity from origin differences for every demo
STAGE = Stage(name="extract", version="4",
              params=Params, outputs=TABLES, upstream=("ingest",), run=run,
              doc="states, actions and k-means movement primitives per valid frame")
