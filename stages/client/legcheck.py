"""The real server checks how the demonstrator makes a move: one route leg, with its run-up.

``navcheck`` walks an edge the way the graph checked it (from a standstill on
its start); the demonstrator's :class:`~stages.client.humanlike.HumanLike`
comes at it running, from the node before, and decides itself where to take
off, when to press up and where to face. :func:`run_leg` puts the player on
a node before the move (``teleport`` cheat), gives HumanLike a route of just
``before -> start -> end`` and lets it drive until it stands on the end (within
``ARRIVE_QU``, ``ARRIVE_Z_QU`` in height), gives up, or runs out of frames.

    >>> legs = check_legs(Path("../shared/maps/terminal.bsp"), plan, kind="jump")  # doctest: +SKIP
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .bot import Goal
from .humanlike import HumanLike, HumanParams
from .navcheck import ARRIVE_QU, ARRIVE_Z_QU, place, segment_miss
from .navigate import Navigator

LEG_FRAMES = 60  # 6 s of game time: a run-up, the move and a retry or two
CALM = HumanParams(pause_per_s=0.0, start_s=(0.0, 0.0), run_share=1.0)


@dataclass
class LegRun:
    """One leg made in game."""

    edge: tuple[int, int]
    kind: str
    placed: bool
    reached: bool
    frames: int
    miss_qu: float  # closest horizontal approach to the end
    failures: list[dict] = field(default_factory=list)
    path: list[tuple] = field(default_factory=list)  # per frame: x, y, z, on ground, up, yaw


def run_up_node(nav: Navigator, a: int, b: int) -> int | None:
    """The node with a walk into ``a`` most in line with the move ``a -> b`` (the run-up)."""
    into = [(u, v) for (u, v), k in nav.moves().items() if v == a and k in ("walk", "step")]
    if not into:
        return None
    way = nav.xyz[b, :2] - nav.xyz[a, :2]
    way = way / max(float(np.hypot(*way)), 1e-6)
    score = [float((nav.xyz[a, :2] - nav.xyz[u, :2]) @ way) for u, _ in into]
    return into[int(np.argmax(score))][0]


def run_leg(player, nav: Navigator, a: int, b: int, rng: np.random.Generator,
            ladders: np.ndarray | None = None, frames: int = LEG_FRAMES, clear=None,
            climb_at=None, liquid=None) -> LegRun:
    """Put the player on the run-up node before ``a`` and let HumanLike make ``a -> b``."""
    pre = run_up_node(nav, a, b)
    nodes = [a, b] if pre is None else [pre, a, b]
    return run_route(player, nav, nodes, rng, ladders, frames, clear, climb_at, liquid)


def run_route(player, nav: Navigator, nodes: list[int], rng: np.random.Generator,
              ladders: np.ndarray | None = None, frames: int = LEG_FRAMES, clear=None,
              climb_at=None, liquid=None) -> LegRun:
    """Put the player on ``nodes[0]`` and let HumanLike follow the graph's moves along
    ``nodes`` (a route the task bot takes: e.g. a jump onto a step, then off it onto a
    ledge); the result is for the last move."""
    pts = nav.xyz[nodes]
    kind = nav.kind_of(nodes[-2], nodes[-1])
    me, placed = place(player, pts[0])
    kinds = ["walk"] + [nav.kind_of(u, v) for u, v in zip(nodes, nodes[1:])]
    leg = Navigator(pts, np.arange(len(pts) - 1), np.arange(1, len(pts)),
                    np.linalg.norm(np.diff(pts, axis=0), axis=1), kinds[1:])
    h = HumanLike(leg, rng, [], CALM, ladders=ladders, clear=clear, climb_at=climb_at,
                  liquid=liquid)
    h.reset([Goal("leg end", tuple(pts[-1]))])
    pos, best = me.origin.copy(), float(np.hypot(*(me.origin[:2] - pts[-1][:2])))
    path: list[tuple] = []
    edge = (int(nodes[-2]), int(nodes[-1]))
    for i in range(frames):
        h.observe(me)
        cmd = h.command()
        player._send(cmd.pitch, cmd.yaw, cmd.forward, cmd.side, cmd.up, split=cmd.split)
        path.append((*np.round(me.origin, 1).tolist(), me.on_ground, cmd.up, round(cmd.yaw)))
        me = player._frame()
        miss, dz = segment_miss(pos, me.origin, pts[-1])
        best, pos = min(best, miss), me.origin.copy()
        if miss <= ARRIVE_QU and abs(dz) <= ARRIVE_Z_QU and me.on_ground:
            return LegRun(edge, kind, placed, True, i + 1, miss, h.failures, path)
        if not me.alive:
            break
    return LegRun(edge, kind, placed, False, frames, best, h.failures, path)


@contextmanager
def _player(plan, timescale: float):
    """A player alive on a fresh local q2ded of ``plan``'s map (cheats on, for teleports)."""
    from .connection import Connection
    from .play import Player
    from .server import LocalServer

    with LocalServer(plan.bsp, timescale=timescale, cvars={"cheats": "1"}) as srv, \
            Connection("127.0.0.1", srv.port, name="legcheck") as conn:
        conn.connect()
        player = Player(conn, bot=None)
        player.wait_alive()
        yield player


def check_legs(plan, kind: str, n: int = 20, seed: int = 0, *, timescale: float = 10.0,
               min_rise_qu: float = -1e9, legs: list[tuple[int, int]] | None = None
               ) -> list[LegRun]:
    """``n`` sampled legs of ``kind`` (rising at least ``min_rise_qu``) of a demonstrator
    map plan (``demonstrator.load_map``), or the given ``legs``, made on a local q2ded."""
    nav, given = plan.nav, legs
    legs = sorted((u, v) for (u, v), k in nav.moves().items()
                  if k == kind and nav.xyz[v, 2] - nav.xyz[u, 2] >= min_rise_qu)
    rng = np.random.default_rng(seed)
    pick = [legs[i] for i in np.sort(rng.choice(len(legs), min(n, len(legs)), replace=False))]
    pick = pick if given is None else given
    runs = []
    with _player(plan, timescale) as player:
        for j, (a, b) in enumerate(pick):
            if not player.me.alive:
                player.wait_alive()
            runs.append(run_leg(player, nav, a, b, np.random.default_rng([seed, j]),
                                plan.ladders, clear=plan.clear,
                                climb_at=getattr(plan, "climb_at", None),
                                liquid=getattr(plan, "liquid", None)))
    return runs


def check_routes(plan, routes: list[list[int]], tries: int, seed: int = 0, *,
                 timescale: float = 10.0) -> list[LegRun]:
    """Each of ``routes`` (node lists, :func:`run_route`) ``tries`` times on a local q2ded,
    after one route not counted (a fresh server's first teleported run did not move)."""
    runs = []
    with _player(plan, timescale) as player:
        run_route(player, plan.nav, routes[0], np.random.default_rng([seed, 99]), plan.ladders,
                  clear=plan.clear)
        for j in range(tries):
            for nodes in routes:
                if not player.me.alive:
                    player.wait_alive()
                runs.append(run_route(player, plan.nav, nodes, np.random.default_rng([seed, j]),
                                      plan.ladders, clear=plan.clear,
                                      climb_at=getattr(plan, "climb_at", None),
                                      liquid=getattr(plan, "liquid", None)))
    return runs
