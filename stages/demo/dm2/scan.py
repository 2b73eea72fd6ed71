"""Compiled fast path of the .dm2 decoder (numba), same shape as the Python one.

``scan`` walks the blocks and messages of a whole .dm2 in one compiled loop:
it decodes every ``svc_frame`` (playerstate and packet entities against the
16-frame ring, exactly as ``reference.Dm2State.decode_frame``) straight into numpy
arrays, and for every other message records where it is, skipping it by its
exact wire length. Muzzle flashes, temp entities, sounds and configstring
indices are decoded on the way (``side_fields``; ``fastevents`` makes their
events); the rare messages (prints, layouts, serverdata...) are then parsed by
the Python parsers of ``messages.py`` (``fast.py``). Message lengths and
fields are ``fastmessages``'s, shared with the .mvd2 scan.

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

from .. import jitcache  # noqa: F401  (first: drops compiled code older than its constants)

from ..delta import E, ENTITY_FIELDS, P, PLAYER_FIELDS
from ..fastmessages import SIDE_WIDTH, side_fields, skip_message
from ..fastwire import delta_entity, entity_bits, grow, i32, playerstate, u8
from ..protocol import MAX_EDICTS, MAX_MSGLEN, UPDATE_MASK, U, Svc

NE, NP = len(ENTITY_FIELDS), len(PLAYER_FIELDS)
PAD = 1024  # zero bytes after the file: a composite may read this far before its check

OK, END, ERR = 0, 1, 2

# plain ints (numba freezes module globals into the compiled code)
_U_REMOVE = int(U.REMOVE)
_SVC_BAD, _SVC_FRAME, _SVC_SERVERDATA = int(Svc.BAD), int(Svc.FRAME), int(Svc.SERVERDATA)
_SVC_PLAYERINFO, _SVC_PACKETENTITIES = int(Svc.PLAYERINFO), int(Svc.PACKETENTITIES)
_SVC_DELTAPACKETENTITIES, _SVC_SPAWNBASELINE = int(Svc.DELTAPACKETENTITIES), int(Svc.SPAWNBASELINE)
_SVC_DISCONNECT, _SVC_CONFIGSTRING, _SVC_SOUND = int(Svc.DISCONNECT), int(Svc.CONFIGSTRING), int(Svc.SOUND)
_SVC_MUZZLEFLASH, _SVC_MUZZLEFLASH2 = int(Svc.MUZZLEFLASH), int(Svc.MUZZLEFLASH2)
_SVC_TEMP_ENTITY = int(Svc.TEMP_ENTITY)


@njit(cache=True)
def _copy_row(dst, i, src, j):
    for c in range(NE):
        dst[i, c] = src[j, c]


@njit(cache=True)
def _carry_row(num, st, j, i):
    """Entity row ``j`` not listed in this frame carried over to row ``i``: same state,
    old origin = origin, no event (as ``delta.carry_over``)."""
    num[i] = num[j]
    _copy_row(st, i, st, j)
    st[i, 14], st[i, 15], st[i, 16] = st[i, 8], st[i, 9], st[i, 10]
    st[i, 18] = 0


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
    ring_row = np.zeros(16, np.int64)  # a slot's playerstate is that row of f_ps
    # a ring slot's entities are rows ring_start .. + ring_n of the output arrays
    # (written once, there, and read back as the next frames' delta base)
    ring_n = np.zeros(16, np.int64)
    ring_start = np.zeros(16, np.int64)
    baselines = np.zeros((MAX_EDICTS, NE), np.int32)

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
            if ((op != _SVC_SERVERDATA) == (not seen_serverdata) or op == _SVC_BAD or op > _SVC_FRAME
                    or _SVC_PLAYERINFO <= op <= _SVC_DELTAPACKETENTITIES):
                return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
            if op != _SVC_FRAME:
                if op == _SVC_SERVERDATA:
                    seen_serverdata = True
                nxt = skip_message(b, op, o + 1, end)
                if op == _SVC_SPAWNBASELINE:  # spawnbaseline: kept here too, frames delta from it
                    num, bits, nxt = entity_bits(b, o + 1)
                    if num >= MAX_EDICTS:
                        return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
                    baselines[num, :] = 0
                    nxt = delta_entity(b, nxt, bits, baselines[num])
                if nxt < 0 or nxt > end:
                    return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
                side = grow(side, ns + 1)
                side[ns, 0], side[ns, 1], side[ns, 2], side[ns, 3], side[ns, 4] = op, o, end, nf, nxt
                if (op == _SVC_MUZZLEFLASH or op == _SVC_MUZZLEFLASH2 or op == _SVC_TEMP_ENTITY
                        or op == _SVC_SOUND or op == _SVC_CONFIGSTRING):
                    side_fields(b, op, o + 1, side[ns])
                ns += 1
                o = nxt
                if op == _SVC_DISCONNECT:  # disconnect ends the demo
                    return END, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
                continue
            # ---- svc_frame ----
            frame_at = o
            sf = i32(b, o + 1)
            df = i32(b, o + 5)
            o = o + 11 + u8(b, o + 10)
            if o + 1 > end or u8(b, o) != _SVC_PLAYERINFO:
                return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
            base = -1
            valid = True
            if df > 0:
                k = df & UPDATE_MASK
                if ring_sf[k] == df and ring_valid[k]:
                    base = k
                else:
                    valid = False
            f_ps = grow(f_ps, nf + 1)  # decoded in place, in its output row
            if base >= 0:
                src = ring_row[base]
                for j in range(NP):
                    f_ps[nf, j] = f_ps[src, j]
            else:
                for j in range(NP):
                    f_ps[nf, j] = 0
            o = playerstate(b, o + 1, f_ps[nf])
            if o + 1 > end or u8(b, o) != _SVC_PACKETENTITIES:
                return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
            o += 1
            n_old = ring_n[base] if base >= 0 else 0
            old = ring_start[base] if base >= 0 else 0
            e_frame = grow(e_frame, ne + MAX_EDICTS)
            e_num = grow(e_num, ne + MAX_EDICTS)
            e_st = grow(e_st, ne + MAX_EDICTS)
            i = 0
            cnt = 0
            last = 0
            while True:
                num, bits, o = entity_bits(b, o)
                if o > end or num >= MAX_EDICTS:
                    return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
                if num == 0:
                    break
                if num <= last:  # out of order: the Python path names the fault
                    return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
                last = num
                while i < n_old and e_num[old + i] < num:
                    _carry_row(e_num, e_st, old + i, ne + cnt)
                    cnt += 1
                    i += 1
                if i < n_old and e_num[old + i] == num:
                    if not bits & _U_REMOVE:
                        r = ne + cnt
                        e_num[r] = num
                        _copy_row(e_st, r, e_st, old + i)
                        o = delta_entity(b, o, bits, e_st[r])
                        cnt += 1
                    i += 1
                elif not bits & _U_REMOVE:
                    r = ne + cnt
                    e_num[r] = num
                    _copy_row(e_st, r, baselines, num)
                    o = delta_entity(b, o, bits, e_st[r])
                    cnt += 1
                if o > end:
                    return ERR, o, f_sf, f_valid, f_ps, f_off, nf, e_frame, e_num, e_st, ne, side, ns
            while i < n_old:
                _carry_row(e_num, e_st, old + i, ne + cnt)
                cnt += 1
                i += 1
            k = sf & UPDATE_MASK
            ring_sf[k] = sf
            ring_valid[k] = valid
            ring_row[k] = nf
            ring_n[k] = cnt
            ring_start[k] = ne
            f_sf = grow(f_sf, nf + 1)
            f_valid = grow(f_valid, nf + 1)
            f_off = grow(f_off, nf + 1)
            f_sf[nf], f_valid[nf], f_off[nf] = sf, valid, frame_at
            nf += 1
            e_frame[ne:ne + cnt] = sf
            ne += cnt
        at = end


def scan_bytes(buf: bytes):
    """``scan`` over ``buf`` (copied once into a padded uint8 array)."""
    arr = np.zeros(len(buf) + PAD, dtype=np.uint8)
    arr[:len(buf)] = np.frombuffer(buf, dtype=np.uint8)
    return scan(arr, len(buf))


assert E["old_origin_x"] == 14 and E["event"] == 18 and E["solid"] == 19 and P["rdflags"] == 35
assert int(Svc.FRAME) == 20 and int(Svc.PLAYERINFO) == 17 and int(Svc.PACKETENTITIES) == 18
