"""cluster recording: where Neural Gas put its prototypes, per map.

* ``/world/<map>/data``: the frames' positions (at most ``max_points`` per map,
  evenly thinned), each coloured like the waypoint it is assigned to, so the
  Voronoi cells of the waypoint map show as coloured patches;
* ``/world/<map>/waypoints``: the waypoint prototypes, radius growing with the
  square root of ``wins`` and coloured by the rank of ``wins`` (teal = rarely,
  yellow = often);
* ``/world/<map>/states``: the 5-d state prototypes at their (x, y, z), coloured
  by ``has_weapon`` (blue = without, orange = with), radius by armor;
* ``/bars/situations/<map>``: wins per situation prototype (most won first), and
  ``/docs/situations/<map>``: the situation prototypes as a table;
* ``/plots/quantization/<map>/<kind>``: quantization error per Neural Gas epoch,
  from an optional ``history`` table or ``history.json`` artifact of the stage
  (rows ``map, kind, epoch, quantization_error``); absent -> not logged.
* ``/world/<map>/level``: the map's geometry from the ``world`` stage, when its
  BSP was given (:func:`stages.views.worldmesh.world_mesh`; nothing otherwise).
"""

from __future__ import annotations

import json

import numpy as np
import polars as pl

from pipeline import recording as R

from . import path, tables, xyz
from .worldmesh import world_mesh

MAX_POINTS = 50_000       # data positions per map
MAX_MAPS = 8              # maps per recording (most frames first)
MAX_SITUATION_ROWS = 40   # situation prototypes listed in the document
WAYPOINT_RADIUS = (-3.0, -9.0)  # screen points, for the least and most winning waypoint
STATE_COLORS = ((90, 170, 255), (255, 140, 30))  # without / with the weapon of interest


def win_radii(wins: np.ndarray, lo: float = WAYPOINT_RADIUS[0], hi: float = WAYPOINT_RADIUS[1]
              ) -> np.ndarray:
    """Radius per prototype: area-like growth with wins (sqrt), in [lo, hi].

    Negative ``lo``/``hi`` give screen-point radii (see ``recording.ui_radius``).
    """
    w = np.sqrt(np.nan_to_num(np.asarray(wins, np.float64), nan=0.0).clip(0))
    top = w.max() if w.size else 0.0
    return (lo + (hi - lo) * (w / top if top > 0 else w)).astype(np.float32)


def win_colors(wins: np.ndarray) -> np.ndarray:
    """Colour by the rank of ``wins`` (teal = rarely won, yellow = often): ranks, not
    raw counts, so one hot spot does not leave every other prototype dark."""
    w = np.asarray(wins, np.float64)
    rank = np.argsort(np.argsort(w, kind="stable"), kind="stable") if w.size else w
    return R.colormap(rank, low=0.45)


def state_colors(has_weapon: np.ndarray) -> np.ndarray:
    """Blue (without) to orange (with the weapon of interest), linear in the value."""
    t = np.clip(np.nan_to_num(np.asarray(has_weapon, np.float64)), 0, 1)[:, None]
    a, b = (np.array(c, np.float64) for c in STATE_COLORS)
    return (a * (1 - t) + b * t).round().astype(np.uint8)


def history(ctx) -> pl.DataFrame | None:
    """Quantization error per epoch, if the cluster stage kept it."""
    t = tables(ctx, "cluster", ["history"]).get("history")
    if t is not None:
        return pl.from_arrow(t)
    try:
        f = ctx.files("cluster") / "history.json"
    except (KeyError, TypeError):
        return None
    if not f.is_file():
        return None
    return pl.DataFrame(json.loads(f.read_text()))


def situation_doc(sit: pl.DataFrame, max_rows: int = MAX_SITUATION_ROWS) -> str:
    """A markdown table of the most-winning situation prototypes."""
    top = sit.sort("wins", descending=True, nulls_last=True).head(max_rows)
    lines = ["| situation | health | armor | inventory | wins |", "|---:|---:|---:|---|---:|"]
    for s, h, a, inv, w in top.select(["situation", "health", "armor", "inventory", "wins"]).iter_rows():
        items = ", ".join(inv or []) or "-"
        lines.append(f"| {s} | {h:.0f} | {a:.0f} | {items} | {w} |")
    if len(sit) > max_rows:
        lines.append(f"\n{len(sit) - max_rows} more not listed.")
    return "\n".join(lines)


def _log_map(rec: R.Recording, m: str, asg: pl.DataFrame, wp: pl.DataFrame, st: pl.DataFrame,
             sit: pl.DataFrame, max_points: int) -> np.ndarray:
    data = asg.filter(pl.col("map") == m).drop_nulls(["x", "y", "z"])
    data = data[R.downsample(len(data), max_points)]
    if len(data):
        ids = data["waypoint"].fill_null(-1).to_numpy()
        rec.static_points(path("world", m, "data"), xyz(data.to_arrow()),
                          colors=R.palette(ids, saturation=0.35, value=0.5), radii=R.ui_radius(1.0))
    w = wp.filter(pl.col("map") == m).sort("waypoint")
    wins = w["wins"].fill_null(0).to_numpy()
    rec.static_points(path("world", m, "waypoints"), xyz(w.to_arrow()), colors=win_colors(wins),
                      radii=win_radii(wins), labels=[str(i) for i in w["waypoint"].to_list()],
                      show_labels=False)
    s = st.filter(pl.col("map") == m).sort("state")
    if len(s):
        rec.static_points(path("world", m, "states"), xyz(s.to_arrow()),
                          colors=state_colors(s["has_weapon"].fill_null(0).to_numpy()),
                          radii=win_radii(s["armor"].fill_null(0).to_numpy(), -2.0, -5.0),
                          labels=[str(i) for i in s["state"].to_list()], show_labels=False)
    si = sit.filter(pl.col("map") == m)
    if len(si):
        order = si.sort("wins", descending=True, nulls_last=True)
        rec.bars(path("bars", "situations", m), order["wins"].fill_null(0).to_numpy())
        rec.document(path("docs", "situations", m), situation_doc(si))
    pts = xyz(w.to_arrow())
    return pts if len(pts) else xyz(data.to_arrow()) if len(data) else np.zeros((0, 3), np.float32)


def log(ctx, rec: R.Recording, params=None, *, max_points: int = MAX_POINTS,
        max_maps: int = MAX_MAPS) -> None:
    """Log prototypes and (thinned) data of at most ``max_maps`` maps (defaults above)."""
    asg = pl.from_arrow(ctx.table("cluster", "assignments",
                                  columns=["map", "x", "y", "z", "waypoint"]))
    wp = pl.from_arrow(ctx.table("cluster", "waypoints"))
    st = pl.from_arrow(ctx.table("cluster", "states"))
    sit = pl.from_arrow(ctx.table("cluster", "situations"))
    counts = asg.group_by("map").len().sort(["len", "map"], descending=[True, False])
    maps = [m for m in counts["map"].to_list() if m is not None]
    maps += sorted(set(wp["map"].to_list()) - set(maps))
    maps = maps[:max_maps]
    extents = {m: _log_map(rec, m, asg, wp, st, sit, max_points) for m in maps}
    for m in maps:
        world_mesh(ctx, rec, m)
    h = history(ctx)
    kinds: dict[str, list[str]] = {}
    if h is not None and len(h):
        h = h.filter(pl.col("map").is_in(maps)).sort("epoch")
        for (m, kind), g in h.group_by(["map", "kind"], maintain_order=True):
            rec.scalars(path("plots", "quantization", m, kind), g["quantization_error"].to_numpy(),
                        frames=g["epoch"].to_numpy(), name=f"{m} {kind}")
            kinds.setdefault(m, []).append(kind)
    rec.set_blueprint(blueprint(extents, kinds))


def blueprint(map_extents: dict[str, np.ndarray], kinds: dict[str, list[str]] | None = None):
    """Per map a tab: waypoints over the coloured data cells (large); beside them
    the state prototypes, situation wins, and the quantization error per epoch
    of each Neural Gas fit of the map (``kinds``: map -> fitted kinds)."""
    kinds = kinds or {}
    per_map = []
    for m, pts in map_extents.items():
        eye = R.eye_over(pts)
        world = R.view_3d(path("world", m), name=f"{m}: waypoints over data",
                          contents=[path("world", m, "data"), path("world", m, "waypoints"),
                                    path("world", m, "level")], eye=eye)
        states = R.view_3d(path("world", m), name=f"{m}: state prototypes",
                           contents=[path("world", m, "states"), path("world", m, "data"),
                                     path("world", m, "level")], eye=eye)
        panels = [R.view_bars(path("bars", "situations", m), name="situation wins (most first)",
                              legend=False),
                  R.view_doc(path("docs", "situations", m), name="situations")]
        panels += [R.view_series(path("plots", "quantization", m, k), name=f"QE/epoch: {k}")
                   for k in kinds.get(m, [])]
        side = R.column(states, R.tabs(*panels), shares=[1, 1])
        per_map.append(R.row(world, side, shares=[3, 2], name=m))
    root = (per_map[0] if len(per_map) == 1 else R.tabs(*per_map)) if per_map else R.view_3d("/world")
    return R.layout(root, timeline=None)
