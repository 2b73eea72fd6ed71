"""The reference .dm2 decoder: block framing, the message loop, frame delta resolution.

A .dm2 is a client recording: blocks of ``int32 length`` + that many bytes
of server messages, ended by a length of -1. Framing (``iter_blocks``) is
kept apart from parsing (``messages.py``). Frames are decoded against the
frame named by ``deltaframe``, looked up in a 16-slot ring indexed by
``serverframe & 15`` and checked to really hold that frame; a frame whose
base is missing (or was itself invalid) is decoded from zero/baselines,
emitted with ``valid = False`` and counted, exactly once. Unlike the id client,
a frame that deltas from an invalid frame is itself invalid (the chain is
never trusted again until a no-delta frame).

The frame parser is ``Dm2State.decode_frame`` with ``parse_packet_entities``;
``decode_dm2_python`` runs one ``messages.parse_*`` per message. It is the
reference that the compiled path (``dm2/scan.py``, ``dm2/fast.py``) equals, and
the path that names the byte offset of a fault.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator

from ..bytereader import ByteReader, DemoError
from ..columns import DemoColumns
from ..delta import (ENTITY_ZERO, PLAYER_ZERO, STATS0, carry_over, parse_delta_entity,
                     parse_entity_bits, parse_playerstate)
from ..messages import DISPATCH_LIST
from ..protocol import (CS_ITEMS, CS_MAXCLIENTS, CS_PLAYERSKINS, DM2_END_OF_DEMO, MAX_EDICTS,
                        MAX_MSGLEN, STAT_PICKUP_STRING, UPDATE_BACKUP, UPDATE_MASK, U, Svc)

_I32 = struct.Struct("<i").unpack_from
_U_REMOVE = int(U.REMOVE)
_SVC_PLAYERINFO = int(Svc.PLAYERINFO)
_SVC_PACKETENTITIES = int(Svc.PACKETENTITIES)
_SVC_SERVERDATA = int(Svc.SERVERDATA)
_PICKUP = STATS0 + STAT_PICKUP_STRING


def iter_blocks(buf: bytes) -> Iterator[tuple[int, int]]:
    """Yield ``(start, end)`` of each message block; raise ``DemoError`` on bad framing.

    The -1 length ends the demo; a file that ends without it is truncated.
    """
    at, size = 0, len(buf)
    while True:
        if at + 4 > size:
            raise DemoError("file ends without the -1 end-of-demo marker", at)
        n = _I32(buf, at)[0]
        if n == DM2_END_OF_DEMO:
            return
        if n < 0 or n > MAX_MSGLEN:
            raise DemoError(f"block length {n} is not a demo block (max {MAX_MSGLEN})", at)
        if at + 4 + n > size:
            raise DemoError(f"block of {n} bytes runs past the end of the file", at)
        yield at + 4, at + 4 + n
        at += 4 + n


class Frame:
    """One decoded server frame held in the ring."""

    __slots__ = ("serverframe", "valid", "player", "entities")

    def __init__(self, serverframe: int, valid: bool, player: tuple[int, ...],
                 entities: dict[int, tuple[int, ...]]) -> None:
        self.serverframe = serverframe
        self.valid = valid
        self.player = player
        self.entities = entities  # number -> state, ascending numbers


class Dm2State:
    """Everything the message parsers read or update while decoding one .dm2."""

    def __init__(self, cols: DemoColumns) -> None:
        self.cols = cols
        self.playernum = -1
        self.frame = -1  # last serverframe decoded (events "arrived after" it)
        self.frames_seen = 0
        self.baselines: dict[int, tuple[int, ...]] = {}
        self.ring: list[Frame | None] = [None] * UPDATE_BACKUP
        self.names: dict[int, str] = {}
        self.pending_cs: list[int] = []  # configstring rows waiting for the next frame
        self.last_pickup = 0
        self.ended = False

    def maxclients(self) -> int:
        return _int_or_0(self.cols.configstrings[CS_MAXCLIENTS])

    def delta_base(self, deltaframe: int) -> Frame | None:
        """The ring frame ``deltaframe`` if it arrived and decoded validly, else None."""
        old = self.ring[deltaframe & UPDATE_MASK]
        if old is None or old.serverframe != deltaframe or not old.valid:
            return None
        return old

    def decode_frame(self, r: ByteReader, serverframe: int, deltaframe: int, at: int) -> None:
        """Decode the playerinfo + packetentities following an svc_frame header."""
        if deltaframe <= 0:
            base, valid = None, True
        else:
            base = self.delta_base(deltaframe)
            valid = base is not None
        if r.u8() != _SVC_PLAYERINFO:
            raise DemoError("svc_frame not followed by svc_playerinfo", r.offset - 1)
        player = parse_playerstate(r, base.player if base else PLAYER_ZERO)
        if r.u8() != _SVC_PACKETENTITIES:
            raise DemoError("svc_playerinfo not followed by svc_packetentities", r.offset - 1)
        entities = parse_packet_entities(r, base.entities if base else {}, self.baselines)
        self.ring[serverframe & UPDATE_MASK] = Frame(serverframe, valid, player, entities)
        self.cols.add_frame(self.playernum, True, serverframe, valid, player)
        self.cols.add_entities(serverframe, list(entities), list(entities.values()))
        self.frame_done(serverframe, valid, player[_PICKUP])

    def frame_done(self, serverframe: int, valid: bool, pickup_stat: int) -> None:
        """After a frame is stored: it dates pending configstrings and may show a pickup."""
        self.frame = serverframe
        self.frames_seen += 1
        if self.pending_cs:
            self.cols.set_configstring_frame(self.pending_cs, serverframe)
            self.pending_cs.clear()
        if valid:
            self.check_pickup(serverframe, pickup_stat)

    def finish(self) -> None:
        """Configstrings sent after the last frame hold from the frame after it."""
        if self.pending_cs and self.frames_seen:
            self.cols.set_configstring_frame(self.pending_cs, self.frame + 1)
            self.pending_cs.clear()

    def check_pickup(self, serverframe: int, stat: int) -> None:
        """A new STAT_PICKUP_STRING value names the item just picked up."""
        if stat != self.last_pickup and CS_ITEMS <= stat < CS_PLAYERSKINS:
            self.cols.add_event(serverframe, "pickup", client=self.playernum, index=stat,
                                item=self.cols.configstrings[stat],
                                text=self.cols.configstrings[stat])
        self.last_pickup = stat


def parse_packet_entities(r: ByteReader, old: dict[int, tuple[int, ...]],
                          baselines: dict[int, tuple[int, ...]]) -> dict[int, tuple[int, ...]]:
    """Merge the entity deltas of one frame with ``old`` (the delta frame's entities).

    Entries come in ascending number until number 0 (any other order is an
    error: the merge is defined only for it). Old entities below the
    next number carry over; an equal number is a delta from the old state
    (or removed by U_REMOVE, with no fields); a new number deltas from its
    baseline.
    """
    new: dict[int, tuple[int, ...]] = {}
    old_nums = list(old)
    i, n_old = 0, len(old_nums)
    last = 0
    while True:
        at = r.offset
        number, bits = parse_entity_bits(r)
        if number >= MAX_EDICTS:
            raise DemoError(f"entity number {number} out of range", at)
        if number == 0:
            break
        if number <= last:
            raise DemoError(f"entity {number} after entity {last}: numbers out of order", at)
        last = number
        while i < n_old and old_nums[i] < number:
            num = old_nums[i]
            new[num] = carry_over(old[num])
            i += 1
        if i < n_old and old_nums[i] == number:
            i += 1
            if not bits & _U_REMOVE:
                new[number] = parse_delta_entity(r, old[number], bits)
        elif not bits & _U_REMOVE:
            new[number] = parse_delta_entity(r, baselines.get(number, ENTITY_ZERO), bits)
    for num in old_nums[i:]:
        new[num] = carry_over(old[num])
    return new


def decode_dm2_python(buf: bytes) -> DemoColumns:
    """The reference decoder: every message through ``messages.DISPATCH``."""
    cols = DemoColumns()
    cols.meta["format"] = "dm2"
    st = Dm2State(cols)
    dispatch = DISPATCH_LIST
    try:
        for start, end in iter_blocks(buf):
            r = ByteReader(buf, start, end)
            while r.offset < end:
                at = r.offset
                op = buf[at]
                r.offset = at + 1
                parser = dispatch[op]
                if op != _SVC_SERVERDATA and "protocol" not in cols.meta:
                    raise DemoError(f"first message is {op}, not svc_serverdata: not a demo", at)
                if parser is None:
                    raise DemoError(f"unknown server message {op}", at)
                parser(r, st)
                if st.ended:
                    break
            if st.ended:
                break
    except DemoError as exc:
        cols.add_error(exc.offset, exc.message)
    st.finish()
    return cols


def _int_or_0(value: str | None) -> int:
    """``Dm2State.maxclients``'s reading of a configstring value."""
    try:
        return int(value or 0)
    except ValueError:
        return 0
