"""``arena``: the models' bots in a real Quake II server, the 2004 paper's Table 1 in game.

Opt-in (``pipeline run arena --maps DIR``, ``make arena``; never in a default
run). For every map that has both a model (``model`` stage) and a ``.bsp`` in
the maps folder it starts a local ``q2ded`` (``stages.client.server``: 127.0.0.1,
a free port, stopped on every exit path), connects one bot
(``stages.client.bot``) and runs the protocol of ``stages.client.table1``:
tasks (the humans' pickup sequences on the map, else single items), each from
``spawns`` different deathmatch spawn points, ``limit_s`` of game time per
run. Every run is one bot life, recorded as ``demos/<map>-run<NNN>-...dm2`` in
the version folder and read back with the ingest decoder (``demo_status``).

Tables (``schemas/arena.py``): ``runs`` (one row per run: task, goal items,
spawn, solved, time, moves, why it failed, the demo), ``humanness`` (KS and
W1 distances between the bots' and the humans' speed, yaw rate, pitch, jump
rate and time between pickups, ``stages.evaluation.humanness``) and ``paths``.
Spawn points and items are the ``world`` stage's tables; the server gets the
map's bytes from the ``--maps`` folders (loose or from a pak).

Speed: the server runs ``timescale`` times faster than real time (yquake2
8.20's clock barely moves at 1 on these machines: ``stages.client.server``);
game time is what the tables report; ``max_minutes`` bounds the wall clock of
the whole stage (runs not started by then are reported missing).
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import polars as pl
import pyarrow as pa

from pipeline.errors import PipelineError
from pipeline.stage import Stage
from schemas import arena as schema

from .learn.frames import table as _table
from .maps.find import locate
from .learn.artifact import MODEL_JSON, load

# The game client (``stages.client``) and the decoder are imported where a run uses them:
# deciding what to run, or `pipeline status`, need neither (nor the compiled code they load).
if TYPE_CHECKING:
    from .client import table1
    from .client.mappoints import MapEntity

FRAME_COLS = ["demo_id", "frame", "time_s", "valid", "pm_type", "origin_x", "origin_y", "origin_z",
              "velocity_x", "velocity_y", "velocity_z", "yaw", "pitch"]


@dataclass(frozen=True)
class Params:
    """See the module docstring; the maps come from ``--maps DIR`` (the named input)."""

    spawns: int = 4
    max_tasks: int = 5
    max_goals: int = 3
    limit_s: float = 60.0
    stuck_s: float = 10.0
    item_respawn_s: float = 30.0
    timescale: float = 5.0
    max_minutes: float = 20.0
    motion: Literal["primitives", "eq4", "direct"] = "primitives"
    approach_qu: float = 160.0
    situation_scale: float = 100.0
    protocol: Literal["model", "paper"] = "model"
    paper_limit_s: float = 120.0
    paper_max_tasks: int = 0

    def __post_init__(self) -> None:
        if self.spawns < 1 or self.limit_s <= 0 or self.paper_limit_s <= 0 or self.timescale <= 0:
            raise ValueError("spawns >= 1, limit_s > 0, paper_limit_s > 0 and timescale > 0")
        if self.protocol not in ("model", "paper"):
            raise ValueError(f"protocol must be model or paper, not {self.protocol!r}")


def map_points(ctx, map_name: str) -> tuple[list[MapEntity], list[MapEntity]]:
    """Deathmatch spawns and the items a deathmatch server spawns, from the world stage."""
    from .client.mappoints import from_world

    return from_world(pl.from_arrow(ctx.table("world", "spawns")),
                      pl.from_arrow(ctx.table("world", "items")), map_name)


def navigator(ctx, map_name: str):
    """The map's navigation graph from the world stage (None without one)."""
    from .client.navigate import Navigator

    return Navigator.from_tables(pl.from_arrow(ctx.table("world", "nav_nodes")),
                                 pl.from_arrow(ctx.table("world", "nav_edges")), map_name)


EVENT_COLS = ["demo_id", "client", "frame", "kind", "item", "text"]  # pickups and task lines


def _events(ctx) -> pl.DataFrame:
    """The ingest events the arena reads (pickups, and prints: the task lines), read once."""
    return pl.from_arrow(ctx.table("ingest", "events", columns=EVENT_COLS)).filter(
        pl.col("kind").is_in(["pickup", "print"]))


def _human(ids: list[str], all_frames: pl.DataFrame, all_events: pl.DataFrame
           ) -> tuple[pl.DataFrame, pl.DataFrame]:
    """The humans' frames and pickup events of the map's demo ``ids`` (``all_frames``: the
    ingest frames' ``FRAME_COLS``; ``all_events``: :func:`_events`; both read once a run)."""
    frames = all_frames.filter(pl.col("demo_id").is_in(ids))
    events = all_events.filter(pl.col("demo_id").is_in(ids)
                               & (pl.col("kind") == "pickup")).select("demo_id", "frame", "kind",
                                                                      "item")
    return frames, events


def _tasks(items, k, frames: pl.DataFrame, events: pl.DataFrame, p: Params) -> list[table1.Task]:
    from .client import table1

    pick = events.join(frames.select("demo_id", "frame", "time_s", pl.col("origin_x").alias("x"),
                                     pl.col("origin_y").alias("y"), pl.col("origin_z").alias("z")),
                       on=["demo_id", "frame"], how="inner")
    starts = frames.group_by("demo_id").agg(pl.col("time_s").min().alias("start_s"))
    tasks = table1.human_tasks(items, pick.join(starts, on="demo_id"), p.max_goals, p.max_tasks) \
        if len(pick) else []
    return tasks or table1.item_tasks(items, k.waypoints, p.max_tasks)


def _ingest_demos(ctx, folder: Path, runs: list[dict], goals: dict[int, tuple]
                  ) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Copy each life's demo into the version folder, decode it like any corpus demo, and
    read the run's outcome from it (``paper_table.demo_outcome``; ``goals`` by task)."""
    from .client.paper_table import demo_outcome
    from .demo.reader import read_demo

    frames, events = [], []
    for r in runs:
        path = folder / r["demo"]
        if not path.is_file():
            r.update(demo=None, demo_status="missing", demo_frames=0)
            continue
        ctx.write_file(f"demos/{path.name}", path.read_bytes())
        t = read_demo(path)
        r.update(demo=f"demos/{path.name}", demo_status=t["demos"]["status"][0].as_py(),
                 demo_frames=t["frames"].num_rows)
        fr = pl.from_arrow(t["frames"]).select(FRAME_COLS)
        ev = pl.from_arrow(t["events"]).select("demo_id", "frame", "kind", "item")
        if r["demo_status"] == "ok":  # a damaged demo is no evidence: the client's count stays
            seen = demo_outcome(fr, ev, goals[r["task"]], r["limit_s"])
            if r["solved"] and not seen["solved"]:  # the client believed it; the demo disagrees
                r.update(ended="not in demo",
                         time_s=float(fr["time_s"].max() - fr["time_s"].min()) if fr.height else None)
            r.update(solved=seen["solved"], goals_reached=seen["goals_reached"])
            if seen["solved"]:
                r["time_s"] = seen["time_s"]
        frames.append(fr)
        events.append(ev)
    return (pl.concat(frames) if frames else pl.DataFrame(),
            pl.concat(events) if events else pl.DataFrame())


def run(ctx, params: Params) -> dict[str, pa.Table]:
    from .arena_paper import map_moves, paper_bots
    from .client import table1
    from .client.bot import BotParams
    from .client.connection import ClientError
    from .client.knowledge import from_tables
    from .client.server import ServerError, available

    why = available()
    if why:
        raise PipelineError(f"arena: {why}")
    model_dir = Path(ctx.files("model"))
    models = {d.name: d for d in sorted(model_dir.iterdir()) if (d / MODEL_JSON).is_file()}
    sources, faults = locate(models, [i.path for i in ctx.inputs("maps")])
    for f in faults:
        ctx.warn(f"arena: {f}")
    for m in sorted(set(models) - set(sources)):
        ctx.warn(f"arena: map {m} has a model but no BSP among the --maps folders")
    prim = pl.from_arrow(ctx.table("extract", "primitives"))
    sits = pl.from_arrow(ctx.table("cluster", "situations"))
    states = pl.from_arrow(ctx.table("cluster", "states"))
    deadline = time.monotonic() + params.max_minutes * 60.0
    bot = BotParams(motion=params.motion, approach_qu=params.approach_qu)
    paper = params.protocol == "paper"
    runs, paths, scores, table, notes, infos = [], [], [], [], [], []
    all_events = _events(ctx)
    all_frames = pl.from_arrow(ctx.table("ingest", "frames", columns=FRAME_COLS))
    demos = pl.from_arrow(ctx.table("ingest", "demos", columns=["demo_id", "map"]))
    for m in sorted(sources):
        k = from_tables(load(models[m]), m, prim, sits, states, params.situation_scale)
        data = sources[m].read()  # the map's BSP, read once (from a .pak, extracted once)
        k.nav = navigator(ctx, m)
        spawns, items = map_points(ctx, m)
        ids = demos.filter(pl.col("map") == m)["demo_id"].to_list()
        frames, events = _human(ids, all_frames, all_events)
        bots = None
        if paper:
            tasks, bots, info = paper_bots(ctx, m, params, k, items, map_moves(data))
            infos.append(info)
            notes += bots.notes
        else:
            tasks = _tasks(items, k, frames, events, params)
        if not tasks or not spawns:
            ctx.warn(f"arena: map {m} has {len(tasks)} tasks and {len(spawns)} spawn points: skipped")
            continue
        with tempfile.TemporaryDirectory(prefix="q2imitate-arena-") as tmp:
            bsp = Path(tmp) / f"{m}.bsp"   # the server's copy, loose or from its pak
            bsp.write_bytes(data)
            try:
                res = table1.play_map(
                    m, bsp, k, tasks, spawns, items, Path(tmp), n_spawns=params.spawns,
                    limit_s=params.paper_limit_s if paper else params.limit_s,
                    stuck_s=params.stuck_s, item_respawn_s=params.item_respawn_s,
                    timescale=params.timescale, bot=bot, deadline=deadline,
                    model_name=f"{model_dir.name}/{m}" + (" paper task fields" if paper else ""),
                    bot_for=(lambda t, b=bots: b.bot(t.task, bot)) if paper else None,
                    protocol=params.protocol)
            except (ClientError, ServerError) as exc:
                ctx.warn(f"arena: map {m}: {exc}")
                continue
            bot_frames, bot_events = _ingest_demos(ctx, Path(tmp), res.runs,
                                                   {t.task: t.goals for t in tasks})
        for note in (*k.notes, *res.notes):
            ctx.warn(f"arena: {note}")
        notes += res.notes
        runs += res.runs
        paths += res.paths
        table.append((m, tasks))
        if len(bot_frames):
            scores += _humanness(m, ids, bot_frames, bot_events, frames, events, all_events)
    return _outputs(ctx, params, runs, paths, scores, table, notes, infos)


def _humanness(m: str, ids: list[str], bot_frames, bot_events, frames, events, all_events
               ) -> list[dict]:
    """Humanness rows against the demonstrator's demos and against the other (human) demos of
    the map, apart (``reference``); a side without demos gives no rows."""
    from .arena_paper import reference_demos
    from .evaluation import humanness

    shown = reference_demos(ids, all_events)
    bot = humanness.features(bot_frames, bot_events)
    out = []
    for ref, keep in (("demonstrator", True), ("human", False)):
        side = [d for d in frames["demo_id"].unique().to_list() if (d in shown) == keep]
        if side:
            f = frames.filter(pl.col("demo_id").is_in(side))
            e = events.filter(pl.col("demo_id").is_in(side))
            rows = humanness.arena_rows(m, bot, humanness.features(f, e))
            out += [{**r, "reference": ref} for r in rows]
    return out


def _outputs(ctx, params: Params, runs, paths, scores, table, notes, infos) -> dict[str, pa.Table]:
    """The stage's tables, Table 1 in the paper's form and ``report.md``."""
    from .client.paper_table import render, table1_rows

    for info in infos:
        ctx.record(f"paper_{info['map']}", info)
    out = {"runs": _table(runs, schema.RUNS), "humanness": _table(scores, schema.HUMANNESS),
           "paths": _table(paths, schema.PATHS)}
    rows = table1_rows(pl.from_arrow(out["runs"]), dict(table), params.spawns)
    out["table1"] = _table(rows, schema.TABLE1)
    ctx.write_file("report.md", render(rows, pl.from_arrow(out["runs"]),
                                       pl.from_arrow(out["humanness"]), params.spawns,
                                       params.protocol, notes))
    return out


# 18: a navigation jump landing far below made at its arc's speed and steered onto its
# landing in the air (humanlike._down_jump: urbanjungle's jumps onto the Machinegun ledge);
# a run stuck only when its last stuck_s fit a 64-qu cube, in height too (play.Player.live);
# 17: swims out of water on the navigation graph (world 5, maps/navswim.py), a swimmer's
# routes start under the water it swims in and pass its floor's points above
# (humanlike._start_node, _point: urbanjungle's pool at (1560, 1888)); a navigation route
# by the goal item's ledge left for the drop onto it, a close goal item with no straight
# walk to it gone round to (paperbot.TaskBot._route_to_goal);
# 16: the drop onto a goal item below made by navigation (paperbot.TaskBot._drop_to_goal,
# now _route_to_goal: urbanjungle's Machinegun ledge); a target stuck on twice in a life (replans, failed routes)
# given up, the step to the peak measuring its way round the waypoints given up
# (TaskBot._stuck, _togo: urbanjungle's pool jump, the spawn pad);
# 15: a ladder leg up to a floor beside the ladder climbs to 40 qu over it (24 before), then
# falls onto it, its moves pushing for the landing whatever the view, and is not climbed again
# before it lands (humanlike._fall_onto: city's pole at (764, 516));
# 14: the model's walk down a ladder crouches (paperbot.TaskBot._down_ladder: city's pole
# ladder at (-1596, -452), where a level view held the player halfway down);
# 13: a jump's run-up ends where the floor still holds a box (humanlike._run_up: city's
# jump off the pole ladder's top);
# 12: a climb to a waypoint partway up a ladder ends on the ladder's top floor, not at a
# ledge across (paperbot.TaskBot._climb_end); an island of the learned graph rejoined as a
# dead end (TaskBot._step_on);
# 11: a target above with no navigation route up to it is stepped round, not walked at
# (paperbot.TaskBot._step_round: urbanjungle's floating spawn pad);
# 10: deep drops walked off slowly and steered onto their node, run-ups come at across the
# jump's line stopped on first (humanlike._drop, run_up_stop), the model's walk to a
# waypoint far below made as a drop (paperbot.TaskBot._drop);
# 9: ladder legs up to a floor beside a pole climbed to that floor, not to the pole's top
# (humanlike.climb_top), from the spot the graph traced the climb from (navgraph.climb_spot);
# 8: a task's field from its own item spots (own_spots), swimming up in water (swim.py),
# routes with failed moves priced once per life (pricednav);
# 7: jumps off short steps (humanlike), goal items where the game drops them (item_rests);
# 6: dead-end rejoin (the runs after 1676ea7 changed under version 5); failed moves merged
# into the map's shared list after each life, de-duplicated;
# 5: paper task bots: navigation legs driven as the demonstrator's, climbs, the flat-field
# step to the peak, unmakeable jumps priced out, reasons name failed moves;
# 4: protocol paper, solved read from the demos, table1, report.md, humanness by reference;
# 3: routes on world nav graph; 2: humanness NaN
STAGE = Stage(name="arena", version="18",
              params=Params, outputs=schema.TABLES,
              upstream=("ingest", "extract", "cluster", "graph", "model", "world"), run=run,
              default=False, inputs={"maps": ("*.bsp", "*.pak")},
              files={"demos": "demos/*.dm2", "report": "report.md"},
              doc="the models' bots in a real q2ded: Table 1 in game, humanness")
