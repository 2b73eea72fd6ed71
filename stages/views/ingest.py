"""ingest recording: where every player ran, their vitals over time, what they saw.

Per demo (at most ``max_demos``) and player:

* ``/world/<map>/<demo>/c<client>/path``: the whole trajectory as static line
  strips, broken at invalid frames, serverframe gaps and jumps (respawn,
  teleport), so the map's walked corridors are visible before pressing play;
* ``/world/<map>/<demo>/c<client>/player``: one point per valid frame on the
  ``frame``/``time`` timelines (the player "now");
* ``/world/<map>/<demo>/entities/{players,items,other}``: the other entities of
  each frame (brush models skipped), one batch of points per frame;
* ``/plots/{speed,health,armor,ammo}/<demo>/c<client>``: time series;
* ``/log/<demo>``: item pickups and obituaries as text log entries;
* ``/world/<map>/level``: the map's geometry from the ``world`` stage, when its
  BSP was given (:func:`stages.views.worldmesh.world_mesh`; nothing otherwise).
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline import recording as R
from stages.demo.entities import held_count, rows_at

from . import path
from .worldmesh import world_mesh

MAX_DEMOS = 12                # demos per recording (first by path)
MAX_POINTS = 200_000          # trajectory points per recording (evenly thinned beyond)
MAX_ENTITY_POINTS = 300_000   # other-entity points per recording (whole frames dropped beyond)
JUMP_QU = 192.0               # a step longer than this in one frame breaks the drawn path
PLAYER_MODEL = 255            # modelindex of a client's player model in protocol 34
STATS = ("health", "armor", "ammo")
FRAME_COLUMNS = ("demo_id", "client", "frame", "time_s", "valid", "origin_x", "origin_y", "origin_z",
                 "velocity_x", "velocity_y", "velocity_z", *STATS)
ENTITY_COLORS = {"players": (230, 60, 60), "items": (250, 200, 40), "other": (150, 150, 150)}


def select_demos(demos: pa.Table, max_demos: int = MAX_DEMOS) -> pl.DataFrame:
    """The demos that go into the recording: decoded ones, first ``max_demos`` by path."""
    df = pl.from_arrow(demos.select(["demo_id", "path", "map", "frames"]))
    return (df.filter(pl.col("frames").fill_null(0) > 0).sort(["path", "demo_id"])
              .unique("demo_id", keep="first", maintain_order=True).head(max_demos)
              .with_columns(pl.col("map").fill_null("unknown")))


def path_breaks(frames: np.ndarray, pos: np.ndarray, jump_qu: float = JUMP_QU) -> np.ndarray:
    """Indices where a drawn trajectory restarts: a serverframe gap or a jump."""
    if len(frames) < 2:
        return np.zeros(0, np.int64)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    return np.flatnonzero((np.diff(frames) != 1) | ~(step <= jump_qu)) + 1


def _strips(frames: np.ndarray, pos: np.ndarray) -> list[np.ndarray]:
    return [s for s in np.split(pos, path_breaks(frames, pos)) if len(s) > 1]


def entity_class(model: pl.Expr, modelindex: pl.Expr) -> pl.Expr:
    """players | items | other | None (brush models and empty slots are skipped)."""
    return (pl.when(modelindex == PLAYER_MODEL).then(pl.lit("players"))
              .when(model.str.starts_with("players/")).then(pl.lit("players"))
              .when(model.str.starts_with("*") | model.is_null() | (modelindex <= 0))
              .then(pl.lit(None, pl.String))
              .when(model.str.contains("items/") | model.str.contains("/g_"))
              .then(pl.lit("items"))
              .otherwise(pl.lit("other")))


def _log_player(rec: R.Recording, base: str, demo: str, client: int, df: pl.DataFrame,
                color: np.ndarray, stride: int) -> np.ndarray:
    pos = df.select(["origin_x", "origin_y", "origin_z"]).to_numpy().astype(np.float32)
    frames = df["frame"].to_numpy()
    rec.static_strips(f"{base}/path", _strips(frames, pos), colors=[color], radii=R.ui_radius(1.0))
    keep = np.arange(0, len(df), stride)
    f, t = frames[keep], df["time_s"].to_numpy()[keep]
    rec.point_style(f"{base}/player", color=color, radius=R.ui_radius(6))
    rec.points(f"{base}/player", pos[keep], frames=f, times=t)
    vel = df.select(["velocity_x", "velocity_y", "velocity_z"]).to_numpy()[keep]
    rec.scalars(path("plots", "speed", demo, f"c{client}"), np.linalg.norm(vel, axis=1),
                frames=f, times=t, name=f"{demo} c{client} speed", color=color)
    for stat in STATS:
        rec.scalars(path("plots", stat, demo, f"c{client}"), df[stat].cast(pl.Float64).to_numpy()[keep],
                    frames=f, times=t, name=f"{demo} c{client} {stat}", color=color)
    return pos


def _log_entities(rec: R.Recording, base: str, changes: pl.DataFrame, frames: np.ndarray,
                  times: pl.DataFrame, max_points: int) -> None:
    """``changes``: the demo's ``entities`` rows with their class (``cls``, see
    ``entity_classes``), ``frames`` all its frames; an entity without a class (a brush
    model) counts as gone. In numpy on the demo's columns: the points ``entities_at`` gives
    at ``count_entities``' stride, for half the cost of those polars calls per demo."""
    if not changes.height or max_points <= 0:
        return
    frame, number = changes["frame"].to_numpy(), changes["number"].to_numpy()
    cls = changes["cls"].to_numpy()
    removed = changes["removed"].to_numpy() | (cls < 0)
    total = held_count(frame, number, removed, frames)
    if not total:
        return
    frame_list = times["frame"].to_numpy()
    stride = max(1, int(np.ceil(total / max_points)))
    keep_frames = frame_list[::stride]
    if not len(keep_frames):  # (no valid frame: nothing drawn, no style either)
        return
    rows, at = rows_at(frame, number, removed, keep_frames)
    t = times["time_s"].to_numpy()[::stride]
    xyz = changes.select(["origin_x", "origin_y", "origin_z"]).to_numpy()
    for k, (name, color) in enumerate(ENTITY_COLORS.items()):
        mine = cls[rows] == k
        # every kept frame gets a batch, empty ones too: an entity gone stays gone
        lengths = np.bincount(np.searchsorted(keep_frames, at[mine]), minlength=len(keep_frames))
        pos = xyz[rows[mine]]
        rec.point_style(f"{base}/entities/{name}", color=np.array(color, np.uint8),
                        radius=R.ui_radius(5 if name == "players" else 3))
        rec.points(f"{base}/entities/{name}", pos, frames=keep_frames, times=t, lengths=lengths)


def entity_classes(ents: pl.DataFrame) -> pl.DataFrame:
    """``ents`` with ``cls``: the position of ``entity_class`` in ``ENTITY_COLORS``, -1 for
    none."""
    code = (entity_class(pl.col("model"), pl.col("modelindex"))
            .replace_strict(list(ENTITY_COLORS), list(range(len(ENTITY_COLORS))), default=-1,
                            return_dtype=pl.Int8).fill_null(-1))
    return ents.with_columns(cls=code)


def event_texts(events: pl.DataFrame) -> pl.DataFrame:
    """Pickups and obituaries as (frame, text, level) rows for the text log."""
    ev = events.filter(pl.col("kind").is_in(["pickup", "obituary"]))
    pickup = pl.format("c{} picked up {}", pl.col("client").fill_null(-1),
                       pl.col("item").fill_null("?"))
    obit = pl.format("c{} killed c{} ({})", pl.col("attacker").fill_null(-1),
                     pl.col("target").fill_null(-1), pl.col("means").fill_null("?"))
    return ev.select(
        pl.col("frame").fill_null(0),
        pl.when(pl.col("kind") == "pickup").then(pickup)
          .otherwise(pl.coalesce(pl.col("text"), obit)).alias("text"),
        pl.when(pl.col("kind") == "pickup").then(pl.lit("INFO")).otherwise(pl.lit("WARN"))
          .alias("level"),
    ).sort("frame", maintain_order=True)


def _log_events(rec: R.Recording, demo: str, events: pl.DataFrame, times: pl.DataFrame) -> None:
    ev = event_texts(events)
    if ev.is_empty():
        return
    ft, tt = times["frame"].to_numpy(), times["time_s"].to_numpy()
    f = ev["frame"].to_numpy()
    t = tt[np.clip(np.searchsorted(ft, f), 0, len(ft) - 1)] if len(ft) else np.zeros(len(f))
    rec.text_log(path("log", demo), ev["text"].to_list(), frames=f, times=t,
                 levels=ev["level"].to_list())


def log(ctx, rec: R.Recording, params=None, *, max_demos: int = MAX_DEMOS,
        max_points: int = MAX_POINTS, max_entity_points: int = MAX_ENTITY_POINTS) -> None:
    """Log the ingest tables: at most ``max_demos`` demos, ``max_points`` trajectory
    points and ``max_entity_points`` other-entity points (defaults above)."""
    demos = select_demos(ctx.table("ingest", "demos"), max_demos)
    ids = demos["demo_id"].to_list()
    # only the parts holding the shown demos are read (a demo's id is its file's sha256),
    # and of their rows only the shown demos'
    shown = pl.col("demo_id").is_in(ids)
    # (one read of the frames, of the columns drawn: ``stats``, a list of 32, costs more
    # to decode than all the others)
    every = ctx.scan("ingest", "frames", ids).filter(shown).select(FRAME_COLUMNS).collect()
    frames = every.filter(pl.col("valid").fill_null(False)).sort(["demo_id", "client", "frame"])
    stride = max(1, int(np.ceil(len(frames) / max(max_points, 1))))
    # (the table keeps changes: the entities of the frames drawn are rebuilt from them)
    ents = entity_classes(ctx.scan("ingest", "entities", ids).filter(shown).select(
        "demo_id", "frame", "number", "modelindex", "model", "origin_x", "origin_y", "origin_z",
        "removed").collect())
    all_frames = every.select("demo_id", "frame")
    events = ctx.scan("ingest", "events", ids).filter(shown).collect()
    maps: dict[str, list[np.ndarray]] = {}
    ent_budget = max_entity_points // max(len(ids), 1)
    # (one pass each, not one a demo)
    by_demo = [_by(t, "demo_id") for t in (frames, ents, events, all_frames)]
    for i, (demo_id, map_name) in enumerate(demos.select(["demo_id", "map"]).iter_rows()):
        demo = R.short_id(demo_id)
        mine, demo_ents, demo_events, demo_frames = (
            part.get(demo_id, t.clear()) for part, t in zip(by_demo, (frames, ents, events, all_frames)))
        times = mine.group_by("frame").agg(pl.col("time_s").min()).sort("frame")
        by_client = _by(mine, "client")
        colors = R.palette(np.arange(len(by_client)) + 7 * i)
        for c, client in enumerate(sorted(by_client)):
            base = path("world", map_name, demo, f"c{client}")
            maps.setdefault(map_name, []).append(
                _log_player(rec, base, demo, client, by_client[client], colors[c], stride))
        _log_entities(rec, path("world", map_name, demo), demo_ents, demo_frames["frame"].to_numpy(),
                      times, ent_budget)
        _log_events(rec, demo, demo_events, times)
    for m in maps:
        world_mesh(ctx, rec, m)
    # the map with most recorded trajectories gets the first tab
    order = sorted(maps, key=lambda m: (-len(maps[m]), m))
    t_end = frames["time_s"].max() if len(frames) else None
    rec.set_blueprint(blueprint({m: np.concatenate(maps[m]) for m in order},
                                span_s=(0.0, float(t_end)) if t_end else None))


def _by(df: pl.DataFrame, key: str) -> dict:
    """The rows of ``df`` by their value of ``key`` (in order of appearance)."""
    return {k[0]: part for k, part in df.partition_by(key, as_dict=True, maintain_order=True).items()}


def blueprint(map_positions: dict[str, np.ndarray], span_s: tuple[float, float] | None = None):
    """3D view per map (tabs, in the given order) beside speed, vitals and the event log.

    ``map_positions`` (map -> trajectory points) places each 3D camera above
    the walked area, so the paths fill the view when it opens; ``span_s``
    (seconds) is the plots' x range, the longest demo by default.
    """
    worlds = [R.view_3d(path("world", m), name=m, eye=R.eye_over(p))
              for m, p in map_positions.items()] or [R.view_3d("/world", name="world")]
    world = worlds[0] if len(worlds) == 1 else R.tabs(*worlds)
    side = R.column(
        R.view_series("/plots/speed", name="speed (qu/s)", span_s=span_s),
        R.view_series("/plots", name="health / armor",
                      contents=["/plots/health/**", "/plots/armor/**"], span_s=span_s),
        R.view_series("/plots/ammo", name="ammo", span_s=span_s),
        R.view_text("/log", name="pickups & obituaries"),
    )
    return R.layout(R.row(world, side, shares=[3, 2]))
