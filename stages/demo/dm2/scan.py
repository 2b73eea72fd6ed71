"""Compiled fast path of the .dm2 decoder (numba), same shape as the Python one.

``scan`` walks the blocks and messages of a whole .dm2 in one compiled loop:
it decodes every ``svc_frame`` (playerstate and packet entities against the
16-frame ring, exactly as ``state.Dm2State.decode_frame``) straight into numpy
arrays, and for every other message records where it is, skipping it by its
exact wire length. Muzzle flashes, temp entities, sounds and configstring
indices are decoded on the way (``side_fields``; ``fastevents`` makes their
events); the other messages are then read by ``fast.py``: text messages at once,
the rare rest (serverdata, downloads...) by the Python parsers of ``messages.py``. Message lengths and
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

from ..arrays import pooled
from ..delta import E, ENTITY_FIELDS, P, PLAYER_FIELDS
from ..fastmessages import (SIDE_AFTER, SIDE_BEFORE, SIDE_END, SIDE_FIELDS, SIDE_OP, SIDE_START,
                            SIDE_WIDTH, side_fields, skip_message)
from ..fastwire import borrow, delta_entity, entity_bits, grow, grow_rows, i32, playerstate, u8
from ..protocol import MAX_EDICTS, MAX_MSGLEN, UPDATE_MASK, U, Svc

NE, NP = len(ENTITY_FIELDS), len(PLAYER_FIELDS)
PAD = 1024  # zero bytes after the file: a composite may read this far before its check

OK, END, ERR, MORE = 0, 1, 2, 3  # MORE: an array is full (internal to the scan)
# where ``messages`` resumes: block start, next message, block end, rows of each kind
# written so far, serverdata seen
POS_AT, POS_O, POS_END, POS_NF, POS_NE, POS_NST, POS_NS, POS_SEEN = range(8)
POS_WIDTH = 8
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


#: what ``scan`` returns: per frame (serverframe, valid, playerstate row, offset of its
#: svc_frame); per entity row (frame, number, its state: a row of ``states``, and
#: ``entity_fresh``: whether a delta made that state in this frame, else the event is 0);
#: and the side table of every other message (``fastmessages.SIDE_ROW``)
Dm2Scan = namedtuple("Dm2Scan", ["status", "serverframe", "valid", "playerstate", "frame_offset",
                                 "entity_frame", "entity_number", "entity_state", "entity_fresh",
                                 "states", "side"])


@njit(cache=True)
def scan(b, size, f_sf, f_valid, f_ps, f_off, e_frame, e_num, e_state, e_fresh, states, side):
    """Decode all frames of ``b[:size]`` (``b`` padded by PAD zero bytes) into a ``Dm2Scan``,
    starting with the arrays given (``scan_bytes``: sized by ``capacities``).

    ``status`` is OK (end marker), END (a disconnect ended the demo) or ERR (a fault:
    the arrays then hold what came before it, and the caller uses the reference path).
    An entity not listed in a frame keeps its state row (carried over: no copy); a
    delta writes one new row of ``states``, so the work follows the bytes, not the rows.

    The messages are decoded by ``messages`` into arrays it never replaces; when one is
    full it stops, and this loop grows it and resumes (an array variable replaced
    inside the message loop would cost two atomic reference-count updates per message).
    """
    ring = np.zeros((UPDATE_MASK + 1, RING_WIDTH), np.int64)
    ring[:, RING_SF] = -1
    baselines = np.zeros((MAX_EDICTS, NE), np.int32)
    pos = np.zeros(POS_WIDTH, np.int64)
    status = MORE
    while status == MORE:
        status = messages(borrow(b), size, borrow(pos), borrow(ring), borrow(baselines), borrow(f_sf),
                          borrow(f_valid), borrow(f_ps), borrow(f_off), borrow(e_frame), borrow(e_num),
                          borrow(e_state), borrow(e_fresh), borrow(states), borrow(side))
        nf, ne, nst, ns = pos[POS_NF], pos[POS_NE], pos[POS_NST], pos[POS_NS]
        if status == MORE:  # an array is full: grow it, then go on where the scan stopped
            if nf == len(f_sf):
                f_sf, f_valid = grow(f_sf, nf + 1), grow(f_valid, nf + 1)
                f_ps, f_off = grow(f_ps, nf + 1), grow(f_off, nf + 1)
            if ne + MAX_EDICTS > len(e_num):
                e_frame, e_num, e_state, e_fresh = grow_rows(e_frame, e_num, e_state, e_fresh,
                                                             ne + MAX_EDICTS)
            if nst + MAX_EDICTS > len(states):
                states = grow(states, nst + MAX_EDICTS)
            if ns == len(side):
                side = grow(side, ns + 1)
    return Dm2Scan(status, f_sf[:nf], f_valid[:nf], f_ps[:nf], f_off[:nf], e_frame[:ne],
                   e_num[:ne], e_state[:ne], e_fresh[:ne], states[:nst], side[:ns])


@njit(cache=True)
def messages(b, size, pos, ring, baselines, f_sf, f_valid, f_ps, f_off, e_frame, e_num, e_state,
             e_fresh, states, side):
    """Decode messages from where ``pos`` says (block start, next message, block end,
    rows written, serverdata seen) until the end, a fault, or an array too full for the
    next message (MORE); ``pos`` then says where to resume."""
    at, o, end = pos[POS_AT], pos[POS_O], pos[POS_END]
    nf, ne, nst, ns = pos[POS_NF], pos[POS_NE], pos[POS_NST], pos[POS_NS]
    seen_serverdata = pos[POS_SEEN] != 0
    status = ERR
    while True:
        if o >= end:  # the next block
            at = end
            if at + 4 > size:
                break
            n = i32(b, at)
            if n == -1:
                status = OK
                break
            if n < 0 or n > MAX_MSGLEN or at + 4 + n > size:
                break
            o, end = at + 4, at + 4 + n
            continue
        op = u8(b, o)
        if ((op != _SVC_SERVERDATA) == (not seen_serverdata) or op == _SVC_BAD or op > _SVC_FRAME
                or _SVC_PLAYERINFO <= op <= _SVC_DELTAPACKETENTITIES):
            break
        if op == _SVC_FRAME:
            if nf == len(f_sf) or ne + MAX_EDICTS > len(e_num) or nst + MAX_EDICTS > len(states):
                status = MORE
                break
            f_off[nf] = o
            o, cnt, nst = frame(b, o, end, ring, baselines, f_sf, f_valid, f_ps, nf, e_num,
                                e_state, e_fresh, ne, states, nst)
            if o < 0:
                break
            for r in range(ne, ne + cnt):
                e_frame[r] = f_sf[nf]
            nf += 1
            ne += cnt
            continue
        if ns == len(side):
            status = MORE
            break
        nxt = skip_message(b, op, o + 1, end)
        if op == _SVC_SPAWNBASELINE:  # kept here too: frames delta from it
            num, bits, nxt = entity_bits(b, o + 1)
            if num >= MAX_EDICTS:
                break
            baselines[num, :] = 0
            nxt = delta_entity(b, nxt, bits, baselines, num)
        if nxt < 0 or nxt > end:
            break
        seen_serverdata = seen_serverdata or op == _SVC_SERVERDATA
        side[ns, SIDE_OP], side[ns, SIDE_START], side[ns, SIDE_END] = op, o, end
        side[ns, SIDE_BEFORE], side[ns, SIDE_AFTER] = nf, nxt
        if (op == _SVC_MUZZLEFLASH or op == _SVC_MUZZLEFLASH2 or op == _SVC_TEMP_ENTITY
                or op == _SVC_SOUND or op == _SVC_CONFIGSTRING):
            side_fields(b, op, o + 1, side[ns, SIDE_FIELDS:])
        ns += 1
        o = nxt
        if op == _SVC_DISCONNECT:  # disconnect ends the demo
            status = END
            break
    pos[POS_AT], pos[POS_O], pos[POS_END] = at, o, end
    pos[POS_NF], pos[POS_NE], pos[POS_NST], pos[POS_NS] = nf, ne, nst, ns
    pos[POS_SEEN] = seen_serverdata
    return status


@njit(cache=True)
def frame(b, o, end, ring, baselines, f_sf, f_valid, f_ps, nf, e_num, e_state, e_fresh, ne,
          states, nst):
    """The svc_frame at ``o`` (with its playerinfo and packetentities) into frame row ``nf``
    and entity rows from ``ne``, against the delta base the ring names; -> (offset after
    it, entity rows written, states in use), or offset -1 on a fault."""
    sf, df = i32(b, o + 1), i32(b, o + 5)
    o = o + 11 + u8(b, o + 10)
    if o + 1 > end or u8(b, o) != _SVC_PLAYERINFO:
        return -1, 0, nst
    base, valid = -1, True
    if df > 0:
        k = df & UPDATE_MASK
        if ring[k, RING_SF] == df and ring[k, RING_VALID]:
            base = k
        else:
            valid = False
    if base >= 0:  # the playerstate is decoded in place, in its output row
        src = ring[base, RING_FRAME_ROW]
        for j in range(NP):
            f_ps[nf, j] = f_ps[src, j]
    else:
        for j in range(NP):
            f_ps[nf, j] = 0
    o = playerstate(b, o + 1, f_ps, nf)
    if o + 1 > end or u8(b, o) != _SVC_PACKETENTITIES:
        return -1, 0, nst
    n_old = ring[base, RING_N] if base >= 0 else 0
    old = ring[base, RING_START] if base >= 0 else 0
    o, cnt, nst = packet_entities(b, o + 1, end, e_num, e_state, e_fresh, old, n_old, ne, states,
                                  nst, baselines)
    if o < 0:
        return -1, 0, nst
    k = sf & UPDATE_MASK
    ring[k, RING_SF], ring[k, RING_VALID], ring[k, RING_FRAME_ROW] = sf, valid, nf
    ring[k, RING_START], ring[k, RING_N] = ne, cnt
    f_sf[nf], f_valid[nf] = sf, valid
    return o, cnt, nst


@njit(cache=True)
def packet_entities(b, o, end, e_num, e_state, e_fresh, old, n_old, ne, states, nst, baselines):
    """Merge the entity deltas at ``o`` with the base rows ``old .. old + n_old`` into rows
    from ``ne`` (as ``state.parse_packet_entities``): a base entity not listed keeps
    its state, a delta makes a new state from the base's (or the baseline); -> (offset
    after them, rows written, states in use), or offset -1 on a fault."""
    i = 0
    cnt = 0
    last = 0
    while True:
        num, bits, o = entity_bits(b, o)
        if o > end or num >= MAX_EDICTS:
            return -1, 0, nst
        if num == 0:
            break
        if num <= last:  # out of order: the reference path names the fault
            return -1, 0, nst
        last = num
        while i < n_old and e_num[old + i] < num:  # carried over: same state, no event
            r = ne + cnt
            e_num[r], e_state[r], e_fresh[r] = e_num[old + i], e_state[old + i], False
            cnt += 1
            i += 1
        if i < n_old and e_num[old + i] == num:
            if not bits & _U_REMOVE:
                r = ne + cnt
                _copy_row(states, nst, states, e_state[old + i])
                o = delta_entity(b, o, bits, states, nst)
                e_num[r], e_state[r], e_fresh[r] = num, nst, True
                nst += 1
                cnt += 1
            i += 1
        elif not bits & _U_REMOVE:
            r = ne + cnt
            _copy_row(states, nst, baselines, num)
            o = delta_entity(b, o, bits, states, nst)
            e_num[r], e_state[r], e_fresh[r] = num, nst, True
            nst += 1
            cnt += 1
        if o > end:
            return -1, 0, nst
    while i < n_old:
        r = ne + cnt
        e_num[r], e_state[r], e_fresh[r] = e_num[old + i], e_state[old + i], False
        cnt += 1
        i += 1
    return o, cnt, nst


def capacities(size: int) -> tuple[int, int, int, int]:
    """Rows to start with for frames, entity rows, states and side messages, from the
    corpus (<= 1 frame per 16 bytes, ~0.4 entity rows and fewer deltas per byte); the
    scan grows an array that fills."""
    return size // 16 + 16, size // 2 + 1024, size // 8 + 1024, size // 64 + 64


def scan_bytes(buf: bytes):
    """``scan`` over ``buf`` (copied once into a padded uint8 array).

    Its buffers come from Arrow's memory pool, which keeps freed memory for the next
    demo: malloc'd, arrays of megabytes were given back to the system after every
    demo and faulted in again (measured on ``lights-base3.dm2``: ~2,000 page faults
    and 2-3x the scan's time)."""
    size = len(buf)
    arr = pooled(size + PAD, np.uint8)
    arr[:size] = np.frombuffer(buf, dtype=np.uint8)
    arr[size:] = 0
    f_cap, e_cap, s_cap, side_cap = capacities(size)
    return scan(arr, size, pooled(f_cap, np.int64), pooled(f_cap, np.bool_), pooled((f_cap, NP), np.int32),
                pooled(f_cap, np.int64), pooled(e_cap, np.int32), pooled(e_cap, np.int16),
                pooled(e_cap, np.int32), pooled(e_cap, np.bool_), pooled((s_cap, NE), np.int32),
                pooled((side_cap, SIDE_WIDTH), np.int64))


assert E["old_origin_x"] == 14 and E["event"] == 18 and E["solid"] == 19 and P["rdflags"] == 35
assert int(Svc.FRAME) == 20 and int(Svc.PLAYERINFO) == 17 and int(Svc.PACKETENTITIES) == 18
