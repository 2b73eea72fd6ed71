"""The box trace against the real server (`make q2ded`): a spawned player rests where a trace
down from its spawn point lands, and a player running at a wall stops where a trace along
its path stops. Terminal, timescale 5; about a minute of real time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stages.client.bot import perceive
from stages.client.connection import Connection
from stages.client.mappoints import read_bsp
from stages.client.play import Player
from stages.client.server import LocalServer
from stages.client.table1 import spawn_index
from stages.client.usercmd import UserCmd
from stages.maps.bsp import open_bsp
from stages.maps.collision import box_trace, load_hull
from stages.maps.navgraph import standing

TIMESCALE = 5.0
SNAP_QU = 0.125  # the server snaps the player to 1/8 qu (and sends origins so)
WALL_QU = 0.5


def _settle(player: Player, frames: int = 10):
    for _ in range(frames):
        me = player.idle()
    return me


def _clean_wall(hull, origin: np.ndarray, yaw_deg: float, reach: float = 1200.0):
    """Where a run along ``yaw`` from the spawn pad stops, when the wall is met square and the
    floor off the pad is flat all the way (else None)."""
    d = np.array([math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg)), 0.0])
    t = box_trace(hull, origin, origin + reach * d)
    if t.fraction[0] == 1 or t.normal[0] @ -d < 0.97 or abs(t.normal[0, 2]) > 0.01:
        return None
    run = np.linalg.norm(t.endpos[0] - origin)
    if run < 128:
        return None
    along = origin + np.arange(64, run, 16)[:, None] * d  # off the 64-qu pad
    floor = box_trace(hull, along, along - [0, 0, 12])
    if (floor.fraction == 1).any() or (floor.normal[:, 2] < 0.99).any() or np.ptp(
            floor.endpos[:, 2]) > 0:
        return None  # a gap, a stair or a slope on the way: not a clean stop
    return np.array([*t.endpos[0, :2], floor.endpos[-1, 2]])


@pytest.mark.slow
@pytest.mark.maps
def test_spawns_land_and_walls_stop_where_the_traces_say(q2ded, maps_dir):
    bsp_path = maps_dir / "terminal.bsp"
    hull = load_hull(open_bsp(bsp_path.read_bytes(), "terminal"))
    spawns, _ = read_bsp(bsp_path)
    want = standing(hull, np.array([s.origin for s in spawns]))
    landed, walls = {}, []
    with LocalServer(bsp_path, timescale=TIMESCALE) as srv, \
            Connection("127.0.0.1", srv.port, name="tracer") as conn:
        conn.connect()
        player = Player(conn, bot=None)
        player.wait_alive()
        for _ in range(14):
            me = _settle(player)
            sp = spawn_index(spawns, me.origin)
            assert sp >= 0, me.origin
            landed.setdefault(sp, me.origin.copy())
            stop = next((s for yaw in range(0, 360, 15)
                         if (s := _clean_wall(hull, me.origin, yaw)) is not None), None)
            if stop is not None and len(walls) < 6:
                d = stop - me.origin
                yaw = math.degrees(math.atan2(d[1], d[0]))
                for _ in range(int(np.linalg.norm(d) / 30) + 15):
                    conn.move(UserCmd.make(100, 0.0, yaw, me.delta_angles, forward=300))
                    me = perceive(conn.next_frame(), conn.cols.configstrings)
                walls.append((stop, me.origin.copy()))
            player.respawn()
    assert len(landed) >= 4 and len(walls) >= 3
    for sp, got in landed.items():
        np.testing.assert_allclose(got, want[sp], atol=SNAP_QU, err_msg=f"spawn {sp}")
    for stop, got in walls:
        assert np.linalg.norm(got - stop) <= WALL_QU, (stop, got)
