"""Lives of a bot on a server: run one life towards goals, die, respawn, record.

:class:`Player` couples a :class:`~stages.client.connection.Connection` with a
:class:`~stages.client.bot.Bot`. One command goes out per server frame
received (msec = the frames' game time), so the player moves by game time
whatever the server's speed. :meth:`Player.live` plays one life from the
current spawn: the bot follows its model until every goal item is picked up
in order (``solved``), it is stuck (the last ``stuck_s`` of its path fit in a
``STUCK_BOX_QU`` cube: a climb up a ladder is no standstill), ``limit_s`` of game time passed, or it died; each life
can be recorded as its own ``.dm2``. :meth:`Player.respawn` ends a life with
the ``kill`` command (a baseq2 server ignores it during the first 5 s of a
life, so it is repeated) and presses attack until the player lives again.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..demo.netprotocol import Button
from ..demo.protocol import FRAME_TIME_S
from .bot import Bot, BotLog, Goal, Perception, perceive
from .connection import ClientError, Connection
from .usercmd import UserCmd

MSEC = int(FRAME_TIME_S * 1000)
STUCK_BOX_QU = 64.0
GOAL_RADIUS_QU = 128.0  # a pickup of the goal's name this close to the goal item is the goal
RESPAWN_TIMEOUT_S = 15.0
KILL_RETRY_S = 1.0


@dataclass
class Life:
    """One life of the bot (one arena run)."""

    spawn: np.ndarray
    start_frame: int
    solved: bool = False
    goals_reached: int = 0
    time_s: float = 0.0
    frames: int = 0
    moves: int = 0
    ended: str = ""  # solved | stuck | time limit | died
    pickups: list[tuple[float, str, float, float, float]] = field(default_factory=list)
    path: list[tuple[float, float, float, float, float, float]] = field(default_factory=list)
    log: BotLog = field(default_factory=BotLog)
    demo: str | None = None


class Player:
    """A bot connected to a server (see the module docstring)."""

    def __init__(self, conn: Connection, bot: Bot) -> None:
        self.conn = conn
        self.bot = bot
        self.me: Perception | None = None

    # -- one frame --------------------------------------------------------------------
    def _frame(self) -> Perception:
        f = self.conn.next_frame()
        self.me = perceive(f, self.conn.cols.configstrings)
        return self.me

    def _send(self, pitch: float, yaw: float, forward=0.0, side=0.0, up=0.0, buttons=0,
              split: int = 1) -> None:
        """One frame's usercmd, or ``split`` shorter ones (pmove then integrates a jump
        finely enough to reach the ledges the navigation graph's jumps assume)."""
        for _ in range(max(1, split)):
            self.conn.move(UserCmd.make(MSEC // max(1, split), pitch, yaw, self.me.delta_angles,
                                        forward, side, up, buttons))

    def idle(self, buttons: int = 0) -> Perception:
        me = self._frame()
        self._send(me.pitch, me.yaw, buttons=buttons)
        return me

    # -- lives ------------------------------------------------------------------------
    def wait_alive(self) -> Perception:
        """Frames until the player is alive (pressing attack while dead)."""
        frames = int(RESPAWN_TIMEOUT_S / FRAME_TIME_S)
        for i in range(frames):
            dead = self.me is None or not self.me.alive
            me = self.idle(Button.ATTACK if dead and i % 2 else 0)
            if me.alive:
                return me
        raise ClientError(f"the player did not respawn within {RESPAWN_TIMEOUT_S:g} s of game time")

    def respawn(self) -> Perception:
        """End this life (``kill``, repeated while the server ignores it) and start the next."""
        frames = int(RESPAWN_TIMEOUT_S / FRAME_TIME_S)
        every = int(KILL_RETRY_S / FRAME_TIME_S)
        for i in range(frames):
            if self.me is not None and not self.me.alive:
                break
            if i % every == 0:
                self.conn.stringcmd("kill")
            self.idle()
        else:
            raise ClientError(f"the server ignored 'kill' for {RESPAWN_TIMEOUT_S:g} s of game time")
        return self.wait_alive()

    def live(self, goals: list[Goal], limit_s: float, stuck_s: float | None = 10.0,
             record: str | Path | None = None) -> Life:
        """Play one life from the current spawn (see the module docstring).

        ``stuck_s`` None: never end a life for being stuck; ``record``: this life's
        own demo (a recording the caller started goes on).
        """
        me = self.me if self.me is not None and self.me.alive else self.wait_alive()
        if record is not None:
            self.conn.record(record)
        life = Life(spawn=me.origin.copy(), start_frame=me.serverframe,
                    demo=str(record) if record else None)
        self.bot.reset(goals)
        recent: deque | None = deque(maxlen=max(int(stuck_s / FRAME_TIME_S), 2)) if stuck_s else None
        try:
            self._loop(life, goals, limit_s, recent)
        finally:
            life.log = self.bot.log
            if record is not None:
                self.conn.stop_recording(clean=True)
        return life

    def _loop(self, life: Life, goals: list[Goal], limit_s: float, recent: deque | None) -> None:
        left = list(goals)
        while True:
            me = self._frame()
            t = (me.serverframe - life.start_frame) * FRAME_TIME_S
            life.frames += 1
            life.path.append((t, *me.origin, me.yaw, me.pitch))
            for name in self._pickups(life, t):
                self.bot.picked(name)
                if left and name == left[0].name and \
                        np.linalg.norm(me.origin - np.asarray(left[0].origin)) < GOAL_RADIUS_QU:
                    left.pop(0)
                    life.goals_reached += 1
                    self.bot.goals = list(left)
            if goals and not left:
                life.solved, life.ended, life.time_s = True, "solved", t
                return
            if not me.alive:
                life.ended, life.time_s = "died", t
                return
            if t >= limit_s:
                life.ended, life.time_s = "time limit", t
                return
            if recent is not None:
                recent.append(me.origin.copy())  # in 3-d: city's ladders are 400 qu
                #   high, and a 10-s climb stood in a 64-qu box across (arena 18, a run ended
                #   stuck halfway up the one at (1112, -524))
            if recent is not None and len(recent) == recent.maxlen \
                    and np.ptp(np.array(recent), axis=0).max() < STUCK_BOX_QU:
                life.ended, life.time_s = "stuck", t
                return
            self.bot.observe(me)
            cmd = self.bot.command()
            self._send(cmd.pitch, cmd.yaw, cmd.forward, cmd.side, cmd.up, split=cmd.split)
            life.moves += 1

    def _pickups(self, life: Life, t: float) -> list[str]:
        names = []
        for _frame, kind, fields in self.conn.take_events():
            if kind == "pickup" and fields.get("item"):
                names.append(fields["item"])
                life.pickups.append((t, fields["item"], *self.me.origin))
        return names


def play_session(knowledge, host: str, port: int, *, name: str = "q2imitate", seconds: float = 60.0,
                 record: str | Path | None = None, bot_params=None) -> dict:
    """``pipeline play``: one bot on a server for ``seconds`` of game time, lives until then.

    Returns a summary (lives, pickups, frames, game seconds, and the ``knowledge`` it
    played with: its primitive, situation and state counts). Raises ClientError.
    """
    from .bot import BotParams

    with Connection(host, port, name=name) as conn:
        conn.connect()
        if record is not None:
            conn.record(record)
        player = Player(conn, Bot(knowledge, bot_params or BotParams()))
        start = player.wait_alive().serverframe
        lives, pickups, frames = 0, [], 0
        while True:
            left = seconds - (player.me.serverframe - start) * FRAME_TIME_S
            if left <= 0:
                break
            life = player.live([], left, stuck_s=None)
            lives, frames = lives + 1, frames + life.frames
            pickups += [p[1] for p in life.pickups]
            if life.ended == "died":
                player.wait_alive()
        return {"server": f"{host}:{port}", "lives": lives, "frames": frames,
                "game_s": round((player.me.serverframe - start) * FRAME_TIME_S, 1),
                "pickups": pickups, "record": str(record) if record else None,
                "knowledge": knowledge.counts()}
