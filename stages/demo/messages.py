"""One ``parse_<message>`` per protocol-34 server message, and the dispatch table.

Each parser reads exactly its message's wire layout (``protocol.Svc``
comments) from a :class:`ByteReader` and records what it means in the
decoder state ``st`` (a ``state.Dm2State``: configstrings, baselines, the
frame ring, the output columns). An op without a parser is a ``DemoError``
naming its offset: nothing is skipped by a guessed length.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from .bytereader import COORD_SCALE, ByteReader, DemoError
from .delta import ENTITY_ZERO, parse_delta_entity, parse_entity_bits
from .protocol import (CS_PLAYERSKINS, CS_SOUNDS, MAX_CLIENTS, MAX_CONFIGSTRINGS, MAX_EDICTS,
                       MAX_ITEMS, MAX_SOUNDS, OBITUARY_KILL, OBITUARY_SOLO, PRINT_MEDIUM, SND, TE,
                       TE_PAYLOADS, Svc, protocol_name)

if TYPE_CHECKING:
    from .state import Dm2State

_SND_VOLUME, _SND_ATTN, _SND_POS, _SND_ENT, _SND_OFFSET = (int(SND.VOLUME), int(SND.ATTENUATION),
                                                          int(SND.POS), int(SND.ENT),
                                                          int(SND.OFFSET))
_TE_NAMES = {int(t): t.name.lower() for t in TE}


def _check_entity(n: int, offset: int, what: str, low: int = 0) -> int:
    if not low <= n < MAX_EDICTS:
        raise DemoError(f"{what}: entity number {n} out of range", offset)
    return n


# ---- connection -------------------------------------------------------------

def parse_serverdata(r: ByteReader, st: Dm2State) -> None:
    """i32 protocol, i32 servercount, u8 attract, string gamedir, i16 playernum, string level."""
    at = r.offset
    protocol = r.i32()
    if "protocol" in st.cols.meta:
        raise DemoError("second svc_serverdata (a level change inside the demo): stopped", at - 1)
    st.cols.meta["protocol"] = protocol
    if protocol != 34:
        raise DemoError(f"protocol {protocol_name(protocol)} is not supported "
                        "(this reader decodes protocol 34)", at)
    r.i32()  # servercount
    r.u8()  # attract loop
    st.cols.meta["game_dir"] = r.string()
    st.playernum = r.i16()
    st.cols.meta["playernum"] = st.playernum
    st.cols.meta["level_name"] = r.string()


def parse_configstring(r: ByteReader, st: Dm2State) -> None:
    """i16 index, string."""
    at = r.offset
    index = r.i16()
    if not 0 <= index < MAX_CONFIGSTRINGS:
        raise DemoError(f"configstring index {index} out of range", at)
    apply_configstring(st, index, r.string())


def apply_configstring(st: Dm2State, index: int, value: str) -> None:
    """Record a configstring: before the first frame it holds from the start (-1),
    later from the next frame (dated when that frame is stored)."""
    row = st.cols.set_configstring(st.frame, index, value)
    if st.frames_seen:
        st.pending_cs.append(row)
    if CS_PLAYERSKINS <= index < CS_PLAYERSKINS + MAX_CLIENTS:
        st.names[index - CS_PLAYERSKINS] = value.split("\\", 1)[0]


def parse_spawnbaseline(r: ByteReader, st: Dm2State) -> None:
    """Entity bits, number, then fields as a delta from the zero state."""
    at = r.offset
    number, bits = parse_entity_bits(r)
    _check_entity(number, at, "svc_spawnbaseline")
    st.baselines[number] = parse_delta_entity(r, ENTITY_ZERO, bits)


def parse_nop(r: ByteReader, st: Dm2State) -> None:
    """No payload."""


def parse_disconnect(r: ByteReader, st: Dm2State) -> None:
    """No payload; the server dropped us: the demo ends here."""
    st.ended = True


def parse_reconnect(r: ByteReader, st: Dm2State) -> None:
    """No payload; the client would reconnect (a new serverdata may follow)."""


def parse_download(r: ByteReader, st: Dm2State) -> None:
    """i16 size (-1: no file), u8 percent, size bytes."""
    at = r.offset
    size = r.i16()
    r.u8()
    if size < -1:
        raise DemoError(f"svc_download size {size}", at)
    if size > 0:
        r.skip(size)


def parse_inventory(r: ByteReader, st: Dm2State) -> None:
    """MAX_ITEMS x i16 item counts (not kept)."""
    r.skip(2 * MAX_ITEMS)


# ---- text -------------------------------------------------------------------

def parse_print(r: ByteReader, st: Dm2State) -> None:
    """u8 level, string; baseq2 death messages also become obituary events."""
    level = r.u8()
    text = r.string()
    st.cols.add_event(st.frame, "print", client=st.playernum, text=text, level=level)
    if level == PRINT_MEDIUM:
        obit = parse_obituary(text, st.names)
        if obit is not None:
            attacker, target, means = obit
            st.cols.add_event(st.frame, "obituary", client=attacker, text=text, level=level,
                              attacker=attacker, target=target, means=means)


def parse_centerprint(r: ByteReader, st: Dm2State) -> None:
    """string."""
    st.cols.add_event(st.frame, "centerprint", client=st.playernum, text=r.string())


def parse_stufftext(r: ByteReader, st: Dm2State) -> None:
    """string: a console command for the client; recorded, never executed."""
    st.cols.add_event(st.frame, "stufftext", client=st.playernum, text=r.string())


def parse_layout(r: ByteReader, st: Dm2State) -> None:
    """string: the scoreboard / help layout program."""
    st.cols.add_event(st.frame, "layout", client=st.playernum, text=r.string())


def parse_obituary(text: str, names: dict[int, str]) -> tuple[int, int, str] | None:
    """``(attacker, target, means)`` of a baseq2 death message, else None.

    ``names`` maps client number -> player name (from CS_PLAYERSKINS). The
    attacker is -1 for deaths by the world or by oneself. Names may contain
    spaces, so the longest name that fits wins.
    """
    line = text.rstrip("\n")
    by_name = sorted(((n, c) for c, n in names.items() if n), key=lambda nc: -len(nc[0]))
    for victim, vc in by_name:
        if not line.startswith(victim + " "):
            continue
        rest = line[len(victim) + 1:]
        if rest.endswith(".") and rest[:-1] in OBITUARY_SOLO:
            return -1, vc, OBITUARY_SOLO[rest[:-1]]
        for (msg, suffix), means in OBITUARY_KILL.items():
            if not (rest.startswith(msg + " ") and rest.endswith(suffix)):
                continue
            killer = rest[len(msg) + 1:len(rest) - len(suffix)]
            for name, kc in by_name:
                if name == killer:
                    return kc, vc, means
    return None


# ---- sounds and effects -----------------------------------------------------

def parse_sound(r: ByteReader, st: Dm2State) -> None:
    """u8 flags, u8 sound, [u8 volume] [u8 attenuation] [u8 offset] [u16 ent<<3|chan] [pos]."""
    flags = r.u8()
    index = r.u8()
    if flags & _SND_VOLUME:
        r.u8()
    if flags & _SND_ATTN:
        r.u8()
    if flags & _SND_OFFSET:
        r.u8()
    entity = None
    if flags & _SND_ENT:
        at = r.offset
        entity = _check_entity(r.u16() >> 3, at, "svc_sound")
    x = y = z = None
    if flags & _SND_POS:
        x, y, z = r.pos()
    name = st.cols.configstrings[CS_SOUNDS + index] if index < MAX_SOUNDS else None
    st.cols.add_event(st.frame, "sound", text=name, level=flags, index=index, entity=entity,
                      x=x, y=y, z=z)


def parse_temp_entity(r: ByteReader, st: Dm2State) -> None:
    """u8 type, then the type's payload (``protocol.TE_PAYLOADS``)."""
    at = r.offset
    kind = r.u8()
    layout = TE_PAYLOADS.get(kind)
    if layout is None:
        raise DemoError(f"temp entity type {kind} has no protocol-34 layout", at)
    first_pos = None
    entity = None
    for code in layout:
        if code == "p":
            p = r.pos3()
            first_pos = first_pos or p
        elif code == "s":
            v = r.i16()
            entity = v if entity is None else entity
        else:  # "b" byte, "d" direction index
            r.u8()
    if kind == TE.STEAM and entity != -1:
        r.i32()  # sustain end time of a long-lived effect
    x = y = z = None
    if first_pos is not None:
        x, y, z = (v * COORD_SCALE for v in first_pos)
    st.cols.add_event(st.frame, "temp_entity", text=_TE_NAMES.get(kind), level=kind,
                      entity=entity, x=x, y=y, z=z)


def parse_muzzleflash(r: ByteReader, st: Dm2State) -> None:
    """i16 entity, u8 weapon (| MZ_SILENCED): a player's weapon fired."""
    at = r.offset
    entity = _check_entity(r.i16(), at, "svc_muzzleflash", low=1)
    weapon = r.u8()
    client = entity - 1 if entity <= st.maxclients() else None
    st.cols.add_event(st.frame, "muzzleflash", client=client, text="player", level=weapon,
                      entity=entity)


def parse_muzzleflash2(r: ByteReader, st: Dm2State) -> None:
    """i16 entity, u8 flash number: a monster's weapon fired."""
    at = r.offset
    entity = _check_entity(r.i16(), at, "svc_muzzleflash2", low=1)
    st.cols.add_event(st.frame, "muzzleflash", text="monster", level=r.u8(), entity=entity)


# ---- frames -----------------------------------------------------------------

def parse_frame(r: ByteReader, st: Dm2State) -> None:
    """i32 serverframe, i32 deltaframe, u8 suppress, u8 n + n areabits; then playerinfo
    and packetentities, both deltas against frame ``deltaframe`` (``Dm2State.decode_frame``)."""
    at = r.offset
    serverframe = r.i32()
    deltaframe = r.i32()
    r.u8()  # suppress count (rate-dropped packets)
    r.skip(r.u8())  # areabits
    st.decode_frame(r, serverframe, deltaframe, at)


def parse_out_of_place(r: ByteReader, st: Dm2State) -> None:
    """svc_playerinfo / svc_packetentities outside an svc_frame."""
    raise DemoError("frame data outside svc_frame", r.offset - 1)


Parser = Callable[[ByteReader, "Dm2State"], None]

DISPATCH: dict[int, Parser] = {
    Svc.MUZZLEFLASH: parse_muzzleflash,
    Svc.MUZZLEFLASH2: parse_muzzleflash2,
    Svc.TEMP_ENTITY: parse_temp_entity,
    Svc.LAYOUT: parse_layout,
    Svc.INVENTORY: parse_inventory,
    Svc.NOP: parse_nop,
    Svc.DISCONNECT: parse_disconnect,
    Svc.RECONNECT: parse_reconnect,
    Svc.SOUND: parse_sound,
    Svc.PRINT: parse_print,
    Svc.STUFFTEXT: parse_stufftext,
    Svc.SERVERDATA: parse_serverdata,
    Svc.CONFIGSTRING: parse_configstring,
    Svc.SPAWNBASELINE: parse_spawnbaseline,
    Svc.CENTERPRINT: parse_centerprint,
    Svc.DOWNLOAD: parse_download,
    Svc.PLAYERINFO: parse_out_of_place,
    Svc.PACKETENTITIES: parse_out_of_place,
    Svc.DELTAPACKETENTITIES: parse_out_of_place,
    Svc.FRAME: parse_frame,
}
#: list form for the hot loop: op -> parser or None
DISPATCH_LIST: list[Parser | None] = [DISPATCH.get(op) for op in range(256)]
