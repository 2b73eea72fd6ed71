"""Player.live's end rules on a scripted path (no server): a life is stuck only when the last
``stuck_s`` of its path fit in a ``STUCK_BOX_QU`` cube, so a climb up a ladder is not."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from stages.client.bot import BotLog, Command, Goal
from stages.client.play import FRAME_TIME_S, STUCK_BOX_QU, Player

from test_bot import _me


class _Scripted(Player):
    """A player whose frames follow ``path(frame)`` (x, y, z): no connection, no pickups."""

    def __init__(self, path) -> None:
        bot = SimpleNamespace(log=BotLog(), goals=[], reset=lambda goals: None,
                              observe=lambda me: None, command=lambda: Command(0.0, 0.0),
                              picked=lambda name: None)
        super().__init__(conn=None, bot=bot)
        self.path, self.n = path, 0

    def _frame(self):
        self.n += 1
        x, y, z = self.path(self.n)
        self.me = _me(x, y, 0.0, frame=self.n, z=z)
        return self.me

    def _send(self, *args, **kwargs) -> None:
        pass

    def _pickups(self, life, t) -> list[str]:
        return []


def test_a_life_is_stuck_in_a_cube_not_while_it_climbs_a_ladder():
    far = Goal("Shells", (5000.0, 0.0, 0.0))
    still = _Scripted(lambda n: (100.0 + (n % 3), 0.0, 24.0)).live([far], 30.0, stuck_s=10.0)
    assert still.ended == "stuck" and abs(still.time_s - 10.0) <= 2 * FRAME_TIME_S
    rate = 6.0  # qu a frame up a ladder: 60 qu/s, as pmove climbs
    assert 10.0 / FRAME_TIME_S * rate > STUCK_BOX_QU  # 10 s of it leave the cube
    climb = _Scripted(lambda n: (1112.0, -524.0, 24.0 + rate * n)).live([far], 30.0,
                                                                       stuck_s=10.0)
    assert climb.ended == "time limit"
