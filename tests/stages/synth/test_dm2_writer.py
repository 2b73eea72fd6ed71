"""The .dm2 writer: primitives, framing, and the vectorized delta encoders against a scalar gold.

The gold encoders below are written per entity / per frame with ByteWriter,
straight from id Software's MSG_WriteDeltaEntity and
SV_WritePlayerstateToClient; the numpy encoders must produce the same bytes.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from writer_strategies import demo_models, random_model

from stages.demo.bytereader import ByteReader
from stages.synth.demo_model import ENTITY_FIELDS, PLAYER_FIELDS, PlayerTrack
from stages.demo.protocol import PS, U, Svc
from stages.synth.delta_encode import encode_packetentities, encode_playerinfo
from stages.synth.dm2_writer import MAX_BLOCK, ByteWriter, encode_dm2

# --------------------------------------------------------------------------
# primitives
# --------------------------------------------------------------------------


def test_primitives_exact_bytes():
    w = ByteWriter()
    w.u8(255)
    w.i8(-1)
    w.i16(-2)
    w.u16(0xBEEF)
    w.i32(-1)
    w.string("q2dm1")
    assert bytes(w.buf) == b"\xff\xff\xfe\xff\xef\xbe\xff\xff\xff\xffq2dm1\x00"


@pytest.mark.parametrize("deg, wire", [(0.0, 0), (90.0, 16384), (-90.0, -16384), (180.0, -32768),
                                       (-180.0, -32768), (359.998, 0), (359.9945, -1), (45.0, 8192)])
def test_angle16_wraps_to_signed_short(deg, wire):
    w = ByteWriter()
    w.angle16(deg)
    assert struct.unpack("<h", w.buf)[0] == wire


@pytest.mark.parametrize("x, wire", [(0.0, 0), (1.125, 9), (-0.125, -1), (4095.875, 32767)])
def test_coord_is_eighth_units(x, wire):
    w = ByteWriter()
    w.coord(x)
    assert struct.unpack("<h", w.buf)[0] == wire


def test_string_refuses_nul():
    with pytest.raises(ValueError):
        ByteWriter().string("a\0b")


@given(st.lists(st.tuples(st.integers(0, 255), st.integers(-32768, 32767),
                          st.integers(-2**31, 2**31 - 1), st.text("abc XYZ\\/.\n", max_size=20)),
                max_size=20))
def test_primitives_read_back(values):
    w = ByteWriter()
    for b, s, l, text in values:
        w.u8(b)
        w.i16(s)
        w.i32(l)
        w.string(text)
    r = ByteReader(bytes(w.buf))
    assert [(r.u8(), r.i16(), r.i32(), r.string()) for _ in values] == values
    assert r.remaining == 0


# --------------------------------------------------------------------------
# gold scalar encoders (one entity / one playerstate at a time)
# --------------------------------------------------------------------------


def gold_entity(w: ByteWriter, number: int, cur: dict, ref: dict, force: bool,
                remove: bool = False) -> None:
    """MSG_WriteDeltaEntity, with the short-width limit of signed reads (< 0x8000)."""
    bits = 0
    if remove:
        bits = U.REMOVE
    else:
        for k, bit in enumerate((U.ORIGIN1, U.ORIGIN2, U.ORIGIN3)):
            if cur["origin"][k] != ref["origin"][k]:
                bits |= bit
        for k, bit in enumerate((U.ANGLE1, U.ANGLE2, U.ANGLE3)):
            if cur["angles"][k] != ref["angles"][k]:
                bits |= bit
        for name, b8, b16 in (("skin", U.SKIN8, U.SKIN16), ("effects", U.EFFECTS8, U.EFFECTS16),
                              ("renderfx", U.RENDERFX8, U.RENDERFX16)):
            if cur[name] != ref[name]:
                v = cur[name]
                bits |= b8 if 0 <= v < 0x100 else b16 if 0 <= v < 0x8000 else b8 | b16
        if cur["frame"] != ref["frame"]:
            bits |= U.FRAME8 if 0 <= cur["frame"] < 256 else U.FRAME16
        if cur["event"]:
            bits |= U.EVENT
        for name, bit in (("modelindex", U.MODEL), ("modelindex2", U.MODEL2),
                          ("modelindex3", U.MODEL3), ("modelindex4", U.MODEL4),
                          ("sound", U.SOUND), ("solid", U.SOLID)):
            if cur[name] != ref[name]:
                bits |= bit
        if not bits and not force:
            return
    if number >= 256:
        bits |= U.NUMBER16
    if bits & 0xFF000000:
        bits |= U.MOREBITS3 | U.MOREBITS2 | U.MOREBITS1
    elif bits & 0x00FF0000:
        bits |= U.MOREBITS2 | U.MOREBITS1
    elif bits & 0x0000FF00:
        bits |= U.MOREBITS1
    w.u8(bits & 0xFF)
    for k in (1, 2, 3):
        if bits & (U.MOREBITS1, U.MOREBITS2, U.MOREBITS3)[k - 1]:
            w.u8((bits >> (8 * k)) & 0xFF)
    (w.i16 if bits & U.NUMBER16 else w.u8)(number)
    for name, bit in (("modelindex", U.MODEL), ("modelindex2", U.MODEL2),
                      ("modelindex3", U.MODEL3), ("modelindex4", U.MODEL4)):
        if bits & bit:
            w.u8(cur[name])
    if bits & U.FRAME8:
        w.u8(cur["frame"])
    if bits & U.FRAME16:
        w.i16(cur["frame"])
    for name, b8, b16 in (("skin", U.SKIN8, U.SKIN16), ("effects", U.EFFECTS8, U.EFFECTS16),
                          ("renderfx", U.RENDERFX8, U.RENDERFX16)):
        if bits & b8 and bits & b16:
            w.i32(cur[name])
        elif bits & b8:
            w.u8(cur[name])
        elif bits & b16:
            w.i16(cur[name])
    for k, bit in enumerate((U.ORIGIN1, U.ORIGIN2, U.ORIGIN3)):
        if bits & bit:
            w.i16(cur["origin"][k])
    for k, bit in enumerate((U.ANGLE1, U.ANGLE2, U.ANGLE3)):
        if bits & bit:
            w.u8(cur["angles"][k])
    if bits & U.SOUND:
        w.u8(cur["sound"])
    if bits & U.EVENT:
        w.u8(cur["event"])
    if bits & U.SOLID:
        w.i16(cur["solid"])


def gold_packetentities(model, i: int) -> bytes:
    """SV_EmitPacketEntities for frame ``i``: merge of the delta frame's and this frame's lists."""
    ents, base = model.entities, model.baselines
    bi = model.delta_index()[i]
    row = lambda track, f, e: {n: getattr(track, n)[f, e].tolist() for n in ENTITY_FIELDS}  # noqa: E731
    zero = {n: (0 if not shape else [0] * shape[0]) for n, (shape, _) in ENTITY_FIELDS.items()}
    w = ByteWriter()
    for e, number in enumerate(ents.numbers.tolist()):
        now = ents.present[i, e]
        before = bi >= 0 and ents.present[bi, e]
        if now and before:
            gold_entity(w, number, row(ents, i, e), row(ents, bi, e), force=False)
        elif now:
            ref = row(base, 0, e) if base.present[0, e] else zero
            gold_entity(w, number, row(ents, i, e), ref, force=True)
        elif before:
            gold_entity(w, number, {}, {}, force=True, remove=True)
    return bytes(w.buf)


def gold_playerinfo(cur: dict, ref: dict) -> bytes:
    """SV_WritePlayerstateToClient: flag word, changed fields in order, stat mask, stats."""
    order = [("pm_type", PS.M_TYPE), ("origin", PS.M_ORIGIN), ("velocity", PS.M_VELOCITY),
             ("pm_time", PS.M_TIME), ("pm_flags", PS.M_FLAGS), ("gravity", PS.M_GRAVITY),
             ("delta_angles", PS.M_DELTA_ANGLES), ("viewoffset", PS.VIEWOFFSET),
             ("viewangles", PS.VIEWANGLES), ("kick_angles", PS.KICKANGLES),
             ("gunindex", PS.WEAPONINDEX)]
    bits = 0
    for name, bit in order + [("blend", PS.BLEND), ("fov", PS.FOV), ("rdflags", PS.RDFLAGS)]:
        if cur[name] != ref[name]:
            bits |= bit
    if any(cur[n] != ref[n] for n in ("gunframe", "gunoffset", "gunangles")):
        bits |= PS.WEAPONFRAME
    w = ByteWriter()
    w.u8(Svc.PLAYERINFO)
    w.u16(bits)
    put = {np.uint8: w.u8, np.int8: w.i8, np.int16: w.i16}
    fields = [n for n, _ in order] + ["gunframe", "gunoffset", "gunangles", "blend", "fov",
                                      "rdflags"]
    for name in fields:
        bit = dict(order + [("gunframe", PS.WEAPONFRAME), ("gunoffset", PS.WEAPONFRAME),
                            ("gunangles", PS.WEAPONFRAME), ("blend", PS.BLEND),
                            ("fov", PS.FOV), ("rdflags", PS.RDFLAGS)])[name]
        if bits & bit:
            value = cur[name]
            for v in value if isinstance(value, list) else [value]:
                put[PLAYER_FIELDS[name][1]](v)
    mask = sum(1 << k for k in range(32) if cur["stats"][k] != ref["stats"][k])
    w.u32(mask)
    for k in range(32):
        if mask >> k & 1:
            w.i16(cur["stats"][k])
    return bytes(w.buf)


def _split(data: np.ndarray, lengths: np.ndarray) -> list[bytes]:
    ends = np.cumsum(lengths)
    return [data[e - n:e].tobytes() for e, n in zip(ends, lengths)]


@settings(max_examples=60, deadline=None)
@given(demo_models())
def test_vectorized_encoders_match_gold(model):
    base = model.delta_index()
    ref = PlayerTrack.zeros(model.n_frames)
    for name in PLAYER_FIELDS:
        getattr(ref, name)[base >= 0] = getattr(model.player, name)[base[base >= 0]]
    pi = _split(*encode_playerinfo(model.player, ref))
    pe = _split(*encode_packetentities(model.entities, model.baselines, base))
    for i in range(model.n_frames):
        cur = {n: getattr(model.player, n)[i].tolist() for n in PLAYER_FIELDS}
        old = {n: getattr(ref, n)[i].tolist() for n in PLAYER_FIELDS}
        assert pi[i] == gold_playerinfo(cur, old), f"playerinfo of frame {i}"
        assert pe[i] == gold_packetentities(model, i), f"packetentities of frame {i}"


# --------------------------------------------------------------------------
# file framing
# --------------------------------------------------------------------------


def _blocks(data: bytes) -> list[bytes]:
    out, at = [], 0
    while True:
        (n,) = struct.unpack_from("<i", data, at)
        at += 4
        if n == -1:
            assert at == len(data), "bytes after the -1 terminator"
            return out
        out.append(data[at:at + n])
        at += n


def test_framing_header_then_one_block_per_written_frame():
    model = random_model(seed=7, n_frames=30, n_ents=5, p_nodelta=0.1, p_drop=0.2, max_back=3)
    model.configstrings.update({1000 + k: "x" * 60 for k in range(60)})  # > one block of them
    blocks = _blocks(encode_dm2(model))
    first = blocks[0]
    assert first[0] == Svc.SERVERDATA and struct.unpack_from("<i", first, 1)[0] == 34
    head = [b for b in blocks if Svc.FRAME not in b[:1] and not b.startswith(b"\x0a")]
    frames = blocks[len(blocks) - int((~model.dropped).sum()):]
    assert len(head) >= 3 and all(len(b) <= MAX_BLOCK for b in blocks[:len(blocks) - len(frames)])
    written = model.serverframes[~model.dropped]
    for block, sf in zip(frames, written):
        at = 0
        if block[0] == Svc.PRINT:  # reliable data comes first
            at = block.index(b"\0", 2) + 1
        assert block[at] == Svc.FRAME
        assert struct.unpack_from("<i", block, at + 1)[0] == sf


def test_delta_outside_window_is_refused():
    model = random_model(seed=1, n_frames=20, n_ents=1, p_nodelta=0, p_drop=0, max_back=1)
    model.deltaframes[19] = model.serverframes[2]  # 17 back: no client still holds it
    with pytest.raises(ValueError, match="not a frame 1..15 back"):
        encode_dm2(model)
