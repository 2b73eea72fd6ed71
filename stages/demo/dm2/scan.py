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
may overrun harmlessly before the check); any fault ends the scan with status
ERR, and ``decode_dm2`` then decodes the file with the reference path, which
names the exact fault. So the fast path only ever handles files it can
decode to the end, and its tables equal the Python path's (tested).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from .. import jitcache  # noqa: F401  (first: drops compiled code older than its constants)

from ..delta import E, ENTITY_FIELDS, P, PLAYER_FIELDS
from ..fastmessages import (SIDE_AFTER, SIDE_BEFORE, SIDE_END, SIDE_FIELDS, SIDE_OP, SIDE_START,
                            SIDE_WIDTH, side_fields, skip_message)
from ..fastwire import delta_entity, entity_bits, grow, i32, playerstate, u8
from ..protocol import MAX_EDICTS, MAX_MSGLEN, UPDATE_MASK, U, Svc

NE, NP = len(ENTITY_FIELDS), len(PLAYER_FIELDS)
PAD = 1024  # zero bytes after the file: a composite may read this far before its check

OK, END, ERR = 0, 1, 2
# a ring slot (serverframe & UPDATE_MASK): its serverframe, whether it decoded validly, its
# playerstate row, and its entities: rows start .. start + n of the output (read back as the
# next frames' delta base)
RING_SF, RING_VALID, RING_FRAME_ROW, RING_START, RING_N = range(5)
RING_WIDTH = 5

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


#: what ``scan`` returns: per frame (serverframe, valid, playerstate row, offset of its
#: svc_frame), per entity row (frame, number, state row), and the side table of every
#: other message (``fastmessages.SIDE_ROW``)
Dm2Scan = namedtuple("Dm2Scan", ["status", "serverframe", "valid", "playerstate", "frame_offset",
                                 "entity_frame", "entity_number", "entity_state", "side"])


@njit(cache=True)
def scan(b, size):
    """Decode all frames of ``b[:size]`` (``b`` padded by PAD zero bytes) into a ``Dm2Scan``.

    ``status`` is OK (end marker), END (a disconnect ended the demo) or ERR (a fault:
    the arrays then hold what came before it, and the caller uses the reference path).
    """
    ring = np.zeros((UPDATE_MASK + 1, RING_WIDTH), np.int64)
    ring[:, RING_SF] = -1
    baselines = np.zeros((MAX_EDICTS, NE), np.int32)
    # capacities from the corpus (<= 1 frame per 16 bytes, ~0.4 entity rows per byte); grown if needed
    f_cap, e_cap = size // 16 + 16, size // 2 + 1024
    f_sf = np.empty(f_cap, np.int64)
    f_valid = np.empty(f_cap, np.bool_)
    f_ps = np.empty((f_cap, NP), np.int32)
    f_off = np.empty(f_cap, np.int64)
    e_frame = np.empty(e_cap, np.int32)
    e_num = np.empty(e_cap, np.int16)
    e_st = np.empty((e_cap, NE), np.int32)
    side = np.empty((256, SIDE_WIDTH), np.int64)
    nf = ne = ns = 0
    seen_serverdata = False
    status = ERR  # until the end marker or a disconnect
    at = 0
    while status == ERR and at + 4 <= size:
        n = i32(b, at)
        if n == -1:
            status = OK
            break
        if n < 0 or n > MAX_MSGLEN or at + 4 + n > size:
            break
        o, end = at + 4, at + 4 + n
        while o < end:
            op = u8(b, o)
            if ((op != _SVC_SERVERDATA) == (not seen_serverdata) or op == _SVC_BAD or op > _SVC_FRAME
                    or _SVC_PLAYERINFO <= op <= _SVC_DELTAPACKETENTITIES):
                o = -1
                break
            if op == _SVC_FRAME:
                f_sf, f_valid, f_ps, f_off = (grow(f_sf, nf + 1), grow(f_valid, nf + 1),
                                              grow(f_ps, nf + 1), grow(f_off, nf + 1))
                e_frame, e_num, e_st = (grow(e_frame, ne + MAX_EDICTS), grow(e_num, ne + MAX_EDICTS),
                                        grow(e_st, ne + MAX_EDICTS))
                f_off[nf] = o
                o, cnt = frame(b, o, end, ring, baselines, f_sf, f_valid, f_ps, nf, e_num, e_st, ne)
                if o < 0:
                    break
                e_frame[ne:ne + cnt] = f_sf[nf]
                nf += 1
                ne += cnt
                continue
            seen_serverdata = seen_serverdata or op == _SVC_SERVERDATA
            nxt = skip_message(b, op, o + 1, end)
            if op == _SVC_SPAWNBASELINE:  # kept here too: frames delta from it
                num, bits, nxt = entity_bits(b, o + 1)
                if num >= MAX_EDICTS:
                    o = -1
                    break
                baselines[num, :] = 0
                nxt = delta_entity(b, nxt, bits, baselines[num])
            if nxt < 0 or nxt > end:
                o = -1
                break
            side = grow(side, ns + 1)
            row = side[ns]
            row[SIDE_OP], row[SIDE_START], row[SIDE_END], row[SIDE_BEFORE], row[SIDE_AFTER] = \
                op, o, end, nf, nxt
            if (op == _SVC_MUZZLEFLASH or op == _SVC_MUZZLEFLASH2 or op == _SVC_TEMP_ENTITY
                    or op == _SVC_SOUND or op == _SVC_CONFIGSTRING):
                side_fields(b, op, o + 1, row[SIDE_FIELDS:])
            ns += 1
            o = nxt
            if op == _SVC_DISCONNECT:  # disconnect ends the demo
                status = END
                break
        if o < 0:
            break
        at = end
    return Dm2Scan(status, f_sf[:nf], f_valid[:nf], f_ps[:nf], f_off[:nf], e_frame[:ne],
                   e_num[:ne], e_st[:ne], side[:ns])


@njit(cache=True)
def frame(b, o, end, ring, baselines, f_sf, f_valid, f_ps, nf, e_num, e_st, ne):
    """The svc_frame at ``o`` (with its playerinfo and packetentities) into frame row ``nf``
    and entity rows from ``ne``, against the delta base the ring names; -> (offset after
    it, entity rows written), or (-1, 0) on a fault."""
    sf, df = i32(b, o + 1), i32(b, o + 5)
    o = o + 11 + u8(b, o + 10)
    if o + 1 > end or u8(b, o) != _SVC_PLAYERINFO:
        return -1, 0
    base, valid = -1, True
    if df > 0:
        k = df & UPDATE_MASK
        if ring[k, RING_SF] == df and ring[k, RING_VALID]:
            base = k
        else:
            valid = False
    if base >= 0:  # the playerstate is decoded in place, in its output row
        f_ps[nf, :] = f_ps[ring[base, RING_FRAME_ROW]]
    else:
        f_ps[nf, :] = 0
    o = playerstate(b, o + 1, f_ps[nf])
    if o + 1 > end or u8(b, o) != _SVC_PACKETENTITIES:
        return -1, 0
    n_old = ring[base, RING_N] if base >= 0 else 0
    old = ring[base, RING_START] if base >= 0 else 0
    o, cnt = packet_entities(b, o + 1, end, e_num, e_st, old, n_old, ne, baselines)
    if o < 0:
        return -1, 0
    k = sf & UPDATE_MASK
    ring[k, RING_SF], ring[k, RING_VALID], ring[k, RING_FRAME_ROW] = sf, valid, nf
    ring[k, RING_START], ring[k, RING_N] = ne, cnt
    f_sf[nf], f_valid[nf] = sf, valid
    return o, cnt


@njit(cache=True)
def packet_entities(b, o, end, e_num, e_st, old, n_old, ne, baselines):
    """Merge the entity deltas at ``o`` with the base rows ``old .. old + n_old`` into rows
    from ``ne`` (as ``reference.parse_packet_entities``); -> (offset after them, rows
    written), or (-1, 0) on a fault (the reference path then names it)."""
    i = cnt = last = 0
    while True:
        num, bits, o = entity_bits(b, o)
        if o > end or num >= MAX_EDICTS:
            return -1, 0
        if num == 0:
            break
        if num <= last:  # out of order
            return -1, 0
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
            return -1, 0
    while i < n_old:
        _carry_row(e_num, e_st, old + i, ne + cnt)
        cnt += 1
        i += 1
    return o, cnt


def scan_bytes(buf: bytes):
    """``scan`` over ``buf`` (copied once into a padded uint8 array)."""
    arr = np.zeros(len(buf) + PAD, dtype=np.uint8)
    arr[:len(buf)] = np.frombuffer(buf, dtype=np.uint8)
    return scan(arr, len(buf))


assert E["old_origin_x"] == 14 and E["event"] == 18 and E["solid"] == 19 and P["rdflags"] == 35
assert int(Svc.FRAME) == 20 and int(Svc.PLAYERINFO) == 17 and int(Svc.PACKETENTITIES) == 18
