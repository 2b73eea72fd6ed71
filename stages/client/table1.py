"""The 2004 paper's Table 1, in the game: tasks run from four spawn points by a bot.

* **tasks** (:func:`human_tasks`, :func:`item_tasks`): pickup sequences of the
  humans' demos on the map, each pickup matched to the nearest map item of its
  name, cut into chunks of at most ``max_goals``; a map whose humans picked
  nothing up gets single-item tasks, the items nearest the model's waypoints
  first (those a field learned from these humans could lead to).
* **spawns**: the server picks a deathmatch spawn point at random; the bot
  respawns (``kill``) until every task has run from ``spawns`` different
  ones, and each run records which it was. :class:`Schedule` gives the spawn
  the bot stands on the task with the fewest runs that has not run there yet
  and whose items are back (an ammo item respawns ``item_respawn_s`` after a
  pickup; weapons stay), so few lives are wasted.
* **runs** (:func:`play_map`): one life per run, recorded as its own demo,
  ended by success, the time limit, being stuck, or death; the wall clock of
  the whole map is bounded by ``deadline``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from .bot import Bot, BotParams, Goal
from .connection import ClientError, Connection
from .knowledge import Knowledge
from .mappoints import MapEntity
from .paperbot import (CLIMB_ROUTE, DEAD_END_REJOIN, FLAT_TO_PEAK, GAVE_UP, GOAL_DROP, GOAL_ROUND,
                       NO_WAY_UP, STUCK_ROUND)
from .play import Life, Player
from .server import LocalServer

SPAWN_MATCH_QU = 64.0
HUMAN_MATCH_QU = 256.0
WEAPON_PREFIX = "weapon_"  # weapons stay (DF_WEAPONS_STAY): never unavailable


@dataclass(frozen=True)
class Task:
    task: int
    source: str  # human | item (protocol model) | demonstrator | human (paper: who showed it)
    goals: tuple[MapEntity, ...]
    human_s: float | None = None
    demo_s: tuple[float, ...] = ()  # every demonstration's own time (paper protocol)
    paper_task: int | None = None  # the task id of the paper protocol's fit

    def as_goals(self) -> list[Goal]:
        return [Goal(e.pickup, e.origin) for e in self.goals]


def _nearest(items: list[MapEntity], name: str, xyz: np.ndarray, limit: float) -> MapEntity | None:
    best, dist = None, limit
    for e in items:
        if e.pickup == name:
            d = float(np.linalg.norm(np.asarray(e.origin) - xyz))
            if d < dist:
                best, dist = e, d
    return best


def human_tasks(items: list[MapEntity], pickups: pl.DataFrame, max_goals: int,
                max_tasks: int) -> list[Task]:
    """Tasks from humans' pickups: rows ``demo_id, frame, time_s, item, x, y, z`` in play order."""
    tasks: list[Task] = []
    for (_demo,), g in pickups.sort("demo_id", "frame").group_by(["demo_id"], maintain_order=True):
        goals, times = [], []
        for r in g.iter_rows(named=True):
            e = _nearest(items, r["item"], np.array([r["x"], r["y"], r["z"]]), HUMAN_MATCH_QU)
            if e is not None and (not goals or goals[-1] != e):
                goals.append(e)
                times.append(r["time_s"])
        start = g["start_s"][0] if "start_s" in g.columns else (times[0] if times else 0.0)
        for i in range(0, len(goals), max_goals):
            t0 = start if i == 0 else times[i - 1]
            tasks.append(Task(len(tasks), "human", tuple(goals[i:i + max_goals]),
                              float(times[min(i + max_goals, len(times)) - 1] - t0)))
    return tasks[:max_tasks]


def item_tasks(items: list[MapEntity], waypoints: np.ndarray, max_tasks: int) -> list[Task]:
    """One task per item, nearest to the model's waypoints first."""
    def off(e: MapEntity) -> float:
        return float(np.min(np.linalg.norm(waypoints - np.asarray(e.origin), axis=1)))

    ranked = sorted(items, key=lambda e: (off(e), e.classname, e.origin))
    return [Task(i, "item", (e,)) for i, e in enumerate(ranked[:max_tasks])]


def spawn_index(spawns: list[MapEntity], xyz: np.ndarray) -> int:
    """Index of the spawn point the player stands on (-1: none within SPAWN_MATCH_QU)."""
    if not spawns:
        return -1
    d = [float(np.linalg.norm(np.asarray(s.origin)[:2] - xyz[:2])) for s in spawns]
    i = int(np.argmin(d))
    return i if d[i] < SPAWN_MATCH_QU else -1


@dataclass
class Schedule:
    """Which task to run from the spawn the bot stands on (see the module docstring)."""

    tasks: list[Task]
    spawns: int = 4
    item_respawn_s: float = 30.0
    done: dict[int, set[int]] = field(default_factory=dict)
    taken: dict[MapEntity, float] = field(default_factory=dict)

    def finished(self) -> bool:
        return all(len(self.done.get(t.task, ())) >= self.spawns for t in self.tasks)

    def available(self, task: Task, now_s: float) -> bool:
        return all(e.classname.startswith(WEAPON_PREFIX)
                   or now_s - self.taken.get(e, -math.inf) > self.item_respawn_s for e in task.goals)

    def pick(self, spawn: int, now_s: float) -> Task | None:
        if spawn < 0:
            return None
        open_ = [t for t in self.tasks if len(self.done.get(t.task, ())) < self.spawns
                 and spawn not in self.done.get(t.task, ()) and self.available(t, now_s)]
        return min(open_, key=lambda t: (len(self.done.get(t.task, ())), t.task)) if open_ else None

    def ran(self, task: Task, spawn: int) -> None:
        self.done.setdefault(task.task, set()).add(spawn)

    def picked_up(self, items: list[MapEntity], name: str, xyz: np.ndarray, now_s: float) -> None:
        e = _nearest(items, name, xyz, HUMAN_MATCH_QU)
        if e is not None:
            self.taken[e] = now_s


def graph_reached(life: Life, waypoints: np.ndarray, reach_qu: float) -> int:
    """Index into ``life.path`` of the first frame on the learned graph (a waypoint within
    ``reach_qu`` horizontally and 56 qu in height, as the bot counts one reached), -1: never.
    The pairs within ``reach_qu`` come from two k-d trees (no frames x waypoints array)."""
    from scipy.spatial import cKDTree

    if not life.path or not len(waypoints):
        return -1
    xyz = np.array([p[1:4] for p in life.path], float)
    wp = np.asarray(waypoints, float)
    pairs = cKDTree(xyz[:, :2]).sparse_distance_matrix(cKDTree(wp[:, :2]), reach_qu,
                                                        output_type="ndarray")
    near = (pairs["v"] < reach_qu) & (np.abs(xyz[pairs["i"], 2] - wp[pairs["j"], 2]) < 56.0)
    return int(pairs["i"][near].min()) if near.any() else -1


def failure_reason(life: Life, task: Task, k: Knowledge, approach_qu: float,
                   on_graph: int = 0) -> str:
    """Why a run failed, in words (empty when solved)."""
    if life.solved:
        return ""
    goal = task.goals[min(life.goals_reached, len(task.goals) - 1)]
    goal_off = float(np.min(np.linalg.norm(k.waypoints - np.asarray(goal.origin), axis=1)))
    parts = []
    failed = sorted((f[len("failed_"):], n) for f, n in life.log.flags.items()
                    if f.startswith("failed_"))
    if life.ended == "stuck":
        parts.append("stuck on geometry" + (" before reaching the graph" if on_graph < 0 else ""))
        if failed:
            parts.append("navigation failed " + ", ".join(f"{m} x{n}" for m, n in failed))
    elif life.ended == "died":
        parts.append("died (a fall or a hazard)")
    else:
        parts.append("time limit")
    if life.log.off_graph_qu > 2 * approach_qu:
        parts.append(f"spawned {life.log.off_graph_qu:.0f} qu from the nearest waypoint")
    took = [f"{what} x{n}" for key, what in ((DEAD_END_REJOIN, "dead-end rejoin"),
                                              (CLIMB_ROUTE, "climb"), (GOAL_DROP, "drop to goal"),
                                              (GOAL_ROUND, "round to goal"))
            if (n := life.log.flags.get(key))]
    if took:  # the task bots' navigation routes beside the model's walk (paperbot)
        parts.append("navigation took " + ", ".join(took))
    if n := life.log.flags.get(NO_WAY_UP):
        parts.append(f"stepped round targets above with no way up x{n}")
    if n := life.log.flags.get(GAVE_UP):
        r = life.log.flags.get(STUCK_ROUND)
        parts.append(f"gave up targets it was stuck on x{n}"
                     + (f" (stepped round them x{r})" if r else ""))
    if life.log.flags.get("explore"):
        parts.append("no field for its situation (pheromone only)")
    if goal_off > approach_qu:
        parts.append(f"goal {goal.classname} lies {goal_off:.0f} qu from every waypoint: "
                     "no field leads there")
    elif life.ended != "stuck":
        parts.append("the field has no gradient towards the goal"
                     + (" (it stepped to its peak)" if life.log.flags.get(FLAT_TO_PEAK) else ""))
    return "; ".join(parts)


@dataclass
class MapResult:
    runs: list[dict]
    paths: list[dict]
    notes: list[str]


def play_map(map_name: str, bsp: Path, k: Knowledge, tasks: list[Task], spawns: list[MapEntity],
             items: list[MapEntity], demo_dir: Path, *, n_spawns: int, limit_s: float,
             stuck_s: float, item_respawn_s: float, timescale: float, bot: BotParams,
             deadline: float, model_name: str, bot_for: Callable[[Task], Bot] | None = None,
             protocol: str = "model") -> MapResult:
    """Every task from ``n_spawns`` spawn points on a fresh local server (see the module
    docstring). ``bot_for``: each task's own bot (the paper protocol), else one bot of ``k``."""
    sched = Schedule(tasks, n_spawns, item_respawn_s)
    out = MapResult([], [], [])
    with LocalServer(bsp, timescale=timescale) as srv, \
            Connection("127.0.0.1", srv.port, name=f"q2imitate-{map_name}") as conn:
        try:
            conn.connect()
            wasted = _runs(Player(conn, Bot(k, bot)), sched, out, map_name, spawns, items, demo_dir,
                           limit_s, stuck_s, deadline, model_name, k, bot, bot_for, protocol)
        except ClientError as exc:  # the runs so far stand; the server is stopped all the same
            out.notes.append(f"{map_name}: the connection failed after {len(out.runs)} runs: {exc}")
            wasted = 0
    if wasted:
        out.notes.append(f"{map_name}: {wasted} lives respawned without a run (spawn already "
                         "used by every open task, or items not back yet)")
    return out


def _runs(player: Player, sched: Schedule, out: MapResult, map_name: str, spawns, items,
          demo_dir: Path, limit_s: float, stuck_s: float, deadline: float, model_name: str,
          k: Knowledge, bot: BotParams, bot_for: Callable[[Task], Bot] | None = None,
          protocol: str = "model") -> int:
    """Lives until every task ran from enough spawns (or the budget is spent); returns the
    lives respawned without a run."""
    tasks = sched.tasks
    wasted, max_wasted = 0, 6 * max(len(tasks), 1) * sched.spawns
    me = player.wait_alive()
    while not sched.finished():
        if time.monotonic() > deadline:
            out.notes.append(f"{map_name}: wall-clock budget spent with "
                             f"{sum(sched.spawns - len(sched.done.get(t.task, ())) for t in tasks)} "
                             "runs left")
            break
        now = me.serverframe * 0.1
        sp = spawn_index(spawns, me.origin)
        task = sched.pick(sp, now)
        if task is None:
            wasted += 1
            if wasted > max_wasted:
                out.notes.append(f"{map_name}: {wasted} lives without a runnable task; stopped")
                break
            me = player.respawn()
            continue
        run = len(out.runs)
        demo = demo_dir / f"{map_name}-run{run:03d}-task{task.task}-sp{sp}.dm2"
        t0 = time.monotonic()
        if bot_for is not None:
            player.bot = bot_for(task)
        life = player.live(task.as_goals(), limit_s, stuck_s, record=demo)
        if hasattr(player.bot, "life_over"):  # a task bot: its failed moves, for the map's next
            player.bot.life_over()
        on_graph = graph_reached(life, player.bot.k.waypoints, bot.reach_qu)
        sched.ran(task, sp)
        for t, name, x, y, z in life.pickups:
            sched.picked_up(items, name, np.array([x, y, z]), now + t)
        out.runs.append({
            "map": map_name, "run": run, "task": task.task, "task_source": task.source,
            "goal_items": [e.classname for e in task.goals], "spawn": sp,
            "spawn_x": life.spawn[0], "spawn_y": life.spawn[1], "spawn_z": life.spawn[2],
            "model": model_name, "motion": bot.motion, "solved": life.solved,
            "goals_reached": life.goals_reached, "time_s": life.time_s, "human_s": task.human_s,
            "moves": life.moves, "frames": life.frames, "ended": life.ended,
            "reason": failure_reason(life, task, player.bot.k, bot.approach_qu, on_graph),
            "protocol": protocol, "paper_task": task.paper_task, "client_solved": life.solved,
            "reached_graph": on_graph >= 0, "graph_s": life.path[on_graph][0] if on_graph >= 0
            else None, "limit_s": limit_s,
            "off_graph_qu": life.log.off_graph_qu, "nav_routes": life.log.nav_routes,
            "nav_frames": life.log.nav_frames, "model_frames": life.log.model_frames,
            "pickups": [p[1] for p in life.pickups],
            "demo": demo.name, "wall_s": time.monotonic() - t0})
        out.paths += [{"map": map_name, "run": run, "time_s": t, "x": x, "y": y, "z": z,
                       "yaw": yaw, "pitch": pitch} for t, x, y, z, yaw, pitch in life.path]
        me = player.respawn()
    return wasted
