"""The real server checks the navigation graph: a client walks sampled edges.

For each sampled edge (seeded, of the spawns' component) the client is put on
the edge's start with yquake2's ``teleport x y z`` cheat (the server runs with
``cheats 1``; the game adds 10 qu and holds the player 160 ms), waits until it
stands, then makes the edge's move towards its end: run (``WALK_SPEED``; a
jump at the take-off speed its arc was checked with, ``navmoves.jump_speed``
(pmove keeps it in the air), with the jump pressed on the second frame, sent as
``JUMP_SPLIT`` shorter usercmds a frame as the graph's jumps assume; a ladder
with up pressed, as pmove climbs (a swim too, up to the bank's wall); in water
above the end, down pressed (``SINK``: a swimmer holding a move does not sink);
a door or a teleporter walked into, with more frames for the door's swing or the fall), aiming
at the end every frame. The edge is
done when the player passes within ``ARRIVE_QU`` of its end (horizontally,
and ``ARRIVE_Z_QU`` in height) before ``edge frames`` run out. The share done
is the edge success rate.

    >>> runs = check_edges(Path("../shared/maps/terminal.bsp"), graph, n=200)  # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..maps.navgraph import NavGraph
from ..maps.navmoves import DOOR, DROP, JUMP, KINDS, LADDER, SWIM, TELEPORT, jump_speed
from .bot import JUMP_SPLIT
from .connection import Connection
from .play import Player
from .server import LocalServer

WALK_SPEED = 150.0  # qu/s: a 32-qu edge in ~2 frames, so passing its end is seen
RUN_SPEED = 300.0
ARRIVE_QU = 12.0
ARRIVE_Z_QU = 12.0
SETTLE_FRAMES = 4
RUN_UP_S = 0.0625  # the frame before a jump's: four 25-ms commands reach the speed at 1/4, 1/2..
START_QU = 4.0  # a teleport that leaves the player farther than this from the start is void
SINK = -200.0  # usercmd upmove: in water above the edge's end, swim down to it


@dataclass(frozen=True)
class EdgeRun:
    """One edge walked in game."""

    edge: int
    kind: str
    reached: bool
    placed: bool        # the teleport put the player on the start
    frames: int
    miss_qu: float      # closest horizontal approach to the end


def sample_edges(graph: NavGraph, n: int, seed: int = 0, home: int = 0) -> np.ndarray:
    """``n`` edge indices of component ``home`` (both ends), drawn without replacement."""
    comp = graph.component
    inside = np.flatnonzero((comp[graph.src] == home) & (comp[graph.dst] == home))
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(inside, size=min(n, len(inside)), replace=False))


def segment_miss(p: np.ndarray, q: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """Closest horizontal approach of the step p -> q to target, and the height there."""
    d = q[:2] - p[:2]
    t = 0.0 if not d.any() else float(np.clip((target[:2] - p[:2]) @ d / (d @ d), 0.0, 1.0))
    at = p + t * (q - p)
    return float(np.hypot(*(at[:2] - target[:2]))), float(at[2] - target[2])


def place(player: Player, xyz: np.ndarray):
    """Teleport the player (``teleport`` cheat) onto the node at ``xyz`` and let it settle:
    its last perception, and whether it stands within ``START_QU`` of the node."""
    player.conn.stringcmd(f"teleport {xyz[0]:.3f} {xyz[1]:.3f} {xyz[2] - 10.0:.3f}")
    for _ in range(SETTLE_FRAMES):
        me = player.idle()
    off = me.origin - xyz
    return me, bool(np.hypot(off[0], off[1]) <= START_QU and abs(off[2]) <= START_QU)


def walk_edge(player: Player, a: np.ndarray, b: np.ndarray, kind: int, edge: int = -1,
              liquid=None) -> EdgeRun:
    """Teleport onto ``a`` and make the move of ``kind`` towards ``b``; ``liquid``: origin ->
    whether the player swims there (``swim.in_water``), for the swim down to an end under
    water. Urbanjungle's drops into the deep pool at (1984, 1952) end on its floor, 152 qu
    under the surface; walked at, the player floated at the top (3 of the 10 edges its
    200-edge sample failed, world 5)."""
    me, placed = place(player, a)
    speed = WALK_SPEED
    if kind == JUMP:  # the take-off speed the graph checked the arc with (pmove keeps it)
        speed = max(jump_speed(float(np.hypot(*(b - a)[:2])), float(b[2] - a[2]), RUN_UP_S), 60.0)
    length = float(np.linalg.norm(b - a))
    # a door takes its swing to open (90 degrees at 90/s on city), a teleport a fall
    slow = (LADDER, DROP, DOOR, TELEPORT, SWIM)
    frames = int(math.ceil(min(length, 96.0) / (speed * 0.1))) + (30 if kind in slow else 12)
    best = float(np.hypot(*(me.origin[:2] - b[:2])))
    pos = me.origin.copy()
    for i in range(frames):
        d = b - pos
        yaw = math.degrees(math.atan2(d[1], d[0]))
        up = 0.0
        if kind == JUMP and i == 1:
            up = 400.0
        elif kind in (LADDER, SWIM):  # a swim rises to the surface; pmove jumps it out
            up = 200.0 if b[2] > pos[2] + 8 else 0.0
        if up == 0.0 and liquid is not None and b[2] < pos[2] - ARRIVE_Z_QU and liquid(pos):
            up = SINK
        player._send(0.0, yaw, forward=speed, up=up, split=JUMP_SPLIT if kind == JUMP else 1)
        me = player._frame()
        miss, dz = segment_miss(pos, me.origin, b)
        best = min(best, miss)
        pos = me.origin.copy()
        if miss <= ARRIVE_QU and abs(dz) <= ARRIVE_Z_QU:
            return EdgeRun(edge, KINDS[kind], True, placed, i + 1, miss)
        if not me.alive:
            break
    return EdgeRun(edge, KINDS[kind], False, placed, frames, best)


def check_edges(bsp: Path, graph: NavGraph, n: int = 200, seed: int = 0, *,
                timescale: float = 10.0, liquid=None) -> list[EdgeRun]:
    """Walk ``n`` sampled edges of ``graph`` on a local q2ded running ``bsp`` (``liquid``: as
    :func:`walk_edge`'s)."""
    picked = sample_edges(graph, n, seed)
    runs: list[EdgeRun] = []
    with LocalServer(bsp, timescale=timescale, cvars={"cheats": "1"}) as srv, \
            Connection("127.0.0.1", srv.port, name="navcheck") as conn:
        conn.connect()
        player = Player(conn, bot=None)
        player.wait_alive()
        for e in picked:
            if not player.me.alive:
                player.wait_alive()
            runs.append(walk_edge(player, graph.xyz[graph.src[e]], graph.xyz[graph.dst[e]],
                                  int(graph.kind[e]), int(e), liquid))
    return runs


def success_rate(runs: list[EdgeRun]) -> float:
    """Share of the edges walked from a good start that reached their end."""
    placed = [r for r in runs if r.placed]
    return sum(r.reached for r in placed) / len(placed) if placed else float("nan")
