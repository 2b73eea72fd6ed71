"""The client against a real q2ded on loopback (`make q2ded`): connect, move, pick up, record,
lose the server, lose packets. Each test runs a few seconds of game time at timescale 5."""

from __future__ import annotations

import math
import random
import socket
import threading

import numpy as np
import pytest

from stages.client.bot import perceive
from stages.client.mappoints import read_bsp
from stages.client.connection import ClientError, Connection
from stages.client.play import Player
from stages.client.server import LocalServer
from stages.client.table1 import spawn_index
from stages.client.usercmd import UserCmd, encode_move
from stages.demo.reader import read_demo

TIMESCALE = 5.0

# Straight walks that reach an item on terminal: spawn point (entity-lump order) -> item (class,
# x, y of its entity). Found by walking from every spawn towards its two nearest items; the
# other walks hit walls.
WALKS = {2: ("weapon_chaingun", -640, -704), 7: ("ammo_grenades", -584, -1504),
         1: ("ammo_rockets", -296, -528)}


@pytest.fixture
def terminal(q2ded, maps_dir):
    return maps_dir / "terminal.bsp"


@pytest.fixture
def server(terminal):
    with LocalServer(terminal, timescale=TIMESCALE) as srv:
        yield srv
    assert not srv.running


def _walk(conn: Connection, me, yaw: float, frames: int, *, checksum_ok: bool = True):
    for _ in range(frames):
        cmd = UserCmd.make(100, 0.0, yaw, me.delta_angles, forward=300)
        if checksum_ok:
            conn.move(cmd)
        else:  # the same move with its checksum byte flipped: the server must ignore it
            conn.cmds = conn.cmds[1:] + [cmd]
            data = bytearray(encode_move(conn.cmds, conn.last_valid, conn.chan.next_sequence))
            data[1] ^= 0xFF
            conn._send(conn.chan.transmit(bytes(data)))
        me = perceive(conn.next_frame(), conn.cols.configstrings)
    return me


def test_connect_spawn_move_and_the_checksum_matters(server):
    with Connection("127.0.0.1", server.port, name="mover") as conn:
        conn.connect()
        assert conn.cols.configstrings[33] == "maps/terminal.bsp" and conn.baselines
        me = perceive(conn.next_frame(), conn.cols.configstrings)
        assert me.alive and me.health == 100
        start = me.origin.copy()
        me = _walk(conn, me, me.yaw, 15, checksum_ok=False)
        assert np.hypot(*(me.origin - start)[:2]) < 1.0  # dropped silently: not a step
        me = _walk(conn, me, me.yaw, 15)
        assert np.hypot(*(me.origin - start)[:2]) > 100.0  # 1.5 s of running (300 qu/s)


def _respawn_until(player: Player, spawns, wanted: set[int]) -> int:
    for _ in range(20):
        sp = spawn_index(spawns, player.me.origin)
        if sp in wanted:
            return sp
        player.respawn()
    pytest.fail(f"20 respawns without landing on spawn points {sorted(wanted)}")


def test_scripted_walk_onto_an_item_picks_it_up_and_the_demo_ingests(server, terminal, tmp_path):
    spawns, its = read_bsp(terminal)
    with Connection("127.0.0.1", server.port, name="walker") as conn:
        conn.connect()
        player = Player(conn, bot=None)
        player.wait_alive()
        sp = _respawn_until(player, spawns, set(WALKS))
        cls, x, y = WALKS[sp]
        item = next(e for e in its if (e.classname, e.x, e.y) == (cls, x, y))
        conn.record(tmp_path / "walk.dm2")
        conn.take_events()
        seen, picked = {}, None
        me = player.me
        for i in range(60):
            d = np.asarray(item.origin) - me.origin
            conn.move(UserCmd.make(100, 0.0, math.degrees(math.atan2(d[1], d[0])), me.delta_angles,
                                   forward=300, up=200 if i % 10 < 2 else 0))  # hop over sills
            me = perceive(conn.next_frame(), conn.cols.configstrings)
            seen[me.serverframe] = me.origin.copy()
            got = [f["item"] for _, kind, f in conn.take_events() if kind == "pickup"]
            if got:
                picked = (got[0], math.dist(item.origin, me.origin))
                break
        conn.stop_recording(clean=True)
    assert picked is not None, f"no pickup walking from spawn {sp} to {item}"
    assert picked[0] == item.pickup and picked[1] < 64.0
    t = read_demo(tmp_path / "walk.dm2")
    assert t["demos"]["status"][0].as_py() == "ok" and t["demos"]["map"][0].as_py() == "terminal"
    frames = t["frames"]
    got = dict(zip(frames["frame"].to_pylist(), np.stack(
        [frames[c].to_numpy() for c in ("origin_x", "origin_y", "origin_z")], axis=1)))
    common = sorted(set(got) & set(seen))
    assert len(common) >= len(seen) - 2  # the bot's own frames, from its first full frame on
    assert max(np.abs(got[f] - seen[f]).max() for f in common) < 0.2
    ev = t["events"]
    pickups = [i for k, i in zip(ev["kind"].to_pylist(), ev["item"].to_pylist()) if k == "pickup"]
    assert pickups == [item.pickup]


def test_a_server_killed_mid_game_is_a_clear_error_and_a_partial_demo(server, tmp_path):
    conn = Connection("127.0.0.1", server.port, name="victim", timeout_s=2.0)
    conn.connect()
    conn.record(tmp_path / "cut.dm2")
    me = perceive(conn.next_frame(), conn.cols.configstrings)
    me = _walk(conn, me, me.yaw, 10)
    server.kill()
    with pytest.raises(ClientError, match="no frame from 127.0.0.1:.* for 2 s|no server is running"):
        _walk(conn, me, me.yaw, 50)
    conn.close(clean=False)
    t = read_demo(tmp_path / "cut.dm2")
    assert t["demos"]["status"][0].as_py() == "partial" and t["frames"].num_rows >= 8


class LossyRelay:
    """UDP relay client <-> server dropping and duplicating datagrams both ways (seeded)."""

    def __init__(self, server_port: int, drop: float, dup: float, seed: int = 0) -> None:
        self.rng = random.Random(seed)
        self.drop, self.dup = drop, dup
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.server = ("127.0.0.1", server_port)
        self.client = None
        self.dropped = self.duplicated = self.passed = 0
        self.stop = False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop:
            try:
                data, addr = self.sock.recvfrom(4096)
            except OSError:
                continue
            if addr != self.server:
                self.client = addr
            to = self.client if addr == self.server else self.server
            if to is None:
                continue
            oob = data.startswith(b"\xff\xff\xff\xff")  # the handshake retries by itself
            r = self.rng.random()
            if not oob and r < self.drop:
                self.dropped += 1
                continue
            copies = 2 if not oob and r > 1 - self.dup else 1
            self.duplicated += copies - 1
            for _ in range(copies):
                self.sock.sendto(data, to)
            self.passed += 1

    def close(self) -> None:
        self.stop = True
        self.thread.join()
        self.sock.close()


def test_the_netchan_survives_dropped_and_duplicated_packets(server):
    relay = LossyRelay(server.port, drop=0.2, dup=0.15, seed=1)
    try:
        with Connection("127.0.0.1", relay.port, name="lossy", connect_timeout_s=40) as conn:
            conn.connect()  # configstrings, baselines, begin: the reliable stream got through
            assert conn.cols.configstrings[33] == "maps/terminal.bsp"
            me = perceive(conn.next_frame(), conn.cols.configstrings)
            start = me.origin.copy()
            me = _walk(conn, me, me.yaw, 30)
            assert np.hypot(*(me.origin - start)[:2]) > 100.0
            player = Player(conn, bot=None)
            player.me = me
            player.respawn()  # 'kill' on the reliable stream, through the loss
            assert player.me.alive
            assert conn.chan.dropped > 0 and conn.chan.stale > 0
    finally:
        relay.close()
    assert relay.dropped > 10 and relay.duplicated > 5
