"""Wire-level units of the .dm2 decoder on hand-built bytes (layouts from cl_ents.c)."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from stages.demo import fastmessages, fastwire
from stages.demo.bytereader import ByteReader, DemoError
from stages.demo.delta import (E, ENTITY_ZERO, P, PLAYER_ZERO, STATS0, carry_over, parse_delta_entity,
                               parse_entity_bits, parse_playerstate)
from stages.demo.messages import parse_obituary
from stages.demo.protocol import PS, TE, TE_PAYLOADS, U


def test_bytereader_offsets_and_errors():
    r = ByteReader(b"\x00\x01\xff\xfeab\x00", start=1)
    assert (r.u8(), r.i16(), r.string(), r.remaining) == (1, -257, "ab", 0)
    with pytest.raises(DemoError) as exc:
        r.u8()
    assert exc.value.offset == 7
    with pytest.raises(DemoError) as exc:
        ByteReader(b"abc").string()
    assert exc.value.offset == 0 and "unterminated" in exc.value.message


def test_entity_bits_four_bytes_and_number16():
    # byte0: MOREBITS1 | ORIGIN1; byte1: MOREBITS2 | NUMBER16; byte2: MOREBITS3; byte3: SOLID>>24
    raw = bytes([0x81, 0x81, 0x80, 0x08]) + struct.pack("<H", 700)
    number, bits = parse_entity_bits(ByteReader(raw))
    assert number == 700
    assert bits == U.MOREBITS1 | U.ORIGIN1 | U.MOREBITS2 | U.NUMBER16 | U.MOREBITS3 | U.SOLID


def test_delta_entity_field_order_and_sizes():
    """Fields in cl_ents.c order: model, frame, skin (8+16 = i32), effects, renderfx,
    origin, angles (signed byte), old_origin, sound, event, solid."""
    bits = (U.MODEL | U.FRAME8 | U.SKIN8 | U.SKIN16 | U.EFFECTS8 | U.ORIGIN1 | U.ORIGIN3
            | U.ANGLE2 | U.SOUND | U.EVENT | U.SOLID)
    raw = (bytes([7, 3]) + struct.pack("<i", -5) + bytes([0x40]) + struct.pack("<hh", 80, -16)
           + struct.pack("<b", -64) + bytes([9, 2]) + struct.pack("<H", 40000))
    base = list(ENTITY_ZERO)
    base[E["origin_y"]] = 24
    s = parse_delta_entity(ByteReader(raw), tuple(base), int(bits))
    assert (s[E["modelindex"]], s[E["frame"]], s[E["skin"]], s[E["effects"]]) == (7, 3, -5, 0x40)
    assert (s[E["origin_x"]], s[E["origin_y"]], s[E["origin_z"]]) == (80, 24, -16)
    assert s[E["angle_y"]] == -64 and (s[E["sound"]], s[E["event"]], s[E["solid"]]) == (9, 2, 40000)
    assert (s[E["old_origin_x"]], s[E["old_origin_y"]]) == (0, 24)  # the base origin
    # the compiled composite reads the same bytes to the same state
    rows = np.zeros((2, len(ENTITY_ZERO)), np.int64)
    rows[1, E["origin_y"]] = 24
    end = fastwire.delta_entity(np.frombuffer(raw + b"\0" * 64, np.uint8), 0, int(bits), rows, 1)
    assert end == len(raw) and tuple(rows[1]) == s and not rows[0].any()


def test_carry_over_clears_event_and_lerp_origin():
    s = list(ENTITY_ZERO)
    s[E["origin_x"]], s[E["event"]] = 8, 3
    c = carry_over(tuple(s))
    assert c[E["event"]] == 0 and c[E["old_origin_x"]] == 8


def test_playerstate_order_blend_after_gun():
    flags = PS.M_ORIGIN | PS.VIEWANGLES | PS.WEAPONINDEX | PS.WEAPONFRAME | PS.BLEND | PS.FOV
    raw = (struct.pack("<H", int(flags)) + struct.pack("<hhh", 8, -8, 400)
           + struct.pack("<hhh", -16384, 16384, 0) + bytes([5, 11]) + bytes(6) + bytes([1, 2, 3, 4, 90])
           + struct.pack("<I", (1 << 1) | (1 << 14)) + struct.pack("<hh", 100, 7))
    s = parse_playerstate(ByteReader(raw), PLAYER_ZERO)
    assert (s[P["origin_x"]], s[P["origin_z"]], s[P["pitch"]], s[P["yaw"]]) == (8, 400, -16384, 16384)
    assert (s[P["gunindex"]], s[P["gunframe"]], s[P["blend_a"]], s[P["fov"]]) == (5, 11, 4, 90)
    assert (s[STATS0 + 1], s[STATS0 + 14]) == (100, 7)
    rows = np.zeros((1, len(PLAYER_ZERO)), np.int64)
    assert fastwire.playerstate(np.frombuffer(raw + b"\0" * 128, np.uint8), 0, rows, 0) == len(raw)
    assert tuple(rows[0]) == s


def test_temp_entity_payload_sizes():
    """cl_tent.c: railtrail two positions (12 bytes), splash count+pos+dir+color (9),
    grapple entity + three positions (20), steam 13 bytes + i32 when id != -1."""
    size = {t: int(fastmessages.TE_SIZE[t]) for t in TE_PAYLOADS}
    assert (size[TE.RAILTRAIL], size[TE.SPLASH], size[TE.GRAPPLE_CABLE], size[TE.STEAM]) == (12, 9, 20, 13)
    assert TE.FLAME not in TE_PAYLOADS and fastmessages.TE_SIZE[TE.FLAME] == -1


@pytest.mark.parametrize("text,expected", [
    ("shloo was railed by claire\n", (2, 1, "railgun")),
    ("big bad wolf ate claire's rocket\n", (2, 3, "rocket")),
    ("claire cratered.\n", (-1, 2, "falling")),
    ("claire tripped on her own grenade.\n", (-1, 2, "grenade_splash")),
    ("claire: was railed by shloo\n", None),  # a chat line, not a death message
    ("nobody was railed by claire\n", None),
])
def test_obituaries(text, expected):
    names = {1: "shloo", 2: "claire", 3: "big bad wolf", 4: "big"}
    assert parse_obituary(text, names) == expected
