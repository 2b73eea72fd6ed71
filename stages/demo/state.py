"""The decoder state of a protocol-34 stream: the frame ring, baselines, entity deltas.

A .dm2 file and a live server connection speak the same protocol, so the reference
decoder (``dm2/reference.py``), its compiled glue (``dm2/fast.py``) and the game
client (``stages/client/connection.py``) keep the same state: a :class:`Dm2State`
that the ``messages.parse_*`` functions update, its 16-slot ring of decoded
:class:`Frame` s, and ``parse_packet_entities``, the merge of one frame's entity
deltas with the frame it deltas from.
"""

from __future__ import annotations

from .bytereader import ByteReader, DemoError
from .columns import DemoColumns
from .delta import (ENTITY_ZERO, PLAYER_ZERO, STATS0, carry_over, parse_delta_entity,
                    parse_entity_bits, parse_playerstate)
from .protocol import (CS_ITEMS, CS_MAXCLIENTS, CS_PLAYERSKINS, MAX_EDICTS, STAT_PICKUP_STRING,
                       UPDATE_BACKUP, UPDATE_MASK, U, Svc)

_U_REMOVE = int(U.REMOVE)
_SVC_PLAYERINFO = int(Svc.PLAYERINFO)
_SVC_PACKETENTITIES = int(Svc.PACKETENTITIES)
PICKUP_STAT = STATS0 + STAT_PICKUP_STRING  # the playerstate column naming the last pickup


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
        return int_or_0(self.cols.configstrings[CS_MAXCLIENTS])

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
        self.frame_done(serverframe, valid, player[PICKUP_STAT])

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


def int_or_0(value: str | None) -> int:
    """``Dm2State.maxclients``'s reading of a configstring value."""
    try:
        return int(value or 0)
    except ValueError:
        return 0
