"""Q2PRO multi-view demos (.mvd2, MVD protocol 37) into the ``ingest`` tables.

A .mvd2 is a server-side recording: every player's playerstate and every
entity, once per 10 Hz server frame, plus the prints, layouts, sounds and
effects the server sent. Learnt from q2pro's ``src/server/mvd/parse.c``
(reader), ``src/server/mvd.c`` (writer) and ``src/server/mvd/client.c``
(file framing); our own code.

File framing (``iter_blocks``): magic ``MVD2``, then blocks of a u16 length
and that many bytes; a zero length ends the file. The writer emits one block
per server frame: reliable messages, the frame, then the unreliable ones.

Facts a reader must get right, and how this one does:

* There are no frame numbers and no delta frames on the wire: a player or
  entity always deltas against its own previous state, which is kept even
  while it is out of the game (the writer deltas a returning one from it).
* The serverdata message ends with a *baseline* frame body. We count it as
  frame 0, then each ``mvd_frame`` message is the next frame, so
  ``frames`` = 1 + number of ``mvd_frame`` messages (q2pro counts the same).
* An MVD playerstate has no velocity, pm_flags, pm_time, gravity or delta
  angles, so those ``frames`` columns are null (never a made-up zero); the
  gun index is null too when the recorder left gun fields out.
* For an in-game player with ``pm_type == PM_NORMAL`` the writer omits the
  player's entity origin and angles; like q2pro we restore them from the
  playerstate in the output (the raw wire state stays the delta base).
* The MVD's own spectator (the "dummy" client named in serverdata) is not a
  player: it has no ``frames`` rows, but messages addressed to it are events.
* Entity events are one-frame values: an entity not listed has event 0.
* A later serverdata (map change) restarts players, entities and
  configstrings; frames go on counting. Model and item names are resolved
  through the last map's configstrings (the ``demos`` row names that map).

Errors never escape: a fault gives an ``errors`` row with its byte offset and
the frames decoded before it are kept (``status = partial``).
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from typing import Any

import numpy as np

from ..bytereader import ByteReader, DemoError
from ..delta import E, ENTITY_ZERO, P, PLAYER_ZERO, parse_delta_entity, parse_entity_bits
from ..messages import DISPATCH
from ..protocol import (CS_MAXCLIENTS, CS_PLAYERSKINS, CS_SOUNDS, MAX_CLIENTS, MAX_CONFIGSTRINGS,
                        MAX_EDICTS, MAX_SOUNDS, MVD_MAGIC, PM_NORMAL, PROTOCOL_VERSION_MVD, SND,
                        Svc, U, protocol_name)
from ..protocol_mvd import (MVD_CLIENTNUM_NONE, MVD_MAX_MSGLEN, MVD_SVCMD_BITS, MVD_SVCMD_MASK,
                            MVF, PPS, PROTOCOL_VERSION_MVD_CURRENT,
                            PROTOCOL_VERSION_MVD_EXTENDED_LIMITS,
                            PROTOCOL_VERSION_MVD_EXTENDED_LIMITS_2, PROTOCOL_VERSION_MVD_MINIMUM, Mvd)
from .messages import (MvdColumns, PayloadView, atoi, check_range, finish_arrays,
                       parse_packet_playerstate, parse_svc_payload)

_U16 = struct.Struct("<H").unpack_from
_PPS_REMOVE, _PPS_WEAPONINDEX = int(PPS.REMOVE), int(PPS.WEAPONINDEX)
_U_REMOVE, _U_EVENT = int(U.REMOVE), int(U.EVENT)
_SND_VOLUME, _SND_ATTENUATION, _SND_OFFSET = int(SND.VOLUME), int(SND.ATTENUATION), int(SND.OFFSET)
_EV, _EO = E["event"], E["origin_x"]
_PT, _PO = P["pm_type"], P["origin_x"]
_SVC_PRINT = int(Svc.PRINT)


def iter_blocks(data: bytes) -> Iterator[tuple[int, int]]:
    """Yield ``(start, end)`` of each block's message bytes; raise ``DemoError`` at a bad one."""
    if data[:4] != MVD_MAGIC:
        raise DemoError(f"not an MVD2 file (magic {bytes(data[:4])!r})", 0)
    pos, size = 4, len(data)
    while True:
        if pos + 2 > size:
            raise DemoError("file ends without the end-of-demo marker", pos)
        (length,) = _U16(data, pos)
        if length == 0:
            return
        if length > MVD_MAX_MSGLEN:
            raise DemoError(f"block length {length} exceeds {MVD_MAX_MSGLEN}", pos)
        if pos + 2 + length > size:
            raise DemoError(f"block of {length} bytes truncated at end of file", pos)
        yield pos + 2, pos + 2 + length
        pos += 2 + length


class MvdDecoder:
    """State of one MVD stream, and one small ``_parse_<op>`` method per message."""

    def __init__(self, data: bytes, cols: MvdColumns) -> None:
        self.data = data
        self.cols = cols
        self.block_frame = 0  # the frame the messages of the current block belong to
        self.maxclients = 0
        self.dummy = -1
        self.names: dict[int, str] = {}
        # per-frame snapshots, turned into column arrays by ``finish``
        self._p_frame: list[int] = []
        self._p_client: list[int] = []
        self._p_state: list[tuple[int, ...]] = []
        self._e_count: list[int] = []
        self._e_number: list[np.ndarray] = []
        self._e_state: list[np.ndarray] = []
        self._reset_state()

    def handler(self, op: int):
        """The ``_parse_<op>`` method of MVD op ``op``; None for an op no stream may hold.
        (Looked up per call, not stored: a table of bound methods would be a reference
        cycle, keeping every decoded array alive until the garbage collector runs.)"""
        name = _HANDLERS.get(op)
        return getattr(self, name) if name else None

    def _reset_state(self) -> None:
        """Zero players and entities: a serverdata starts the stream over."""
        self.ps: list[list[int]] = [list(PLAYER_ZERO) for _ in range(MAX_CLIENTS)]
        self.ps_inuse = [False] * MAX_CLIENTS
        self.ents: list[tuple[int, ...]] = [ENTITY_ZERO] * MAX_EDICTS
        self.mat = np.zeros((MAX_EDICTS, len(ENTITY_ZERO)), dtype=np.int64)  # same, as rows
        self.ent_inuse: set[int] = set()
        self.evented: list[int] = []  # entities whose event must be cleared after the frame

    @property
    def frame_count(self) -> int:
        return self.cols.mvd_frames

    # ---- driving ------------------------------------------------------------

    def run(self) -> None:
        """Parse every block; raises ``DemoError`` at the first fault."""
        for start, end in iter_blocks(self.data):
            r = ByteReader(self.data, start, end)
            self.block_frame = self.frame_count
            while r.offset < end:
                at = r.offset
                cmd = r.u8()
                op, extra = cmd & MVD_SVCMD_MASK, cmd >> MVD_SVCMD_BITS
                handler = self.handler(op)
                if handler is None:
                    raise DemoError(f"illegible MVD command {op}", at)
                if op != Mvd.SERVERDATA and not self.maxclients:
                    raise DemoError(f"MVD command {op} before serverdata", at)
                handler(r, extra)

    def _event_frame(self) -> int:
        """Frame of a message: the frame of its block (the writer puts a server frame's
        reliable messages before and its unreliable ones after the frame)."""
        return self.frame_count - 1 if self.frame_count > self.block_frame else self.frame_count

    # ---- serverdata and configstrings ----------------------------------------

    def _parse_serverdata(self, r: ByteReader, extra: int) -> None:
        """i32 protocol, u16 version, [u16 flags], i32 servercount, gamedir, i16 dummy,
        configstrings, baseline frame."""
        self.parse_serverdata_header(r, extra)
        self._parse_frame(r, 0)

    def parse_serverdata_header(self, r: ByteReader, extra: int) -> None:
        """Serverdata up to its baseline frame: versions, game dir, dummy, configstrings."""
        dummy, cs_frame = self.start_serverdata(r, extra)
        while True:
            at = r.offset
            index = r.u16()
            if index == MAX_CONFIGSTRINGS:
                break
            check_range(index, MAX_CONFIGSTRINGS, "configstring index", at)
            self.set_configstring(cs_frame, index, r.string())
        self.end_serverdata(dummy, at)

    def start_serverdata(self, r: ByteReader, extra: int) -> tuple[int, int]:
        """The serverdata's fields before its configstrings; the stream starts over.
        -> (dummy client, the frame its configstrings hold from)."""
        at = r.offset
        protocol = r.i32()
        if protocol != PROTOCOL_VERSION_MVD:
            raise DemoError(f"unsupported protocol {protocol_name(protocol)} in an MVD2 file", at)
        version = r.u16()
        if not PROTOCOL_VERSION_MVD_MINIMUM <= version <= PROTOCOL_VERSION_MVD_CURRENT:
            raise DemoError(f"unsupported MVD version {version} (readable: "
                            f"{PROTOCOL_VERSION_MVD_MINIMUM}-{PROTOCOL_VERSION_MVD_CURRENT})", at + 4)
        flags = r.u16() if version >= PROTOCOL_VERSION_MVD_EXTENDED_LIMITS_2 else extra
        if version >= PROTOCOL_VERSION_MVD_EXTENDED_LIMITS and flags & ~int(MVF.NOMSGS | MVF.SINGLEPOV):
            raise DemoError(f"MVD version {version} with extended-limits stream flags "
                            f"{flags:#x} is not supported", at + 4)
        r.i32()  # servercount
        game_dir = r.string()
        dummy = r.i16()
        self._reset_state()  # and, as in q2pro, the configstrings of a previous map
        self.cols.configstrings[:] = [None] * MAX_CONFIGSTRINGS
        self.names.clear()
        self.cols.meta.update(format="mvd2", protocol=protocol, game_dir=game_dir, playernum=-1,
                              mvd_version=version, mvd_flags=flags)
        return dummy, self.frame_count if self.frame_count else -1

    def end_serverdata(self, dummy: int, at: int) -> None:
        """maxclients and the dummy client, once the configstrings are in."""
        maxclients = atoi(self.cols.configstrings[CS_MAXCLIENTS])
        if not 1 <= maxclients <= MAX_CLIENTS:
            raise DemoError(f"invalid maxclients {maxclients}", at)
        if dummy != -1:
            check_range(dummy, maxclients, "MVD dummy client", at)
        self.maxclients, self.dummy = maxclients, dummy

    def set_configstrings(self, frames: list[int], indices: list[int], values: list[str]) -> None:
        """Many configstring values at once, in arrival order (``frames``: where each holds
        from)."""
        self.cols.set_configstring_rows(frames, indices, values)
        for index, value in zip(indices, values):
            if CS_PLAYERSKINS <= index < CS_PLAYERSKINS + MAX_CLIENTS:
                self._set_name(index, value)

    def set_configstring(self, frame: int, index: int, value: str) -> None:
        self.cols.set_configstring(frame, index, value)
        if CS_PLAYERSKINS <= index < CS_PLAYERSKINS + MAX_CLIENTS:
            self._set_name(index, value)

    def _set_name(self, index: int, value: str) -> None:
        name = value.split("\\", 1)[0]
        if name:
            self.names[index - CS_PLAYERSKINS] = name
        else:
            self.names.pop(index - CS_PLAYERSKINS, None)

    def _parse_configstring(self, r: ByteReader, extra: int) -> None:
        """u16 index, string; holds from the frame of its block (reliable data come first)."""
        at = r.offset
        index = check_range(r.u16(), MAX_CONFIGSTRINGS, "configstring index", at)
        self.set_configstring(self.frame_count, index, r.string())

    # ---- frames ----------------------------------------------------------------

    def _parse_frame(self, r: ByteReader, extra: int) -> None:
        """u8 n + n portal bytes, packet players, packet entities."""
        r.skip(r.u8())
        self._parse_packet_players(r)
        self._parse_packet_entities(r)
        self._emit_frame()

    def _parse_packet_players(self, r: ByteReader) -> None:
        ps, inuse = self.ps, self.ps_inuse
        while True:
            at = r.offset
            number = r.u8()
            if number == MVD_CLIENTNUM_NONE:
                return
            check_range(number, self.maxclients, "player number", at)
            bits = r.u16()
            if bits & _PPS_WEAPONINDEX:
                self.cols.gun_seen = True
            parse_packet_playerstate(r, ps[number], bits)
            inuse[number] = not bits & _PPS_REMOVE

    def _parse_packet_entities(self, r: ByteReader) -> None:
        ents, inuse = self.ents, self.ent_inuse
        while True:
            at = r.offset
            number, bits = parse_entity_bits(r)
            if number == 0:
                return
            check_range(number, MAX_EDICTS, "entity number", at)
            ents[number] = state = parse_delta_entity(r, ents[number], bits)
            self.mat[number] = state
            if bits & _U_REMOVE:
                inuse.discard(number)
            else:
                inuse.add(number)
                if bits & _U_EVENT:
                    self.evented.append(number)

    def _emit_frame(self) -> None:
        """Snapshot the players in the game (not the dummy) and the entities present."""
        frame, ps, inuse = self.frame_count, self.ps, self.ps_inuse
        for client in range(self.maxclients):
            if inuse[client] and client != self.dummy:
                self._p_frame.append(frame)
                self._p_client.append(client)
                self._p_state.append(tuple(ps[client]))
        idx = np.fromiter(sorted(self.ent_inuse), np.int64, len(self.ent_inuse))
        self._e_count.append(len(idx))
        self._e_number.append(idx)
        self._e_state.append(self.mat[idx])
        for n in self.evented:  # an event lasts one frame; unlisted entities have none
            s = list(self.ents[n])
            s[_EV] = 0
            self.ents[n] = tuple(s)
            self.mat[n, _EV] = 0
        self.evented.clear()
        self.cols.mvd_frames += 1

    def finish(self) -> None:
        """Hand the snapshots to ``cols`` as column arrays (also after a fault)."""
        p_state = (np.array(self._p_state, np.int64) if self._p_state
                   else np.zeros((0, len(PLAYER_ZERO)), np.int64))
        e_count = np.asarray(self._e_count, np.int64)
        finish_arrays(self.cols, np.asarray(self._p_frame, np.int64),
                      np.asarray(self._p_client, np.int64), p_state,
                      np.repeat(np.arange(len(e_count)), e_count),
                      np.concatenate(self._e_number) if self._e_count else np.zeros(0, np.int64),
                      np.concatenate(self._e_state) if self._e_count
                      else np.zeros((0, len(ENTITY_ZERO)), np.int64))

    # ---- messages ----------------------------------------------------------------

    def _parse_nop(self, r: ByteReader, extra: int) -> None:
        """No body."""

    def _view(self, client: int | None) -> PayloadView:
        return PayloadView(self.cols, self._event_frame(), client, self.names, self.maxclients)

    def _parse_print(self, r: ByteReader, extra: int) -> None:
        """u8 level, string: a broadcast print (obituaries among them)."""
        DISPATCH[_SVC_PRINT](r, self._view(None))  # type: ignore[arg-type]

    def _parse_unicast(self, r: ByteReader, extra: int) -> None:
        """u8 length (| extra bits << 8), u8 client, svc messages for that client."""
        length = r.u8() | extra << 8
        at = r.offset
        client = check_range(r.u8(), self.maxclients, "unicast client", at)
        start = r.offset
        r.skip(length)  # the payload must lie inside this block
        self._payload(start, length, client)

    def _parse_multicast_all(self, r: ByteReader, extra: int) -> None:
        """u8 length (| extra << 8), svc messages for everyone."""
        self._parse_multicast(r, extra, leaf=False)

    def _parse_multicast_leaf(self, r: ByteReader, extra: int) -> None:
        """u8 length (| extra << 8), u16 leafnum (PVS/PHS origin), svc messages."""
        self._parse_multicast(r, extra, leaf=True)

    def _parse_multicast(self, r: ByteReader, extra: int, leaf: bool) -> None:
        length = r.u8() | extra << 8
        if leaf:
            r.u16()  # who could see or hear it; we keep every event
        start = r.offset
        r.skip(length)
        self._payload(start, length, None)

    def _payload(self, start: int, length: int, client: int | None) -> None:
        """Events of one unicast (to ``client``) or multicast payload; one that ends early is
        counted in ``meta["mvd_payloads_cut"]`` (q2pro's client gives up on those too)."""
        if not parse_svc_payload(ByteReader(self.data, start, start + length), self._view(client)):
            self.cols.meta["mvd_payloads_cut"] = self.cols.meta.get("mvd_payloads_cut", 0) + 1

    def _parse_sound(self, r: ByteReader, extra: int) -> None:
        """u8 flags, u8 index, [u8 vol] [u8 attn] [u8 ofs], u16 entity << 3 | channel;
        positioned at the entity (a brush model gives its origin, not its centre)."""
        flags = r.u8()
        index = r.u8()
        if flags & _SND_VOLUME:
            r.u8()
        if flags & _SND_ATTENUATION:
            r.u8()
        if flags & _SND_OFFSET:
            r.u8()
        at = r.offset
        entity = check_range(r.u16() >> 3, MAX_EDICTS, "sound entity", at)
        ev: dict[str, Any] = {"level": flags, "index": index, "entity": entity,
                              "text": self._sound_name(index)}
        if 1 <= entity <= self.maxclients:
            ev["client"] = entity - 1
        origin = self.entity_origin(entity)
        if origin is not None:
            ev.update(x=origin[0] / 8.0, y=origin[1] / 8.0, z=origin[2] / 8.0)
        self.cols.add_event(self._event_frame(), "sound", **ev)

    def entity_origin(self, number: int) -> tuple[int, int, int] | None:
        """Raw origin of entity ``number`` now (an in-game player's from its playerstate);
        None when it is not present."""
        if number not in self.ent_inuse:
            return None
        client = number - 1
        if (0 <= client < self.maxclients and client != self.dummy and self.ps_inuse[client]
                and self.ps[client][_PT] == PM_NORMAL):
            return tuple(self.ps[client][_PO:_PO + 3])  # type: ignore[return-value]
        return tuple(self.ents[number][_EO:_EO + 3])  # type: ignore[return-value]

    def _sound_name(self, index: int) -> str | None:
        return self.cols.configstrings[CS_SOUNDS + index] if 0 <= index < MAX_SOUNDS else None


#: MVD op -> name of its MvdDecoder method
_HANDLERS: dict[int, str] = {
    Mvd.NOP: "_parse_nop", Mvd.SERVERDATA: "_parse_serverdata",
    Mvd.CONFIGSTRING: "_parse_configstring", Mvd.FRAME: "_parse_frame",
    Mvd.UNICAST: "_parse_unicast", Mvd.UNICAST_R: "_parse_unicast",
    Mvd.MULTICAST_ALL: "_parse_multicast_all", Mvd.MULTICAST_ALL_R: "_parse_multicast_all",
    **{op: "_parse_multicast_leaf" for op in (Mvd.MULTICAST_PHS, Mvd.MULTICAST_PVS,
                                               Mvd.MULTICAST_PHS_R, Mvd.MULTICAST_PVS_R)},
    Mvd.SOUND: "_parse_sound", Mvd.PRINT: "_parse_print",
}

def decode_mvd2_python(buf: bytes) -> MvdColumns:
    """The reference decoder: every message through ``MvdDecoder``'s handlers; the
    first fault ends decoding with one ``errors`` entry at its byte offset, and
    everything decoded before it is kept."""
    cols = MvdColumns()
    cols.meta.update(format="mvd2", playernum=-1)
    dec = MvdDecoder(buf, cols)
    try:
        dec.run()
    except DemoError as exc:
        cols.add_error(exc.offset, exc.message)
    except RecursionError as exc:  # pragma: no cover - defensive
        cols.add_error(-1, f"decoder recursion: {exc}")
    dec.finish()
    return cols
