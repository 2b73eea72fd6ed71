"""extract recording: action vectors over time, and the movement primitives.

* ``/plots/turn/<demo>/c<client>/{yaw,pitch}`` and
  ``/plots/move/<demo>/c<client>/{forward,side,up}``: the action vector of each
  frame on the ``frame``/``time`` timelines, for at most ``max_trajectories``
  (demo, client) pairs (the longest), ``max_steps`` frames each;
* ``/plots/primitive/<demo>/c<client>``: the primitive id of each frame (dots);
* ``/space/actions``: actions (at most ``max_points``, evenly thinned) in the
  (forward, side, up) velocity space, coloured by primitive, and
  ``/space/primitives``: the k-means centroids there, radius by ``count``;
  ``/space/now/<demo>/c<client>``: the current frame's action, moving with time;
* ``/docs/primitives``: the most used primitives with all five centroid values.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import recording as R

from . import path, xyz
from .cluster import win_radii

MAX_TRAJECTORIES = 4     # (demo, client) pairs plotted over time
MAX_STEPS = 20_000       # frames per plotted trajectory
MAX_POINTS = 50_000      # action vectors in the velocity-space cloud
MAX_DOC_ROWS = 30
TURN = ("yaw", "pitch")
MOVE = ("forward", "side", "up")
SPACE = MOVE             # axes of the 3D primitive space
COMPONENT_COLORS = {"yaw": (240, 190, 50), "pitch": (90, 170, 255), "forward": (90, 210, 110),
                    "side": (230, 90, 200), "up": (240, 120, 60)}


def longest(actions: pl.DataFrame, n: int) -> list[tuple[str, int]]:
    """The ``n`` (demo, client) pairs with most frames (ties by id), for the plots."""
    top = (actions.group_by(["demo_id", "client"]).len()
                  .sort(["len", "demo_id", "client"], descending=[True, False, False]).head(n))
    return list(top.select(["demo_id", "client"]).iter_rows())


def primitive_doc(prims: pl.DataFrame, max_rows: int = MAX_DOC_ROWS) -> str:
    top = prims.sort(["count", "primitive"], descending=[True, False]).head(max_rows)
    lines = ["| primitive | yaw ° | pitch ° | forward | side | up | count |",
             "|---:|---:|---:|---:|---:|---:|---:|"]
    for p, *v, c in top.select(["primitive", *TURN, *MOVE, "count"]).iter_rows():
        lines.append(f"| {p} | " + " | ".join(f"{x:.1f}" for x in v) + f" | {c} |")
    lines.append(f"\n{len(prims)} primitives; velocities in qu/s, angle changes per frame.")
    return "\n".join(lines)


def _log_trajectory(rec: R.Recording, df: pl.DataFrame, demo: str, client: int) -> None:
    f, t = df["frame"].to_numpy(), df["time_s"].to_numpy()
    for group, names in (("turn", TURN), ("move", MOVE)):
        for name in names:
            rec.scalars(path("plots", group, demo, f"c{client}", name),
                        df[name].cast(pl.Float64).to_numpy(), frames=f, times=t,
                        name=f"{demo} c{client} {name}", color=COMPONENT_COLORS[name])
    prim = df["primitive"].cast(pl.Float64).to_numpy()
    rec.scalars(path("plots", "primitive", demo, f"c{client}"), prim, frames=f, times=t,
                name=f"{demo} c{client} primitive", points=True, marker_size=1.5)
    pos = df.select(list(SPACE)).to_numpy().astype(np.float32)
    color = R.palette(df["primitive"].fill_null(-1).to_numpy())
    rec.points(path("space", "now", demo, f"c{client}"), pos, frames=f, times=t, colors=color,
               radii=np.float32(12.0))


def log(ctx, rec: R.Recording, params=None, *, max_trajectories: int = MAX_TRAJECTORIES,
        max_steps: int = MAX_STEPS, max_points: int = MAX_POINTS) -> None:
    """Log actions and primitives (bounds: defaults above)."""
    actions = pl.from_arrow(ctx.table("extract", "actions")).sort(["demo_id", "client", "frame"])
    prims = pl.from_arrow(ctx.table("extract", "primitives")).sort("primitive")
    shown = []
    for demo_id, client in longest(actions, max_trajectories):
        df = actions.filter((pl.col("demo_id") == demo_id) & (pl.col("client") == client))
        df = df.head(max_steps)
        _log_trajectory(rec, df, R.short_id(demo_id), client)
        shown.append((R.short_id(demo_id), client, float(df["time_s"].max() or 0.0)))
    cloud = actions.drop_nulls(list(SPACE))
    cloud = cloud[R.downsample(len(cloud), max_points)]
    rec.static_points("/space/actions", xyz(cloud.to_arrow(), SPACE),
                      colors=R.palette(cloud["primitive"].fill_null(-1).to_numpy(), 0.45, 0.7),
                      radii=2.0)
    if len(prims):
        rec.static_points("/space/primitives", xyz(prims.to_arrow(), SPACE),
                          colors=R.palette(prims["primitive"].to_numpy()),
                          radii=win_radii(prims["count"].to_numpy(), 8.0, 30.0),
                          labels=[str(p) for p in prims["primitive"].to_list()], show_labels=False)
        rec.document("/docs/primitives", primitive_doc(prims))
    rec.set_blueprint(blueprint(xyz(prims.to_arrow(), SPACE) if len(prims) else
                                xyz(cloud.to_arrow(), SPACE), shown[0] if shown else None))


def blueprint(centroids: np.ndarray, first: tuple[str, int, float] | None = None):
    """Velocity space with centroids over the action cloud, beside the action plots
    of the longest trajectory (``first`` = demo, client, duration; the other
    plotted trajectories are in the same entity tree, one click away)."""
    space = R.view_3d("/space", name="primitives in (forward, side, up) qu/s",
                      eye=R.eye_over(centroids, elevation=0.8))
    sub, span, title = ("", None, "") if first is None else (
        f"/{first[0]}/c{first[1]}", (0.0, max(first[2], 1.0)), f" {first[0]} c{first[1]}")
    plots = R.column(
        R.view_series(f"/plots/turn{sub}", name=f"yaw / pitch change (deg){title}", span_s=span),
        R.view_series(f"/plots/move{sub}", name=f"forward / side / up (qu/s){title}", span_s=span),
        R.view_series(f"/plots/primitive{sub}", name=f"primitive id{title}", span_s=span))
    return R.layout(R.row(R.column(space, R.view_doc("/docs/primitives", name="primitives"),
                                   shares=[3, 1]), plots, shares=[1, 1]))
