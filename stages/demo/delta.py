"""Entity-state and player-state delta decoding (protocol 34), over a ByteReader.

States are flat tuples of raw wire integers (coords in 1/8 units, entity
angles as signed bytes, view angles as i16) in the field order of
``ENTITY_FIELDS`` / ``PLAYER_FIELDS``. Tuples are immutable, so a frame can
share unchanged states with the frame it deltas from; units are applied to
whole columns at the end (``columns.py``), never per value.

The .mvd2 reader reuses these: ``parse_entity_bits`` + ``parse_delta_entity``
for packet entities and baselines, ``parse_playerstate`` for a protocol-34
style playerstate.
"""

from __future__ import annotations

from .bytereader import ByteReader
from .protocol import MAX_STATS, PS, U

ENTITY_FIELDS: tuple[str, ...] = (
    "modelindex", "modelindex2", "modelindex3", "modelindex4", "frame", "skin", "effects",
    "renderfx", "origin_x", "origin_y", "origin_z", "angle_x", "angle_y", "angle_z",
    "old_origin_x", "old_origin_y", "old_origin_z", "sound", "event", "solid",
)
E = {name: i for i, name in enumerate(ENTITY_FIELDS)}
ENTITY_ZERO: tuple[int, ...] = (0,) * len(ENTITY_FIELDS)

PLAYER_FIELDS: tuple[str, ...] = (
    "pm_type", "origin_x", "origin_y", "origin_z", "velocity_x", "velocity_y", "velocity_z",
    "pm_time", "pm_flags", "gravity", "delta_pitch", "delta_yaw", "delta_roll",
    "viewoffset_x", "viewoffset_y", "viewoffset_z", "pitch", "yaw", "roll",
    "kick_pitch", "kick_yaw", "kick_roll", "gunindex", "gunframe",
    "gunoffset_x", "gunoffset_y", "gunoffset_z", "gunangle_x", "gunangle_y", "gunangle_z",
    "blend_r", "blend_g", "blend_b", "blend_a", "fov", "rdflags",
) + tuple(f"stat{i}" for i in range(MAX_STATS))
P = {name: i for i, name in enumerate(PLAYER_FIELDS)}
STATS0 = P["stat0"]
PLAYER_ZERO: tuple[int, ...] = (0,) * len(PLAYER_FIELDS)

# plain ints: IntFlag arithmetic on the hot path is several times slower
_U_ANGLE1 = int(U.ANGLE1)
_U_ANGLE2 = int(U.ANGLE2)
_U_ANGLE3 = int(U.ANGLE3)
_U_EFFECTS16 = int(U.EFFECTS16)
_U_EFFECTS8 = int(U.EFFECTS8)
_U_EVENT = int(U.EVENT)
_U_FRAME16 = int(U.FRAME16)
_U_FRAME8 = int(U.FRAME8)
_U_MODEL = int(U.MODEL)
_U_MODEL2 = int(U.MODEL2)
_U_MODEL3 = int(U.MODEL3)
_U_MODEL4 = int(U.MODEL4)
_U_MOREBITS1 = int(U.MOREBITS1)
_U_MOREBITS2 = int(U.MOREBITS2)
_U_MOREBITS3 = int(U.MOREBITS3)
_U_NUMBER16 = int(U.NUMBER16)
_U_OLDORIGIN = int(U.OLDORIGIN)
_U_ORIGIN1 = int(U.ORIGIN1)
_U_ORIGIN2 = int(U.ORIGIN2)
_U_ORIGIN3 = int(U.ORIGIN3)
_U_RENDERFX16 = int(U.RENDERFX16)
_U_RENDERFX8 = int(U.RENDERFX8)
_U_SKIN16 = int(U.SKIN16)
_U_SKIN8 = int(U.SKIN8)
_U_SOLID = int(U.SOLID)
_U_SOUND = int(U.SOUND)
_PS_BLEND = int(PS.BLEND)
_PS_FOV = int(PS.FOV)
_PS_KICKANGLES = int(PS.KICKANGLES)
_PS_M_DELTA_ANGLES = int(PS.M_DELTA_ANGLES)
_PS_M_FLAGS = int(PS.M_FLAGS)
_PS_M_GRAVITY = int(PS.M_GRAVITY)
_PS_M_ORIGIN = int(PS.M_ORIGIN)
_PS_M_TIME = int(PS.M_TIME)
_PS_M_TYPE = int(PS.M_TYPE)
_PS_M_VELOCITY = int(PS.M_VELOCITY)
_PS_RDFLAGS = int(PS.RDFLAGS)
_PS_VIEWANGLES = int(PS.VIEWANGLES)
_PS_VIEWOFFSET = int(PS.VIEWOFFSET)
_PS_WEAPONFRAME = int(PS.WEAPONFRAME)
_PS_WEAPONINDEX = int(PS.WEAPONINDEX)

# field indices used on the hot path
_MODEL, _FRAME, _SKIN, _EFFECTS, _RENDERFX = (E["modelindex"], E["frame"], E["skin"],
                                             E["effects"], E["renderfx"])
_OX, _AX, _OLD, _SOUND, _EVENT, _SOLID = (E["origin_x"], E["angle_x"], E["old_origin_x"],
                                          E["sound"], E["event"], E["solid"])


def parse_entity_bits(r: ByteReader) -> tuple[int, int]:
    """Read an entity header; return ``(number, bits)`` (``U`` flags).

    One to four bytes of bits (each ``MOREBITS`` announces the next), then
    the number as u8, or u16 under ``U.NUMBER16``.
    """
    bits = r.u8()
    if bits & _U_MOREBITS1:
        bits |= r.u8() << 8
        if bits & _U_MOREBITS2:
            bits |= r.u8() << 16
            if bits & _U_MOREBITS3:
                bits |= r.u8() << 24
    number = r.u16() if bits & _U_NUMBER16 else r.u8()
    return number, bits


def _sized(r: ByteReader, bits: int, b8: int, b16: int, old: int) -> int:
    """A field sent as u8, u16 or (both bits) i32 (skin, effects, renderfx)."""
    both = b8 | b16
    if bits & both == both:
        return r.i32()
    if bits & b8:
        return r.u8()
    if bits & b16:
        return r.u16()
    return old


def parse_delta_entity(r: ByteReader, base: tuple[int, ...], bits: int, *,
                       long_solid: bool = False) -> tuple[int, ...]:
    """Apply the fields named by ``bits`` to ``base``; return the new state.

    As in the id client, ``old_origin`` starts as the base origin and
    ``event`` is zero unless sent, so an entity carried over unchanged is
    ``parse_delta_entity(r, base, 0)`` (which reads nothing). ``long_solid``
    reads solid as i32 (Q2PRO MVD flag); protocol 34 sends u16.
    """
    s = list(base)
    s[_OLD:_OLD + 3] = s[_OX:_OX + 3]
    s[_EVENT] = 0
    if not bits:
        return tuple(s)
    if bits & _U_MODEL:
        s[_MODEL] = r.u8()
    if bits & _U_MODEL2:
        s[_MODEL + 1] = r.u8()
    if bits & _U_MODEL3:
        s[_MODEL + 2] = r.u8()
    if bits & _U_MODEL4:
        s[_MODEL + 3] = r.u8()
    if bits & _U_FRAME8:
        s[_FRAME] = r.u8()
    if bits & _U_FRAME16:
        s[_FRAME] = r.i16()
    s[_SKIN] = _sized(r, bits, _U_SKIN8, _U_SKIN16, s[_SKIN])
    s[_EFFECTS] = _sized(r, bits, _U_EFFECTS8, _U_EFFECTS16, s[_EFFECTS])
    s[_RENDERFX] = _sized(r, bits, _U_RENDERFX8, _U_RENDERFX16, s[_RENDERFX])
    if bits & _U_ORIGIN1:
        s[_OX] = r.i16()
    if bits & _U_ORIGIN2:
        s[_OX + 1] = r.i16()
    if bits & _U_ORIGIN3:
        s[_OX + 2] = r.i16()
    if bits & _U_ANGLE1:
        s[_AX] = r.i8()
    if bits & _U_ANGLE2:
        s[_AX + 1] = r.i8()
    if bits & _U_ANGLE3:
        s[_AX + 2] = r.i8()
    if bits & _U_OLDORIGIN:
        s[_OLD:_OLD + 3] = r.pos3()
    if bits & _U_SOUND:
        s[_SOUND] = r.u8()
    if bits & _U_EVENT:
        s[_EVENT] = r.u8()
    if bits & _U_SOLID:
        s[_SOLID] = r.i32() if long_solid else r.u16()
    return tuple(s)


def carry_over(state: tuple[int, ...]) -> tuple[int, ...]:
    """State of an entity not listed in a frame: its base with no event, old_origin = origin."""
    if state[_EVENT] == 0 and state[_OLD:_OLD + 3] == state[_OX:_OX + 3]:
        return state
    s = list(state)
    s[_OLD:_OLD + 3] = s[_OX:_OX + 3]
    s[_EVENT] = 0
    return tuple(s)


# playerstate field indices
_PT, _PO, _PV, _PTIME, _PFL, _PGRAV, _PDA = (P["pm_type"], P["origin_x"], P["velocity_x"],
                                             P["pm_time"], P["pm_flags"], P["gravity"],
                                             P["delta_pitch"])
_VOFS, _VANG, _KICK, _GUN, _GFRAME, _GOFS, _GANG = (P["viewoffset_x"], P["pitch"], P["kick_pitch"],
                                                    P["gunindex"], P["gunframe"],
                                                    P["gunoffset_x"], P["gunangle_x"])
_BLEND, _FOV, _RDF = P["blend_r"], P["fov"], P["rdflags"]


def _i8x3(r: ByteReader) -> list[int]:
    return [r.i8(), r.i8(), r.i8()]


def _i16x3(r: ByteReader) -> list[int]:
    return [r.i16(), r.i16(), r.i16()]


def parse_playerstate(r: ByteReader, base: tuple[int, ...]) -> tuple[int, ...]:
    """Read a protocol-34 ``svc_playerinfo`` body as a delta against ``base``.

    ``base`` is the playerstate of the delta frame, or ``PLAYER_ZERO`` when
    the frame has no delta. Stats are a u32 mask then one i16 per set bit.
    """
    s = list(base)
    flags = r.u16()
    if flags & _PS_M_TYPE:
        s[_PT] = r.u8()
    if flags & _PS_M_ORIGIN:
        s[_PO:_PO + 3] = _i16x3(r)
    if flags & _PS_M_VELOCITY:
        s[_PV:_PV + 3] = _i16x3(r)
    if flags & _PS_M_TIME:
        s[_PTIME] = r.u8()
    if flags & _PS_M_FLAGS:
        s[_PFL] = r.u8()
    if flags & _PS_M_GRAVITY:
        s[_PGRAV] = r.i16()
    if flags & _PS_M_DELTA_ANGLES:
        s[_PDA:_PDA + 3] = _i16x3(r)
    if flags & _PS_VIEWOFFSET:
        s[_VOFS:_VOFS + 3] = _i8x3(r)
    if flags & _PS_VIEWANGLES:
        s[_VANG:_VANG + 3] = _i16x3(r)
    if flags & _PS_KICKANGLES:
        s[_KICK:_KICK + 3] = _i8x3(r)
    if flags & _PS_WEAPONINDEX:
        s[_GUN] = r.u8()
    if flags & _PS_WEAPONFRAME:
        s[_GFRAME] = r.u8()
        s[_GOFS:_GOFS + 3] = _i8x3(r)
        s[_GANG:_GANG + 3] = _i8x3(r)
    if flags & _PS_BLEND:
        s[_BLEND:_BLEND + 4] = [r.u8(), r.u8(), r.u8(), r.u8()]
    if flags & _PS_FOV:
        s[_FOV] = r.u8()
    if flags & _PS_RDFLAGS:
        s[_RDF] = r.u8()
    parse_stats(r, s)
    return tuple(s)


def parse_stats(r: ByteReader, s: list[int]) -> None:
    """u32 mask, then an i16 for each set bit, into ``s[STATS0 + i]``."""
    mask = r.u32()
    i = 0
    while mask:
        if mask & 1:
            s[STATS0 + i] = r.i16()
        mask >>= 1
        i += 1
