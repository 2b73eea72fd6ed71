"""A protocol-34 client connection: handshake, reliable stream, frames, timeouts.

    >>> with Connection("127.0.0.1", 27910, name="bot") as c:   # doctest: +SKIP
    ...     c.connect()                      # challenge, connect, new ... begin, first frame
    ...     frame = c.next_frame()           # blocks for the next server frame
    ...     c.move(UserCmd.make(100, 0, 90, frame.player_delta_angles(), forward=300))

The handshake (yquake2 ``cl_network.c``, ``sv_user.c``): out-of-band
``getchallenge`` -> ``challenge N``; ``connect 34 <qport> <N> "<userinfo>"``
-> ``client_connect``; then over the netchan the stringcmd ``new``, after
which the server stuffs ``cmd configstrings ...``, ``cmd baselines ...`` and
``precache N`` (every ``cmd X`` goes back as the stringcmd ``X``; ``precache N``
is answered ``begin N``). Nothing else a server stuffs is executed.

Every server payload is parsed by the demo decoder's own message parsers
(``stages.demo.messages``, frames through ``demo.state.Dm2State``): it is the same
protocol, so a hostile or broken server gets the same hardening as a bad
demo. Every receive has a deadline; every fault (a timeout, a refused port,
a malformed message with its byte offset, a disconnect) is one
:class:`ClientError` with a clear message, never a hang or a traceback.
"""

from __future__ import annotations

import os
import socket
import struct
import time
from pathlib import Path

from ..demo.bytereader import ByteReader, DemoError
from ..demo.columns import DemoColumns
from ..demo.delta import parse_entity_bits
from ..demo.state import Dm2State, Frame
from ..demo.messages import DISPATCH_LIST
from ..demo.netprotocol import (CMDS_PER_MOVE, MAX_PACKETLEN, OOB_HEADER, PORT_SERVER,
                                STUFF_FORWARD, STUFF_PRECACHE, STUFF_RECONNECT, Clc)
from ..demo.protocol import PROTOCOL_VERSION_DEFAULT, UPDATE_MASK, Svc
from .netchan import Netchan, NetchanError, out_of_band
from .recorder import Recorder
from .usercmd import NULL_CMD, UserCmd, encode_move

_I32 = struct.Struct("<i").unpack_from
HEARTBEAT_S = 0.1  # packets while connecting: each one may carry a resent reliable
RETRY_S = 1.0  # out-of-band requests are repeated this often


class ClientError(Exception):
    """The connection failed or ended; the message says why (one line)."""


class LiveColumns(DemoColumns):
    """Decoder output for a live stream: events are handed over, frames kept in the ring only."""

    def __init__(self) -> None:
        super().__init__()
        self.fresh: list[tuple[int, str, dict]] = []

    def add_frame(self, client, pov, frame, valid, state) -> None:  # noqa: D102 - ring holds them
        pass

    def add_entities(self, frame, numbers, states) -> None:  # noqa: D102
        pass

    def add_event(self, frame: int, kind: str, **fields) -> None:
        self.fresh.append((frame, kind, fields))


def userinfo(name: str, **extra: str) -> str:
    """``\\key\\value`` userinfo; characters that would break it are dropped."""
    def clean(s: str) -> str:
        return "".join(ch for ch in str(s) if ch not in '\\";' and 32 <= ord(ch) < 127)[:31]

    fields = {"name": clean(name) or "bot", "skin": "male/grunt", "rate": "25000", "msg": "1",
              "hand": "2", "fov": "90", **{k: clean(v) for k, v in extra.items()}}
    return "".join(f"\\{k}\\{v}" for k, v in fields.items())


class Connection:
    """One client connection to a protocol-34 server (see the module docstring)."""

    def __init__(self, host: str = "127.0.0.1", port: int = PORT_SERVER, *, name: str = "q2imitate",
                 timeout_s: float = 5.0, connect_timeout_s: float = 15.0,
                 record: str | Path | None = None, qport: int | None = None) -> None:
        self.address = (host, int(port))
        self.name = name
        self.timeout_s = timeout_s
        self.connect_timeout_s = connect_timeout_s
        self.record_path = Path(record) if record else None
        self.qport = (os.getpid() * 7919 + int(time.time())) & 0xFFFF if qport is None else qport
        self.sock: socket.socket | None = None
        self.chan: Netchan | None = None
        self.cols = LiveColumns()
        self.state = Dm2State(self.cols)
        self.recorder: Recorder | None = None
        self.serverdata = b""
        self.baselines: dict[int, bytes] = {}
        self.spawncount: int | None = None
        self.begun = False
        self.cmds: list[UserCmd] = [NULL_CMD] * CMDS_PER_MOVE
        self.moves = 0
        self.last_valid = -1
        self.events: list[tuple[int, str, dict]] = []
        self._new_frame = False

    # -- lifecycle -------------------------------------------------------------------
    def __enter__(self) -> Connection:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(clean=exc_type is None)

    def where(self) -> str:
        return f"{self.address[0]}:{self.address[1]}"

    def _open(self) -> socket.socket:
        if self.sock is None:
            try:
                self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self.sock.connect(self.address)
            except (OSError, OverflowError) as exc:
                raise ClientError(f"cannot reach {self.where()}: {exc}") from None
        return self.sock

    def close(self, clean: bool = True) -> None:
        """Say goodbye (when connected), end the recording, free the socket."""
        if self.sock is not None and self.chan is not None and clean:
            for _ in range(3):  # as id's client: the disconnect may be lost
                self._send(self.chan.transmit(bytes([Clc.STRINGCMD]) + b"disconnect\0"), quiet=True)
        self.stop_recording(clean=clean)
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    # -- sockets ----------------------------------------------------------------------
    def _send(self, data: bytes, quiet: bool = False) -> None:
        try:
            self._open().send(data)
        except OSError as exc:
            if not quiet:
                raise ClientError(f"cannot send to {self.where()}: {exc}") from None

    def _recv(self, deadline: float) -> bytes | None:
        """One datagram, or None when ``deadline`` passed."""
        sock = self._open()
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        sock.settimeout(left)
        try:
            return sock.recv(MAX_PACKETLEN + 64)
        except (socket.timeout, TimeoutError):
            return None
        except ConnectionRefusedError:
            raise ClientError(f"{self.where()} refused the packet: no server is running there") from None
        except OSError as exc:
            raise ClientError(f"receiving from {self.where()}: {exc}") from None

    def _oob_request(self, text: str, expect: str, deadline: float) -> str:
        """Send an out-of-band request (repeated) until a reply starting ``expect`` arrives."""
        next_send = 0.0
        while True:
            now = time.monotonic()
            if now >= deadline:
                raise ClientError(f"no '{expect}' from {self.where()} within "
                                  f"{self.connect_timeout_s:g} s (is a protocol-34 server there?)")
            if now >= next_send:
                self._send(out_of_band(text))
                next_send = now + RETRY_S
            data = self._recv(min(deadline, next_send))
            if data is None or not data.startswith(OOB_HEADER):
                continue
            reply = data[4:].decode("latin-1", "replace")
            if reply.startswith(expect):
                return reply
            if reply.startswith("print"):
                raise ClientError(f"{self.where()} refused the connection: "
                                  f"{reply[5:].strip()[:200]}")

    # -- handshake --------------------------------------------------------------------
    def connect(self) -> None:
        """Handshake up to the first frame in the game (raises ClientError on any failure)."""
        deadline = time.monotonic() + self.connect_timeout_s
        reply = self._oob_request("getchallenge\n", "challenge", deadline)
        try:
            challenge = int(reply.split()[1])
        except (IndexError, ValueError):
            raise ClientError(f"{self.where()} sent a malformed challenge: {reply[:80]!r}") from None
        info = userinfo(self.name)
        self._oob_request(f'connect {PROTOCOL_VERSION_DEFAULT} {self.qport} {challenge} "{info}"\n',
                          "client_connect", deadline)
        self.chan = Netchan(self.qport)
        self.stringcmd("new")
        next_beat = 0.0
        while not (self.begun and self.last_valid >= 0):
            now = time.monotonic()
            if now >= deadline:
                stage = "the first frame" if self.begun else "the precache command"
                raise ClientError(f"{self.where()} accepted the connection but sent no {stage} "
                                  f"within {self.connect_timeout_s:g} s")
            if now >= next_beat:
                self._send(self._transmit(b""))
                next_beat = now + HEARTBEAT_S
            data = self._recv(min(deadline, next_beat))
            if data is not None:
                self._packet(data)

    def stringcmd(self, text: str) -> None:
        """Queue a console command for the server on the reliable stream."""
        if self.chan is None:
            raise ClientError("not connected")
        try:
            self.chan.queue_reliable(bytes([Clc.STRINGCMD]) + text.encode("latin-1") + b"\0")
        except NetchanError as exc:
            raise ClientError(f"{self.where()}: {exc}") from None

    def _transmit(self, unreliable: bytes) -> bytes:
        try:
            return self.chan.transmit(unreliable)
        except NetchanError as exc:
            raise ClientError(f"{self.where()}: {exc}") from None

    # -- receiving --------------------------------------------------------------------
    def _packet(self, data: bytes) -> None:
        if data.startswith(OOB_HEADER):
            return  # a late challenge or client_connect: nothing to do once connected
        try:
            payload = self.chan.process(data)
        except NetchanError as exc:
            raise ClientError(f"{self.where()}: {exc}") from None
        if payload is None:
            return
        self._parse(payload)
        if self.recorder is not None:
            self.recorder.message(payload)

    def _parse(self, payload: bytes) -> None:
        """Every message of one payload through the demo decoder's parsers."""
        st, r = self.state, ByteReader(payload)
        before = st.frame
        try:
            while r.offset < len(payload):
                at = r.offset
                op = payload[at]
                r.offset = at + 1
                parser = DISPATCH_LIST[op]
                if parser is None:
                    raise DemoError(f"unknown server message {op}", at)
                parser(r, st)
                if op == Svc.SERVERDATA:
                    self.serverdata = bytes(payload[at:r.offset])
                elif op == Svc.SPAWNBASELINE:
                    number, _ = parse_entity_bits(ByteReader(payload, at + 1))
                    self.baselines[number] = bytes(payload[at:r.offset])
                elif op == Svc.FRAME:
                    self._frame_parsed(_I32(payload, at + 5)[0])
                if st.ended:
                    raise ClientError(f"{self.where()} disconnected us (svc_disconnect)")
        except DemoError as exc:
            raise ClientError(f"bad message from {self.where()} in packet "
                              f"{self.chan.incoming_sequence}: {exc}") from None
        except ClientError:
            raise
        except Exception as exc:  # a decoder bug must not become a traceback in a bot loop
            raise ClientError(f"cannot decode packet {self.chan.incoming_sequence} from "
                              f"{self.where()}: {type(exc).__name__}: {exc}") from None
        if st.frame != before:
            self._new_frame = True
        self._stuffed()

    def _frame_parsed(self, deltaframe: int) -> None:
        f = self.frame
        if f is not None and f.valid:
            self.last_valid = f.serverframe
            if self.recorder is not None and deltaframe <= 0:
                self.recorder.waiting = False  # a frame without delta base: the demo can start

    def _stuffed(self) -> None:
        """React to the stufftext commands of the payload just parsed."""
        fresh, self.cols.fresh = self.cols.fresh, []
        self.events.extend(e for e in fresh if e[1] != "stufftext")
        for _, kind, fields in fresh:
            if kind != "stufftext":
                continue
            for line in (fields.get("text") or "").replace(";", "\n").splitlines():
                words = line.split()
                if not words:
                    continue
                if words[0] == STUFF_FORWARD and len(words) > 1:
                    self.stringcmd(" ".join(words[1:]))
                elif words[0] == STUFF_PRECACHE and len(words) > 1:
                    self.spawncount = _int(words[1])
                    self.stringcmd(f"begin {words[1]}")
                    self.begun = True
                elif words[0] in STUFF_RECONNECT:
                    raise ClientError(f"{self.where()} changes the map ({words[0]}): "
                                      "this client plays one map per connection")

    @property
    def frame(self) -> Frame | None:
        """The latest decoded server frame (playerstate and entities), None before any."""
        st = self.state
        if st.frame < 0:
            return None
        f = st.ring[st.frame & UPDATE_MASK]
        return f if f is not None and f.serverframe == st.frame else None

    def next_frame(self, timeout_s: float | None = None) -> Frame:
        """Block until the next server frame is decoded; ClientError after the timeout."""
        limit = self.timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + limit
        self._new_frame = False
        while not self._new_frame:
            data = self._recv(deadline)
            if data is None:
                raise ClientError(f"no frame from {self.where()} for {limit:g} s: "
                                  "the server stopped or the network is down")
            self._packet(data)
        return self.frame

    def take_events(self) -> list[tuple[int, str, dict]]:
        """Events (pickups, prints, sounds, ...) decoded since the last call."""
        out, self.events = self.events, []
        return out

    # -- sending ----------------------------------------------------------------------
    def move(self, cmd: UserCmd) -> None:
        """Send ``cmd`` (with the two before it) in the next packet, plus any reliable data."""
        self.cmds = self.cmds[1:] + [cmd]
        waiting = self.recorder is not None and self.recorder.waiting
        lastframe = -1 if waiting or self.frame is None or not self.frame.valid else self.last_valid
        data = encode_move(self.cmds, lastframe, self.chan.next_sequence)
        self._send(self._transmit(data))
        self.moves += 1

    def record(self, path: str | Path) -> Recorder:
        """Start a demo of this connection (``CL_Record``); call once connected."""
        if not self.serverdata:
            raise ClientError("record: not connected yet (no svc_serverdata received)")
        self.stop_recording()
        self.recorder = Recorder(path)
        self.recorder.header(self.serverdata, self.cols.configstrings, self.baselines)
        return self.recorder

    def stop_recording(self, clean: bool = True) -> None:
        """End the current demo (with the end marker when ``clean``)."""
        if self.recorder is not None:
            self.recorder.close(clean=clean)
            self.recorder = None


def _int(s: str) -> int | None:
    try:
        return int(s)
    except ValueError:
        return None
