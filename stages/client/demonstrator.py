"""``pipeline demonstrate``: a scripted client performs item-pickup tasks on a local q2ded.

The in-game **stand-in for the 2004 paper's human demonstrations** (Thurau et
al., section 3: item pickup sequences on one map, each repeated from several
spawn points). A script is not a person: its demos go to their own folder and
its summary says ``"source": "demonstrator"``, so they are never counted as
the human guides' results.

Per map (:func:`demonstrate_map`):

1. **graph**: the navigation graph built from the BSP as the ``world`` stage
   builds it (``stages.maps.navgraph``), without the nodes in or by a moving or
   solid brush entity (:func:`brush_boxes`: the graph is the world's brushes
   alone, so it walks through a closed door, and city's toggling rotating door
   pushes a player back for good) and without the jumps the client cannot make
   (:func:`makeable_jumps`), kept to the spawns' strongly connected
   component (so every route exists); spawn points away from it are not used;
   an item is a candidate when its resting place is within
   ``NEAR_QU`` of that component, is not refused by a fresh player (plain and
   large Health at full health), is back soon after a pickup (not the Mega
   Health or Invulnerability) and has no item of its name within
   ``AMBIGUOUS_QU`` (a pickup shows as a new ``STAT_PICKUP_STRING``: touching two
   Bullets boxes within its 3 s shows one pickup, and which box it was is lost).
2. **tasks** (:func:`draw_tasks`, seeded): 1-3 candidate items with distinct
   pickup names, in order, and for each repeat a spawn point (distinct ones
   while the map has enough).
3. **runs**, repeat by repeat (every task once, then again), so the items a run
   took are back before its task comes round; a run waits for them when they
   are not (``RESPAWN_S``). Each run: ``kill`` and respawn (a fresh
   inventory), the ``teleport`` cheat onto its spawn point (the server runs with
   ``cheats 1``; a spawned player is put in 9 qu above the point, the cheat adds
   10), a few frames to settle, then one ``.dm2`` through the client's recorder
   whose first message is the task line (``stages.synth.tasks.format_task_line``
   as an ``svc_print``: ingest's ``events`` gets the ``print`` row the evaluate
   stage's paper protocol groups demonstrations by), and one life of
   :class:`~stages.client.humanlike.HumanLike` (``Player.live``: solved when
   every goal is picked up in order). The demo is read back with the ingest
   decoder (status, and whether its task line parses to the task), and the run's
   row says which legs failed (``failures``) and, failed, on which it ended
   (``end_leg``, ``end_at``). The moves failed in a map's runs are priced out of
   its later runs' routes.
"""

from __future__ import annotations

import json
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..demo.protocol import FRAME_TIME_S
from ..maps.navmoves import KINDS
from ..synth.tasks import MAX_ITEMS, format_task_line, parse_task_line
from .bot import Goal
from .mappoints import MapEntity
from .navigate import Navigator
from .swim import in_water

SOURCE = "demonstrator"
STAND_IN = "a scripted stand-in for the paper's human demonstrations"
REFUSED = {"item_health", "item_health_large"}  # a fresh player at 100 health refuses them
SLOW = {"item_health_mega", "item_invulnerability"}  # back minutes later, if ever
RESPAWN_S = {"item_quad": 60.0, "item_adrenaline": 60.0, "item_bandolier": 60.0,
             "item_pack": 180.0, "item_silencer": 60.0, "item_breather": 60.0,
             "item_enviro": 60.0}
DEFAULT_RESPAWN_S = 30.0  # ammo, health, armor (20 s): weapons stay (DF_WEAPONS_STAY)
WEAPON_PREFIX = "weapon_"
SPAWN_UP_QU, TELEPORT_UP_QU = 9.0, 10.0
SETTLE_FRAMES = 6
PLACED_QU = 16.0
MAX_WAIT_S = 90.0
PICKUP_MATCH_QU = 128.0
AMBIGUOUS_QU = 256.0
GROUND_QU = 48.0  # a look-ahead cut needs floor this far below its middle
STANDING_JUMP_QU = 48.0  # a jump this short (onto a ledge beside it) needs no run-up
MAX_RISE_QU = 48.0  # the highest ledge the demonstrator jumps onto (makeable_jumps)
BRUSH_MARGIN_QU = 24.0  # nodes this near a brush entity's box are left out
NOT_SOLID = ("trigger_", "func_areaportal", "func_group", "func_water")


@dataclass(frozen=True)
class Spot:
    """A map entity and where a player standing on it has its origin."""

    entity: MapEntity
    rest: tuple[float, float, float]

    @property
    def goal(self) -> Goal:
        return Goal(self.entity.pickup or self.entity.classname, self.rest)


@dataclass(frozen=True)
class DemoTask:
    task: int
    items: tuple[int, ...]   # indices into the map's items
    spawns: tuple[int, ...]  # spawn index of each repeat


@dataclass
class MapPlan:
    """What the demonstrator knows of one map."""

    name: str
    bsp: Path
    nav: Navigator
    spawns: list[Spot]
    items: list[Spot]
    candidates: list[int]  # items tasks may ask for
    clear: Callable[[np.ndarray, np.ndarray], bool] | None = None
    ladders: np.ndarray | None = None  # (k, 2, 3) ladder brush boxes
    spawn_ok: list[int] | None = None  # spawn points on the graph (None: all)
    excluded: dict[str, int] | None = None  # items tasks never ask for, by reason
    climb_at: Callable | None = None  # (a, b, ladder box) -> where the climb starts (climbing)
    liquid: Callable | None = None  # origin -> whether a player swims there (swim.in_water)

    @property
    def key(self) -> int:
        return zlib.crc32(self.name.encode())

    def names(self, task: DemoTask) -> tuple[str, ...]:
        return tuple(self.items[i].goal.name for i in task.items)


def brush_boxes(data, entities) -> np.ndarray:
    """(k, 2, 3) boxes of the brush entities a player collides with or is moved by (doors,
    plats, trains, walls): a rotating one's box is what it sweeps round its origin."""
    from ..maps.bsp import value, vector
    from ..maps.formats import Lump

    models = data.records(Lump.MODELS)
    boxes = []
    for e in entities:
        model, cls = value(e, "model") or "", value(e, "classname") or ""
        if not model.startswith("*") or not model[1:].isdigit() or cls.startswith(NOT_SOLID):
            continue
        i = int(model[1:])
        if not 0 < i < len(models):
            continue
        lo, hi = np.array(models[i]["mins"], float), np.array(models[i]["maxs"], float)
        origin = np.array(vector(value(e, "origin")) or (0.0, 0.0, 0.0))
        if "rotating" in cls:
            r = float(np.abs(np.concatenate([lo[:2], hi[:2]])).max())
            lo[:2], hi[:2] = -r, r
        boxes.append((origin + lo, origin + hi))
    return np.array(boxes, float).reshape(-1, 2, 3)


def _outside(xyz: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    keep = np.ones(len(xyz), bool)
    m = BRUSH_MARGIN_QU
    for lo, hi in boxes:
        inside = ((xyz[:, :2] > lo[:2] - m) & (xyz[:, :2] < hi[:2] + m)).all(axis=1)
        keep &= ~(inside & (xyz[:, 2] > lo[2] - 64.0) & (xyz[:, 2] < hi[2] + 64.0))
    return keep


def load_map(bsp: Path) -> MapPlan:
    """The map's graph (spawns' component, no brush entities), spawn points and items; a
    MapError if the file is unreadable."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from ..maps.bsp import open_bsp, parse_entities
    from ..maps.collision import load_hull
    from ..maps.mesh import build_mesh
    from ..maps.navgraph import NEAR_QU, build_navgraph, ladder_boxes, standing
    from .mappoints import read_bsp

    data = open_bsp(bsp.read_bytes(), str(bsp))
    entities, _ = parse_entities(data)
    hull = load_hull(data)
    g = build_navgraph(hull, build_mesh(data, entities, False))
    spawns, items = read_bsp(bsp)

    def rest(es: list[MapEntity], item: bool, pad: bool = True) -> np.ndarray:
        xyz = np.array([e.origin for e in es], float).reshape(-1, 3)
        return standing(hull, xyz, item=item, pad=pad) if len(xyz) else xyz

    sp_rest, it_rest = rest(spawns, False), rest(items, True)
    free = _outside(g.xyz, brush_boxes(data, entities))
    e = free[g.src] & free[g.dst] & makeable_jumps(hull, g)
    n = len(g.xyz)
    _, comp = connected_components(coo_matrix((np.ones(int(e.sum())), (g.src[e], g.dst[e])),
                                              shape=(n, n)), directed=True, connection="strong")
    comp[~free] = -1
    tree = cKDTree(g.xyz)
    sd, si = (tree.query(rest(spawns, False, pad=False)) if spawns
              else (np.zeros(0), np.zeros(0, int)))
    homes = comp[si][(sd <= NEAR_QU) & (comp[si] >= 0)]
    home = int(np.bincount(homes).argmax()) if len(homes) else 0
    keep = comp == home
    index = np.cumsum(keep) - 1
    inside = keep[g.src] & keep[g.dst] & e  # the moves it can make, in the component
    nav = Navigator(g.xyz[keep], index[g.src[inside]], index[g.dst[inside]], g.length[inside],
                    [KINDS[k] for k in g.kind[inside]])
    home_tree = cKDTree(g.xyz[keep])
    near = home_tree.query(it_rest)[0] if len(items) else np.zeros(0)
    sp_ok = [i for i in range(len(spawns)) if sd[i] <= NEAR_QU and comp[si[i]] == home]
    why = [_excluded(e, near[i], items) for i, e in enumerate(items)]
    cands = [i for i, w in enumerate(why) if w is None]
    excluded = {w: why.count(w) for w in EXCLUDED if why.count(w)}
    return MapPlan(bsp.stem.lower(), bsp, nav,
                   [Spot(e, tuple(r)) for e, r in zip(spawns, sp_rest)],
                   [Spot(e, tuple(r)) for e, r in zip(items, it_rest)], cands, walkable(hull),
                   ladder_boxes(hull), sp_ok, excluded, climbing(hull), in_water(hull))


EXCLUDED = ("off the graph", "refused or slow", "ambiguous")


def _excluded(e: MapEntity, near_qu: float, items: list[MapEntity]) -> str | None:
    """Why a task never asks for this item (None: it may): no node of the spawns'
    component within ``NEAR_QU`` (unreachable on the graph), refused by a fresh player or
    back late, or a namesake within ``AMBIGUOUS_QU``."""
    from ..maps.navgraph import NEAR_QU

    if near_qu > NEAR_QU:
        return EXCLUDED[0]
    if e.classname in REFUSED | SLOW:
        return EXCLUDED[1]
    if any(o is not e and o.pickup == e.pickup
           and np.linalg.norm(np.subtract(o.origin, e.origin)) < AMBIGUOUS_QU for o in items):
        return EXCLUDED[2]
    return None


def makeable_jumps(hull, g) -> np.ndarray:
    """(edges,) False for the graph's jumps the client cannot make: farther than
    ``STANDING_JUMP_QU`` with no room to run up along the jump's line behind its start (the
    graph checks an arc at running speed from the start; pmove takes off with the last
    frame's velocity, so a player arriving from the side walks off the ledge instead), or
    onto a ledge higher than ``MAX_RISE_QU`` (the graph's limit is 56 qu; above 48 the client
    landed 6 of 12 sampled on urbanjungle, below it 12 of 12)."""
    from ..maps.navmoves import JUMP

    ok = np.ones(len(g.src), bool)
    jump = np.flatnonzero(g.kind == JUMP)
    ok[jump] = makeable(hull, g.xyz[g.src[jump]], g.xyz[g.dst[jump]])
    return ok


def makeable(hull, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) whether a client makes each jump from ``a[i]`` to ``b[i]`` ((n, 3) each), as
    :func:`makeable_jumps` judges a graph's jumps."""
    from ..maps.collision import box_trace
    from .humanlike import RUN_UP_QU

    a, b = np.asarray(a).reshape(-1, 3), np.asarray(b).reshape(-1, 3)
    flat = (b - a)[:, :2]
    far = np.hypot(flat[:, 0], flat[:, 1]) > STANDING_JUMP_QU
    u = flat / np.maximum(np.hypot(flat[:, 0], flat[:, 1]), 1e-6)[:, None]
    behind = a.copy()
    behind[:, :2] -= u * RUN_UP_QU
    mid = (a + behind) / 2
    t = box_trace(hull, np.concatenate([a, mid]),
                  np.concatenate([behind, mid - [0.0, 0.0, GROUND_QU]]))
    n = len(a)
    room = (t.fraction[:n] >= 1.0) & (t.fraction[n:] < 1.0) & ~t.startsolid[:n] \
        & ~t.startsolid[n:]
    return (room | ~far) & (b[:, 2] - a[:, 2] <= MAX_RISE_QU)


def climbing(hull) -> Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray | None]:
    """Where a climb (a, b, its ladder box) starts, as the graph checked it
    (``navgraph.climb_spot`` on ``hull``)."""
    from ..maps.navgraph import climb_spot

    return lambda a, b, box: climb_spot(hull, box, a, b)


def walkable(hull) -> Callable[[np.ndarray, np.ndarray], bool]:
    """Whether a player box goes from a to b unblocked with floor under the middle (where
    the demonstrator may cut a route's corner)."""
    from ..maps.collision import box_trace

    def clear(a: np.ndarray, b: np.ndarray) -> bool:
        b = np.array([b[0], b[1], a[2]])
        mid = (a + b) / 2
        t = box_trace(hull, np.stack([a, mid]), np.stack([b, mid - [0.0, 0.0, GROUND_QU]]))
        return bool(t.fraction[0] >= 1.0 and t.fraction[1] < 1.0 and not t.startsolid.any())

    return clear


def draw_tasks(rng: np.random.Generator, plan: MapPlan, n: int, repeats: int) -> list[DemoTask]:
    """``n`` distinct tasks of 1-3 candidate items with distinct names, and their spawns."""
    cands, tasks, seen = plan.candidates, [], set()
    for _ in range(500 * n):
        if len(tasks) == n or not cands or not plan.spawns or plan.spawn_ok == []:
            break
        k = min(int(rng.integers(1, MAX_ITEMS + 1)), len(cands))
        items = tuple(int(cands[j]) for j in rng.choice(len(cands), k, replace=False))
        names = {plan.items[i].goal.name for i in items}
        if len(names) < k or items in seen:
            continue
        seen.add(items)
        ok = list(range(len(plan.spawns))) if plan.spawn_ok is None else plan.spawn_ok
        spawns = rng.choice(ok, repeats, replace=repeats > len(ok))
        tasks.append(DemoTask(len(tasks), items, tuple(int(s) for s in spawns)))
    if len(tasks) < n:
        raise ValueError(f"{plan.name}: cannot draw {n} distinct tasks from "
                         f"{len(cands)} reachable items and {len(plan.spawns)} spawn points")
    return tasks


def check_demo(path: Path, line: str) -> dict:
    """The demo as ingest reads it: its status, frames, and whether it names its task."""
    import polars as pl

    from ..demo.reader import read_demo

    t = read_demo(path)
    ev = pl.from_arrow(t["events"]).filter(pl.col("kind") == "print")
    want = parse_task_line(line)
    return {"demo_status": t["demos"]["status"][0].as_py(), "demo_frames": t["frames"].num_rows,
            "announced": any(parse_task_line(x) == want for x in ev["text"].to_list())}


def _respawn_s(e: MapEntity) -> float:
    return 0.0 if e.classname.startswith(WEAPON_PREFIX) else RESPAWN_S.get(e.classname,
                                                                          DEFAULT_RESPAWN_S)


class _Runner:
    """One connected player doing the runs of one map."""

    def __init__(self, plan: MapPlan, player, seed: int, limit_s: float, stuck_s: float) -> None:
        self.plan, self.player, self.seed = plan, player, seed
        self.limit_s, self.stuck_s = limit_s, stuck_s
        self.taken: dict[int, float] = {}  # item -> game time it was picked up
        self.failed: list[tuple[int, int]] = []  # moves failed in earlier runs of the map
        self.lives = 0

    def _now(self) -> float:
        return self.player.me.serverframe * FRAME_TIME_S

    def _wait_items(self, task: DemoTask) -> float:
        """Idle until the task's items are back (bounded); the game seconds waited."""
        back = max((self.taken.get(i, -1e9) + _respawn_s(self.plan.items[i].entity) + 1.0
                    for i in task.items), default=0.0)
        start = self._now()
        while self._now() < min(back, start + MAX_WAIT_S):
            self.player.idle()
        return self._now() - start

    def _place(self, spawn: Spot) -> bool:
        """Teleport onto the spawn point looking its way; whether it landed there."""
        e, player = spawn.entity, self.player
        player.conn.stringcmd(f"teleport {e.x:.3f} {e.y:.3f} "
                              f"{e.z + SPAWN_UP_QU - TELEPORT_UP_QU:.3f}")
        for _ in range(SETTLE_FRAMES):
            me = player._frame()
            player._send(0.0, e.angle)
        return bool(np.hypot(*(me.origin[:2] - np.asarray(spawn.rest[:2]))) <= PLACED_QU)

    def _taken(self, life) -> None:
        t0 = life.start_frame * FRAME_TIME_S
        for t, name, x, y, z in life.pickups:
            d = [np.linalg.norm(np.asarray(s.entity.origin) - (x, y, z)) if s.goal.name == name
                 else np.inf for s in self.plan.items]
            if d and min(d) < PICKUP_MATCH_QU:
                self.taken[int(np.argmin(d))] = t0 + t

    def _respawn(self) -> None:
        """``Player.respawn``, once more when the server seemed to ignore the ``kill``
        (seen once in tens of runs on a loaded machine)."""
        from .connection import ClientError

        try:
            self.player.respawn()
        except ClientError as exc:
            if "kill" not in str(exc):
                raise
            self.player.respawn()

    def run(self, task: DemoTask, repeat: int, out: Path) -> dict:
        from .humanlike import HumanLike

        plan, player = self.plan, self.player
        if self.lives:
            self._respawn()
        self.lives += 1
        waited = self._wait_items(task)
        sp = task.spawns[repeat]
        placed = self._place(plan.spawns[sp])
        line = format_task_line(task.task, repeat, sp, plan.names(task))
        rng = np.random.default_rng([self.seed, plan.key, task.task, repeat])
        player.bot = HumanLike(plan.nav, rng, [s.goal for s in plan.items], clear=plan.clear,
                               ladders=plan.ladders, failed_edges=self.failed,
                               climb_at=plan.climb_at, liquid=plan.liquid)
        goals = [plan.items[i].goal for i in task.items]
        demo = out / f"{plan.name}-task{task.task:02d}-rep{repeat}-sp{sp}.dm2"
        player.conn.take_events()
        player.conn.record(demo).print(line)
        t0 = time.monotonic()
        try:
            life = player.live(goals, self.limit_s * len(goals), self.stuck_s)
        finally:
            player.conn.stop_recording(clean=True)
        self._taken(life)
        self.failed += [e for e in player.bot.failed_edges if e not in self.failed]
        return {"map": plan.name, "task": task.task, "repeat": repeat, "spawn": sp,
                "items": list(plan.names(task)),
                "goal_classes": [plan.items[i].entity.classname for i in task.items],
                "goals": len(goals), "goals_reached": life.goals_reached, "solved": life.solved,
                "ended": life.ended, "game_s": round(life.time_s, 1), "placed": placed,
                "waited_s": round(waited, 1), "replans": life.log.replans,
                "jumps": life.log.jumps, "wall_s": round(time.monotonic() - t0, 2),
                "failures": player.bot.failures,  # the legs it failed and re-routed from
                "end_leg": None if life.solved else player.bot.leg(),
                "end_at": [round(float(v), 1) for v in life.path[-1][1:4]] if life.path else None,
                "demo": demo.name, **check_demo(demo, line)}


def demonstrate_map(plan: MapPlan, out: Path, tasks: list[DemoTask], repeats: int, *, seed: int,
                    timescale: float, limit_s: float, stuck_s: float, deadline: float,
                    note: Callable[[str], None], attempts: int = 2) -> list[dict]:
    """Every task ``repeats`` times on a fresh local server (module docstring). A lost
    connection costs the run it cut, not the map's: the rest go on on a fresh server, up to
    ``attempts`` servers. (A cold JIT cache once stalled the first map's client long enough
    for the server to drop it.)"""
    rows: list[dict] = []
    for attempt in range(1, attempts + 1):
        error = _serve(plan, out, tasks, repeats, rows, seed=seed, timescale=timescale,
                       limit_s=limit_s, stuck_s=stuck_s, deadline=deadline, note=note)
        if error is None:
            break
        again = "; a fresh server makes the rest" if attempt < attempts else ""
        note(f"{plan.name}: the connection failed after {len(rows)} runs: {error}{again}")
    return rows


def _serve(plan: MapPlan, out: Path, tasks: list[DemoTask], repeats: int, rows: list[dict], *,
           seed: int, timescale: float, limit_s: float, stuck_s: float, deadline: float,
           note: Callable[[str], None]) -> Exception | None:
    """The runs not in ``rows`` yet, appended there, on one server; the error that ended it."""
    from .connection import ClientError, Connection
    from .play import Player
    from .server import LocalServer

    order = [(r, task) for r in range(repeats) for task in tasks][len(rows):]
    with LocalServer(plan.bsp, timescale=timescale, cvars={"cheats": "1"}) as srv, \
            Connection("127.0.0.1", srv.port, name=SOURCE) as conn:
        try:
            conn.connect()
            player = Player(conn, bot=None)
            player.wait_alive()
            runner = _Runner(plan, player, seed, limit_s, stuck_s)
            for r, task in order:
                if time.monotonic() > deadline:
                    note(f"{plan.name}: the wall-clock budget is spent; "
                         f"{len(tasks) * repeats - len(rows)} runs not made")
                    return None
                rows.append(runner.run(task, r, out))
        except ClientError as exc:  # the runs so far stand; the server is stopped all the same
            return exc
    return None


def summarize(rows: list[dict]) -> dict:
    goals = sum(r["goals"] for r in rows)
    reached = sum(r["goals_reached"] for r in rows)
    return {"runs": len(rows), "goals": goals, "goals_reached": reached,
            "goal_share": round(reached / goals, 4) if goals else None,
            "solved": sum(r["solved"] for r in rows),
            "demos_ok": sum(r["demo_status"] == "ok" for r in rows),
            "announced": sum(r["announced"] for r in rows),
            "game_s": round(sum(r["game_s"] for r in rows), 1)}


def demonstrate(bsps: list[Path], out: Path, *, tasks: int = 10, repeats: int = 3, seed: int = 0,
                timescale: float = 10.0, limit_s: float = 45.0, stuck_s: float = 10.0,
                max_minutes: float = 30.0, note: Callable[[str], None] = lambda m: None) -> dict:
    """Demonstrations on each map (``tasks`` x ``repeats`` runs, ``limit_s`` game seconds a
    goal); writes the demos and ``demonstrations.json`` into ``out``; returns the summary.
    Raises ValueError (a map without enough reachable items) and MapError (a bad BSP)."""
    out.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    deadline = start + max_minutes * 60.0
    plans = [load_map(b) for b in bsps]
    drawn = [draw_tasks(np.random.default_rng([seed, p.key]), p, tasks, repeats) for p in plans]
    rows, per_map = [], {}
    for plan, ts in zip(plans, drawn):
        t0 = time.monotonic()
        got = demonstrate_map(plan, out, ts, repeats, seed=seed, timescale=timescale,
                              limit_s=limit_s, stuck_s=stuck_s, deadline=deadline, note=note)
        per_map[plan.name] = {**summarize(got), "wall_s": round(time.monotonic() - t0, 1),
                              "items": len(plan.items), "candidates": len(plan.candidates),
                              "excluded": plan.excluded or {}}
        rows += got
    summary = {"source": SOURCE, "note": f"{SOURCE} demos are {STAND_IN}",
               "seed": seed, "tasks": tasks, "repeats": repeats, "timescale": timescale,
               **summarize(rows), "wall_s": round(time.monotonic() - start, 1), "maps": per_map}
    (out / "demonstrations.json").write_text(json.dumps({**summary, "runs": rows}, indent=1))
    return summary
