"""The client's parsing, recording and hardening, fed real server messages without a server.

A client recording (.dm2) holds exactly the netchan payloads a client received,
so the blocks of a real demo replay a real server's stream: the connection parses
them with the demo decoder's parsers, and its recorder must write a demo that
ingest reads back to the same frames. Hostile input (malformed messages, fake
servers on UDP) must end in one ClientError, within the deadline.
"""

from __future__ import annotations

import random
import socket
import threading
import time

import polars as pl
import pytest

from stages.client.connection import ClientError, Connection
from stages.client.netchan import Netchan
from stages.demo.dm2 import iter_blocks
from stages.demo.protocol import Svc
from stages.demo.reader import decode_bytes, read_demo

DEMO = "aqtion-jumping-guide.dm2"


def _offline() -> Connection:
    c = Connection("127.0.0.1", 9, name="test")
    c.chan = Netchan(0)
    return c


def test_replayed_stream_records_a_demo_that_ingests_like_the_original(corpus_dir, tmp_path):
    buf = (corpus_dir / DEMO).read_bytes()
    payloads = [buf[a:b] for a, b in iter_blocks(buf)]
    scout = _offline()
    for first_frame, p in enumerate(payloads):  # the payload that brings the first frame
        scout._parse(p)
        if scout.frame is not None:
            break
    c = _offline()
    for p in payloads[:first_frame]:
        c._parse(p)
    assert c.serverdata and c.state.playernum >= 0  # (this recording holds no baselines)
    c.record(tmp_path / "replay.dm2")
    for p in payloads[first_frame:]:
        c._parse(p)
        c.recorder.message(p)
    assert c.frame is not None and c.last_valid == c.frame.serverframe
    c.stop_recording(clean=True)
    mine, orig = read_demo(tmp_path / "replay.dm2"), decode_bytes(buf)
    assert mine["demos"]["status"][0].as_py() == "ok"
    cols = [n for n in orig["frames"].column_names if n != "demo_id"]
    a = pl.from_arrow(mine["frames"].select(cols))
    b = pl.from_arrow(orig["frames"].select(cols))
    assert a.height == b.height == 2109 and a.equals(b)
    assert mine["demos"]["map"][0].as_py() == "terminal"


def test_a_demo_cut_short_ingests_as_partial(corpus_dir, tmp_path):
    buf = (corpus_dir / DEMO).read_bytes()
    payloads = [buf[a:b] for a, b in iter_blocks(buf)]
    c = _offline()
    c._parse(payloads[0])
    c.record(tmp_path / "cut.dm2")
    for p in payloads[1:300]:
        c._parse(p)
        c.recorder.message(p)
    c.stop_recording(clean=False)  # what a lost connection leaves
    t = read_demo(tmp_path / "cut.dm2")
    assert t["demos"]["status"][0].as_py() == "partial"
    assert "end-of-demo marker" in t["errors"]["message"][0].as_py()
    assert t["frames"].num_rows > 100


@pytest.mark.parametrize("payload, match", [
    (b"\x55", "unknown server message 85 .*at byte 0"),
    (b"\x14\x01\x00", "read of 4 bytes past end of message"),
    (bytes([Svc.CONFIGSTRING]) + (5000).to_bytes(2, "little") + b"x\x00", "configstring index 5000"),
    (bytes([Svc.DISCONNECT]), "disconnected us"),
    (bytes([Svc.STUFFTEXT]) + b"reconnect\n\x00", "changes the map"),
    (bytes([Svc.PRINT, 2]) + b"no terminator", "unterminated string"),
])
def test_malformed_server_messages_are_one_clear_error(payload, match):
    with pytest.raises(ClientError, match=match):
        _offline()._parse(payload)


def test_stuffed_commands_are_answered_never_executed():
    c = _offline()
    c._parse(bytes([Svc.STUFFTEXT]) + b"cmd configstrings 7 0\nexec evil.cfg;quit\nprecache 7\n\x00")
    sent = bytes(c.chan.pending)
    assert b"configstrings 7 0\x00" in sent and b"begin 7\x00" in sent
    assert b"evil" not in sent and b"quit" not in sent and c.begun


class FakeServer:
    """A UDP socket on 127.0.0.1 answering each datagram with ``reply(data, n)``."""

    def __init__(self, reply):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.reply, self.n, self.stop = reply, 0, False
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop:
            try:
                data, addr = self.sock.recvfrom(2048)
            except OSError:
                continue
            self.n += 1
            for out in self.reply(data, self.n):
                self.sock.sendto(out, addr)

    def close(self):
        self.stop = True
        self.thread.join()
        self.sock.close()


OOB = b"\xff\xff\xff\xff"


def _handshake_then(garbage):
    def reply(data, n):
        if data.startswith(OOB + b"getchallenge"):
            return [OOB + b"challenge 42 p=34"]
        if data.startswith(OOB + b"connect"):
            return [OOB + b"client_connect"]
        return garbage(n)
    return reply


rng = random.Random(0)


@pytest.mark.parametrize("reply, match", [
    (lambda d, n: [], "no 'challenge'"),
    (lambda d, n: [OOB + b"challenge soon"], "malformed challenge"),
    (lambda d, n: [OOB + b"challenge 1"] if b"getchallenge" in d else [OOB + b"print\nServer is full.\n"],
     "refused the connection: Server is full"),
    (_handshake_then(lambda n: [bytes(rng.randrange(256) for _ in range(rng.randrange(8, 200)))]),
     "bad message|decode|sent no|at most"),
    (_handshake_then(lambda n: [b"\x01\x00\x00\x80\x00\x00\x00\x00" + bytes(1500)]), "at most 1400"),
    (_handshake_then(lambda n: []), "sent no the precache command|sent no"),
])
def test_hostile_or_silent_servers_end_in_a_clear_error_in_time(reply, match):
    srv = FakeServer(reply)
    try:
        t0 = time.monotonic()
        with pytest.raises(ClientError, match=match):
            Connection("127.0.0.1", srv.port, connect_timeout_s=2.0).connect()
        assert time.monotonic() - t0 < 10  # bounded by the deadline, never a hang
    finally:
        srv.close()


def test_nobody_listening_is_a_clear_error():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ClientError, match="no server is running there|no 'challenge'"):
        Connection("127.0.0.1", port, connect_timeout_s=1.5).connect()
