"""Compiled fast path of the .dm2 decoder (numba), same shape as the Python one.

``scan`` walks the blocks and messages of a whole .dm2 in one compiled loop:
it decodes every ``svc_frame`` (playerstate and packet entities against the
16-frame ring, exactly as ``dm2.Dm2State.decode_frame``) straight into numpy
arrays, and for every other message records only where it is, skipping it by
its exact wire length. The rare messages (configstrings, prints, sounds, temp
entities...) are then parsed by the Python parsers of ``messages.py``.

Primitives are one small function each taking ``(buf, offset)``. Bounds are
checked once per message or composite (the buffer is padded so a composite
may overrun harmlessly before the check); any fault returns an error code and
offset, and ``dm2.decode_dm2`` then decodes the file with the Python path,
which names the exact fault. So the fast path only ever handles files it can
decode to the end, and its tables equal the Python path's (tested).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .delta import E, ENTITY_FIELDS, P, PLAYER_FIELDS, STATS0
from .protocol import MAX_EDICTS, MAX_MSGLEN, PROTOCOL_VERSION_DEFAULT, TE, TE_PAYLOADS, Svc

NE, NP = len(ENTITY_FIELDS), len(PLAYER_FIELDS)
PAD = 1024  # zero bytes after the file: a composite may read this far before its check

OK, END, ERR = 0, 1, 2

# temp entity payload sizes (-1: no layout); STEAM adds an i32 when its id != -1
_SIZES = {"p": 6, "d": 1, "b": 1, "s": 2}
_CODES = {"p": 1, "d": 2, "b": 3, "s": 4}
TE_SIZE = np.full(256, -1, dtype=np.int64)
TE_CODES = np.zeros((256, 8), dtype=np.int64)  # field codes in wire order, 0 = end
for _t, _layout in TE_PAYLOADS.items():
    TE_SIZE[_t] = sum(_SIZES[c] for c in _layout)
    TE_CODES[_t, :len(_layout)] = [_CODES[c] for c in _layout]
NONE = -(1 << 40)  # "no value" in the side-message fields
SIDE_WIDTH = 11  # op, start, block end, frames before, offset after, 6 fields
_TE_STEAM = int(TE.STEAM)

# ---- primitives: (buf, offset) -> value ------------------------------------


@njit(cache=True)
def u8(b, o):
    return np.int64(b[o])


@njit(cache=True)
def i8(b, o):
    v = np.int64(b[o])
    return v - 256 if v >= 128 else v


@njit(cache=True)
def u16(b, o):
    return np.int64(b[o]) | (np.int64(b[o + 1]) << 8)


@njit(cache=True)
def i16(b, o):
    v = u16(b, o)
    return v - 65536 if v >= 32768 else v


@njit(cache=True)
def u32(b, o):
    return u16(b, o) | (u16(b, o + 2) << 16)


@njit(cache=True)
def i32(b, o):
    v = u32(b, o)
    return v - 4294967296 if v >= 2147483648 else v


@njit(cache=True)
def string_end(b, o, end):
    """Offset after the NUL ending the string at ``o``; -1 if none before ``end``."""
    while o < end:
        if b[o] == 0:
            return o + 1
        o += 1
    return -1


# ---- composites ---------------------------------------------------------------


@njit(cache=True)
def entity_bits(b, o):
    """-> (number, bits, offset after the header)."""
    bits = u8(b, o)
    o += 1
    if bits & 0x80:
        bits |= u8(b, o) << 8
        o += 1
        if bits & 0x8000:
            bits |= u8(b, o) << 16
            o += 1
            if bits & 0x800000:
                bits |= u8(b, o) << 24
                o += 1
    if bits & 0x100:
        return u16(b, o), bits, o + 2
    return u8(b, o), bits, o + 1


@njit(cache=True)
def _sized(b, o, bits, b8, b16, old):
    if bits & b8 and bits & b16:
        return i32(b, o), o + 4
    if bits & b8:
        return u8(b, o), o + 1
    if bits & b16:
        return u16(b, o), o + 2
    return old, o


@njit(cache=True)
def delta_entity(b, o, bits, s):
    """Apply the fields of ``bits`` to state row ``s`` in place (as delta.parse_delta_entity)."""
    s[14], s[15], s[16] = s[8], s[9], s[10]
    s[18] = 0
    if bits & (1 << 11):
        s[0] = u8(b, o); o += 1
    if bits & (1 << 20):
        s[1] = u8(b, o); o += 1
    if bits & (1 << 21):
        s[2] = u8(b, o); o += 1
    if bits & (1 << 22):
        s[3] = u8(b, o); o += 1
    if bits & (1 << 4):
        s[4] = u8(b, o); o += 1
    if bits & (1 << 17):
        s[4] = i16(b, o); o += 2
    s[5], o = _sized(b, o, bits, 1 << 16, 1 << 25, s[5])
    s[6], o = _sized(b, o, bits, 1 << 14, 1 << 19, s[6])
    s[7], o = _sized(b, o, bits, 1 << 12, 1 << 18, s[7])
    if bits & (1 << 0):
        s[8] = i16(b, o); o += 2
    if bits & (1 << 1):
        s[9] = i16(b, o); o += 2
    if bits & (1 << 9):
        s[10] = i16(b, o); o += 2
    if bits & (1 << 10):
        s[11] = i8(b, o); o += 1
    if bits & (1 << 2):
        s[12] = i8(b, o); o += 1
    if bits & (1 << 3):
        s[13] = i8(b, o); o += 1
    if bits & (1 << 24):
        s[14], s[15], s[16] = i16(b, o), i16(b, o + 2), i16(b, o + 4); o += 6
    if bits & (1 << 26):
        s[17] = u8(b, o); o += 1
    if bits & (1 << 5):
        s[18] = u8(b, o); o += 1
    if bits & (1 << 27):
        s[19] = u16(b, o); o += 2
    return o


@njit(cache=True)
def _i16x3(b, o, s, k):
    s[k], s[k + 1], s[k + 2] = i16(b, o), i16(b, o + 2), i16(b, o + 4)
    return o + 6


@njit(cache=True)
def _i8x3(b, o, s, k):
    s[k], s[k + 1], s[k + 2] = i8(b, o), i8(b, o + 1), i8(b, o + 2)
    return o + 3


@njit(cache=True)
def playerstate(b, o, s):
    """Apply an svc_playerinfo body to row ``s`` in place (as delta.parse_playerstate)."""
    flags = u16(b, o)
    o += 2
    if flags & 1:
        s[0] = u8(b, o); o += 1
    if flags & 2:
        o = _i16x3(b, o, s, 1)
    if flags & 4:
        o = _i16x3(b, o, s, 4)
    if flags & 8:
        s[7] = u8(b, o); o += 1
    if flags & 16:
        s[8] = u8(b, o); o += 1
    if flags & 32:
        s[9] = i16(b, o); o += 2
    if flags & 64:
        o = _i16x3(b, o, s, 10)
    if flags & 128:
        o = _i8x3(b, o, s, 13)
    if flags & 256:
        o = _i16x3(b, o, s, 16)
    if flags & 512:
        o = _i8x3(b, o, s, 19)
    if flags & 4096:
        s[22] = u8(b, o); o += 1
    if flags & 8192:
        s[23] = u8(b, o); o += 1
        o = _i8x3(b, o, s, 24)
        o = _i8x3(b, o, s, 27)
    if flags & 1024:
        for k in range(4):
            s[30 + k] = u8(b, o + k)
        o += 4
    if flags & 2048:
        s[34] = u8(b, o); o += 1
    if flags & 16384:
        s[35] = u8(b, o); o += 1
    mask = u32(b, o)
    o += 4
    for k in range(32):
        if mask & (1 << k):
            s[STATS0 + k] = i16(b, o)
            o += 2
    return o


@njit(cache=True)
def _grow(a, need):
    if need <= a.shape[0]:
        return a
    new = np.empty((max(need, 2 * a.shape[0]),) + a.shape[1:], dtype=a.dtype)
    new[:a.shape[0]] = a
    return new


@njit(cache=True)
def _skip_message(b, op, o, end):
    """Offset after the non-frame message ``op`` whose payload starts at ``o``; -1 on a fault."""
    if op == 1 or op == 2:  # muzzleflash(2): i16 entity, u8
        e = i16(b, o)
        if e < 1 or e >= MAX_EDICTS:
            return -1
        return o + 3
    if op == 3:  # temp entity
        n = TE_SIZE[u8(b, o)]
        if n < 0:
            return -1
        if u8(b, o) == _TE_STEAM and i16(b, o + 1) != -1:
            n += 4
        return o + 1 + n
    if op == 4 or op == 11 or op == 15:  # layout, stufftext, centerprint
        return string_end(b, o, end)
    if op == 5:
        return o + 512
    if op == 6 or op == 7 or op == 8:
        return o
    if op == 9:  # sound
        flags = u8(b, o)
        o += 2
        o += (flags & 1) + ((flags >> 1) & 1) + ((flags >> 4) & 1)
        if flags & 8:
            if (u16(b, o) >> 3) >= MAX_EDICTS:
                return -1
            o += 2
        if flags & 4:
            o += 6
        return o
    if op == 10:  # print
        return string_end(b, o + 1, end)
    if op == 12:  # serverdata
        if i32(b, o) != PROTOCOL_VERSION_DEFAULT:
            return -1
        o = string_end(b, o + 9, end)
        if o < 0:
            return -1
        return string_end(b, o + 2, end)
    if op == 13:  # configstring
        return string_end(b, o + 2, end)
    if op == 16:  # download
        size = i16(b, o)
        if size < -1:
            return -1
        return o + 3 + max(size, 0)
    return -1


@njit(cache=True)
def side_fields(b, op, o, row):
    """Decoded fields of a muzzle flash, temp entity or sound at ``o`` into ``row[5:11]``.

    muzzleflash: entity, weapon; temp entity: type, first entity, first pos (x, y, z);
    sound: flags, index, entity, pos (x, y, z). Absent values are NONE.
    """
    row[5:11] = NONE
    if op == 1 or op == 2:
        row[5], row[6] = i16(b, o), u8(b, o + 2)
    elif op == 3:
        t = u8(b, o)
        row[5] = t
        o += 1
        for k in range(8):
            c = TE_CODES[t, k]
            if c == 0:
                break
            if c == 1:
                if row[7] == NONE:
                    row[7], row[8], row[9] = i16(b, o), i16(b, o + 2), i16(b, o + 4)
                o += 6
            elif c == 4:
                if row[6] == NONE:
                    row[6] = i16(b, o)
                o += 2
            else:
                o += 1
    elif op == 9:
        flags = u8(b, o)
        row[5], row[6] = flags, u8(b, o + 1)
        o += 2 + (flags & 1) + ((flags >> 1) & 1) + ((flags >> 4) & 1)
        if flags & 8:
            row[7] = u16(b, o) >> 3
            o += 2
        if flags & 4:
            row[8], row[9], row[10] = i16(b, o), i16(b, o + 2), i16(b, o + 4)


@njit(cache=True)
def scan(b, size):
    """Decode all frames of ``b[:size]`` (``b`` padded by PAD zero bytes).

    Returns ``(status, err_offset, frame_sf, frame_valid, frame_ps, frame_offset,
    n_frames, ent_frame, ent_num, ent_st, n_ents, side, n_side)``; ``side`` rows are
    (op, message offset, block end, frames decoded before it, offset after it,
    ``side_fields``).
    """
    ring_sf = np.full(16, -1, np.int64)
    ring_valid = np.zeros(16, np.bool_)
    ring_ps = np.zeros((16, NP), np.int32)
    ring_n = np.zeros(16, np.int64)
    ring_num = np.zeros((16, MAX_EDICTS), np.int64)
    ring_st = np.zeros((16, MAX_EDICTS, NE), np.int32)
    baselines = np.zeros((MAX_EDICTS, NE), np.int32)
    new_num = np.zeros(MAX_EDICTS, np.int64)
    new_st = np.zeros((MAX_EDICTS, NE), np.int32)
    ps = np.zeros(NP, np.int32)

    # capacities from the corpus (<= 1 frame per 16 bytes, ~0.4 entity rows per byte); grown if needed
    f_cap, e_cap = size // 16 + 16, size // 2 + 1024
    f_sf = np.empty(f_cap, np.int64)
    f_valid = np.empty(f_cap, np.bool_)
    f_ps = np.empty((f_cap, NP), np.int32)
    e_frame = np.empty(e_cap, np.int32)
    e_num = np.empty(e_cap, np.int16)
    e_st = np.empty((e_cap, NE), np.int32)
    f_off = np.empty(f_cap, np.int64)
    side = np.empty((256, SIDE_WIDTH), np.int64)
    nf = ne = ns = 0
    seen_serverdata = False
    at = 0
    while True:
        if at + 4 > size:
            return ERR, at, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
        n = i32(b, at)
        if n == -1:
            return OK, at, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
        if n < 0 or n > MAX_MSGLEN or at + 4 + n > size:
            return ERR, at, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
        o = at + 4
        end = o + n
        while o < end:
            op = u8(b, o)
            if (op != 12) == (not seen_serverdata) or op == 0 or op > 20 or (17 <= op <= 19):
                return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
            if op != 20:
                if op == 12:
                    seen_serverdata = True
                nxt = _skip_message(b, op, o + 1, end)
                if op == 14:  # spawnbaseline: kept here too, frames delta from it
                    num, bits, nxt = entity_bits(b, o + 1)
                    if num >= MAX_EDICTS:
                        return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
                    baselines[num, :] = 0
                    nxt = delta_entity(b, nxt, bits, baselines[num])
                if nxt < 0 or nxt > end:
                    return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
                side = _grow(side, ns + 1)
                side[ns, 0], side[ns, 1], side[ns, 2], side[ns, 3], side[ns, 4] = op, o, end, nf, nxt
                if op == 1 or op == 2 or op == 3 or op == 9:
                    side_fields(b, op, o + 1, side[ns])
                ns += 1
                o = nxt
                if op == 7:  # disconnect ends the demo
                    return END, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
                continue
            # ---- svc_frame ----
            frame_at = o
            sf = i32(b, o + 1)
            df = i32(b, o + 5)
            o = o + 11 + u8(b, o + 10)
            if o + 1 > end or u8(b, o) != 17:
                return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
            base = -1
            valid = True
            if df > 0:
                k = df & 15
                if ring_sf[k] == df and ring_valid[k]:
                    base = k
                else:
                    valid = False
            if base >= 0:
                ps[:] = ring_ps[base]
            else:
                ps[:] = 0
            o = playerstate(b, o + 1, ps)
            if o + 1 > end or u8(b, o) != 18:
                return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
            o += 1
            n_old = ring_n[base] if base >= 0 else 0
            i = 0
            cnt = 0
            while True:
                num, bits, o = entity_bits(b, o)
                if o > end or num >= MAX_EDICTS:
                    return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
                if num == 0:
                    break
                while i < n_old and ring_num[base, i] < num:
                    new_num[cnt] = ring_num[base, i]
                    new_st[cnt] = ring_st[base, i]
                    new_st[cnt, 14:17] = new_st[cnt, 8:11]
                    new_st[cnt, 18] = 0
                    cnt += 1
                    i += 1
                if i < n_old and ring_num[base, i] == num:
                    if not bits & 64:
                        new_num[cnt] = num
                        new_st[cnt] = ring_st[base, i]
                        o = delta_entity(b, o, bits, new_st[cnt])
                        cnt += 1
                    i += 1
                elif not bits & 64:
                    new_num[cnt] = num
                    new_st[cnt] = baselines[num]
                    o = delta_entity(b, o, bits, new_st[cnt])
                    cnt += 1
                if o > end:
                    return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
            while i < n_old:
                new_num[cnt] = ring_num[base, i]
                new_st[cnt] = ring_st[base, i]
                new_st[cnt, 14:17] = new_st[cnt, 8:11]
                new_st[cnt, 18] = 0
                cnt += 1
                i += 1
            k = sf & 15
            ring_sf[k] = sf
            ring_valid[k] = valid
            ring_ps[k] = ps
            ring_n[k] = cnt
            ring_num[k, :cnt] = new_num[:cnt]
            ring_st[k, :cnt] = new_st[:cnt]
            f_sf = _grow(f_sf, nf + 1)
            f_valid = _grow(f_valid, nf + 1)
            f_ps = _grow(f_ps, nf + 1)
            f_off = _grow(f_off, nf + 1)
            f_sf[nf], f_valid[nf], f_off[nf] = sf, valid, frame_at
            f_ps[nf] = ps
            nf += 1
            e_frame = _grow(e_frame, ne + cnt)
            e_num = _grow(e_num, ne + cnt)
            e_st = _grow(e_st, ne + cnt)
            e_frame[ne:ne + cnt] = sf
            e_num[ne:ne + cnt] = new_num[:cnt]
            e_st[ne:ne + cnt] = new_st[:cnt]
            ne += cnt
        at = end


def scan_bytes(buf: bytes):
    """``scan`` over ``buf`` (copied once into a padded uint8 array)."""
    arr = np.zeros(len(buf) + PAD, dtype=np.uint8)
    arr[:len(buf)] = np.frombuffer(buf, dtype=np.uint8)
    return scan(arr, len(buf))


assert E["old_origin_x"] == 14 and E["event"] == 18 and E["solid"] == 19 and P["rdflags"] == 35
assert int(Svc.FRAME) == 20 and int(Svc.PLAYERINFO) == 17 and int(Svc.PACKETENTITIES) == 18
