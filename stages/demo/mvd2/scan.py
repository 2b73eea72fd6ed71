"""Compiled fast path of the .mvd2 decoder (numba), the same shape as the Python one.

``scan`` walks all blocks and messages in one compiled loop (message bodies in
``wire.py``): every frame body (packet players and packet entities, with
``fastwire``'s entity primitives)
goes straight into snapshot arrays, with the poses of in-game players' entities;
sounds, prints, and unicast / multicast payloads made only of muzzle flashes, temp
entities, sounds and text messages (prints, layouts, stufftexts, centerprints,
private configstrings), are decoded into ``fx`` rows (``fastevents`` turns them
into event blocks). Every other message is only located and stepped over by its
exact length: those (serverdata, configstrings, payloads with anything else; a few
hundred in 5 minutes of play) are then read, in stream order, by the reference
decoder's own handlers (``fast.py``).

Any fault, or a second serverdata, makes the fast path give up (``None``):
``decode_mvd2`` then runs the reference path, which names the exact fault.
So the fast path only returns files it decodes to the end, and its tables
equal the Python path's (tested).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from .. import jitcache  # noqa: F401  (first: drops compiled code older than its constants)

from ..arrays import pooled
from ..delta import ENTITY_FIELDS, PLAYER_FIELDS
from ..fastevents import MVD_SOUND
from ..fastwire import _U_REMOVE, borrow, delta_entity, entity_bits, grow, grow_rows, u8, u16
from ..protocol import MAX_CLIENTS, MAX_EDICTS, PM_NORMAL, Svc
from ..protocol_mvd import MVD_MAX_MSGLEN, MVD_SVCMD_BITS, MVD_SVCMD_MASK, PPS, Mvd
from .messages import _POSE, _PPS_WEAPONINDEX
from .wire import (FX_FIELDS, FX_WIDTH, fast_payload, packet_playerstate, payload_start, serverdata,
                   skip, sound_fields, text_fields)

NE, NP = len(ENTITY_FIELDS), len(PLAYER_FIELDS)
_PPS_REMOVE = int(PPS.REMOVE)
PAD = 1024  # zero bytes after the file: a composite may overrun this far before its check
OK, ERR = 0, 1
#: a message left to the Python handlers: op, extra bits, offset, block end, frames before
#: it and before its block, offset after it (int64 rows; read by name through
#: ``fastmessages.rows``; sounds and effects decoded here are ``wire.FX_ROW`` rows)
SIDE_ROW = np.dtype([("op", np.int64), ("extra", np.int64), ("start", np.int64), ("end", np.int64),
                     ("before", np.int64), ("block_before", np.int64), ("after", np.int64)])
SIDE_WIDTH = SIDE_ROW.itemsize // 8
_SERVERDATA, _FRAME, _SOUND = int(Mvd.SERVERDATA), int(Mvd.FRAME), int(Mvd.SOUND)
_PRINT, _UNICAST, _UNICAST_R = int(Mvd.PRINT), int(Mvd.UNICAST), int(Mvd.UNICAST_R)
_SVC_PRINT = int(Svc.PRINT)


#: what ``scan`` returns: per player row (frame, client, state); per entity row (frame,
#: number, its state: a row of ``states``, and ``entity_fresh``: whether a delta made that
#: state in this frame, else its event is 0); the side and fx tables (``SIDE_ROW``,
#: ``FX_ROW``); the entity rows of in-game players with their pose (as
#: ``messages.player_entities``)
MvdScan = namedtuple("MvdScan", ["status", "gun_seen", "n_frames", "player_frame", "player_client",
                                 "player_state", "entity_frame", "entity_number", "entity_state",
                                 "entity_fresh", "states", "side", "fx", "pose_row", "pose"])
MORE = 2  # an array is full (internal to the scan)
# where ``messages`` resumes, and what it knows: block start, next message, block end,
# frames before the block, rows of each kind written so far, maxclients, the dummy
# client, whether a gun index was seen, the highest entity number in use
(POS_AT, POS_O, POS_END, POS_BLOCK_NF, POS_NF, POS_NPL, POS_NE, POS_NST, POS_NS, POS_NX, POS_NPE,
 POS_MAXCLIENTS, POS_DUMMY, POS_GUN, POS_HI) = range(15)
POS_WIDTH = 15


def capacities(size: int) -> tuple[int, int, int]:
    """Rows to start with for playerstates, entity rows and states (grown if needed)."""
    return size // 16 + 64, size // 2 + 1024, size // 8 + 1024


def scan_bytes(b: np.ndarray, size: int):
    """``scan`` with its big buffers from Arrow's memory pool (as the .dm2 scan's: kept
    for the next demo, not faulted in again). The padded input ``b`` stays the caller's:
    taken from the pool too, q2demo-test.mvd2 decoded in a loop faulted 0-130 times a
    pass against 0-9, so nothing gained."""
    p_cap, e_cap, s_cap = capacities(size)
    return scan(b, size, pooled(p_cap, np.int64), pooled(p_cap, np.int64), pooled((p_cap, NP), np.int64),
                pooled(e_cap, np.int64), pooled(e_cap, np.int64), pooled(e_cap, np.int32),
                pooled(e_cap, np.bool_), pooled((s_cap, NE), np.int32))


@njit(cache=True)
def scan(b, size, p_frame, p_client, p_state, e_frame, e_num, e_state, e_fresh, states):
    """Decode ``b[:size]`` (``b`` padded by PAD zero bytes, magic already checked) into an
    ``MvdScan``, starting with the arrays given (``scan_bytes``); ``status`` is OK at the
    end marker, ERR at a fault or a second serverdata.

    As in the .dm2 scan, an entity's state is written once per delta (``states``), not
    once per frame, and ``messages`` works on borrowed arrays it never replaces, this
    loop growing them when one is full.
    """
    ps = np.zeros((MAX_CLIENTS, NP), np.int64)
    ps_inuse = np.zeros(MAX_CLIENTS, np.bool_)
    ent = np.zeros((MAX_EDICTS, NE), np.int32)  # wire fields are at most 32-bit
    ent_inuse = np.zeros(MAX_EDICTS, np.bool_)
    ent_state = np.zeros(MAX_EDICTS, np.int32)  # its current row of ``states``
    ent_delta = np.full(MAX_EDICTS, -1, np.int64)  # the frame of its last delta
    side = np.empty((256, SIDE_WIDTH), np.int64)
    fx = np.empty((256, FX_WIDTH), np.int64)
    pe_row = np.empty(256, np.int64)
    pe_pose = np.empty((256, 5), np.int64)
    pos = np.zeros(POS_WIDTH, np.int64)
    pos[POS_AT], pos[POS_O], pos[POS_END], pos[POS_DUMMY] = 4, 4, 4, -1
    status = MORE
    while status == MORE:
        status = messages(borrow(b), size, borrow(pos), borrow(ps), borrow(ps_inuse), borrow(ent),
                          borrow(ent_inuse), borrow(ent_state), borrow(ent_delta), borrow(p_frame),
                          borrow(p_client), borrow(p_state), borrow(e_frame), borrow(e_num),
                          borrow(e_state), borrow(e_fresh), borrow(states), borrow(side), borrow(fx),
                          borrow(pe_row), borrow(pe_pose))
        npl, ne, nst, ns, nx, npe = (pos[POS_NPL], pos[POS_NE], pos[POS_NST], pos[POS_NS], pos[POS_NX],
                                     pos[POS_NPE])
        if status == MORE:  # an array is full: grow it, then go on where the scan stopped
            if npl + MAX_CLIENTS > len(p_frame):
                p_frame, p_client = grow(p_frame, npl + MAX_CLIENTS), grow(p_client, npl + MAX_CLIENTS)
                p_state = grow(p_state, npl + MAX_CLIENTS)
            if ne + MAX_EDICTS > len(e_num):
                e_frame, e_num, e_state, e_fresh = grow_rows(e_frame, e_num, e_state, e_fresh,
                                                             ne + MAX_EDICTS)
            if nst + MAX_EDICTS > len(states):
                states = grow(states, nst + MAX_EDICTS)
            if npe + MAX_CLIENTS > len(pe_row):
                pe_row, pe_pose = grow(pe_row, npe + MAX_CLIENTS), grow(pe_pose, npe + MAX_CLIENTS)
            if ns == len(side):
                side = grow(side, ns + 1)
            if nx + FX_PER_MESSAGE > len(fx):
                fx = grow(fx, nx + FX_PER_MESSAGE)
    return MvdScan(status, pos[POS_GUN] != 0, pos[POS_NF], p_frame[:npl], p_client[:npl],
                   p_state[:npl], e_frame[:ne], e_num[:ne], e_state[:ne], e_fresh[:ne], states[:nst],
                   side[:ns], fx[:nx], pe_row[:npe], pe_pose[:npe])


FX_PER_MESSAGE = MVD_MAX_MSGLEN // 2 + 1  # fx rows one message can hold, at most


@njit(cache=True)
def messages(b, size, pos, ps, ps_inuse, ent, ent_inuse, ent_state, ent_delta, p_frame, p_client,
             p_state, e_frame, e_num, e_state, e_fresh, states, side, fx, pe_row, pe_pose):
    """Decode messages from where ``pos`` says until the end, a fault, or an array too full
    for the next message (MORE: nothing of that message is kept; ``pos`` says where to
    resume)."""
    at, o, end, block_nf = pos[POS_AT], pos[POS_O], pos[POS_END], pos[POS_BLOCK_NF]
    nf, npl, ne, nst = pos[POS_NF], pos[POS_NPL], pos[POS_NE], pos[POS_NST]
    ns, nx, npe = pos[POS_NS], pos[POS_NX], pos[POS_NPE]
    maxclients, dummy, gun_seen, hi = pos[POS_MAXCLIENTS], pos[POS_DUMMY], pos[POS_GUN] != 0, pos[POS_HI]
    status = ERR
    while True:
        if o >= end:  # the next block
            at = end
            if at + 2 > size:
                break
            n = u16(b, at)
            if n == 0:
                status = OK
                break
            o, end = at + 2, at + 2 + n
            if n > MVD_MAX_MSGLEN or end > size:
                break
            block_nf = nf
            continue
        # room for anything this message may add (else grow first)
        if (ns == len(side) or nx + FX_PER_MESSAGE > len(fx) or npl + MAX_CLIENTS > len(p_frame)
                or ne + MAX_EDICTS > len(e_num) or nst + MAX_EDICTS > len(states)
                or npe + MAX_CLIENTS > len(pe_row)):
            status = MORE
            break
        cmd = u8(b, o)
        op, extra = cmd & MVD_SVCMD_MASK, cmd >> MVD_SVCMD_BITS
        if op == _FRAME and maxclients:
            o += 1
        else:  # a message we only locate; serverdata is followed by its baseline frame
            if op == _SERVERDATA and not maxclients:
                nxt, maxclients, dummy = serverdata(b, o + 1, end, extra)
            elif maxclients and op != _SERVERDATA:
                nxt = skip(b, op, extra, o + 1, end, maxclients)
            else:  # a second serverdata (new map) or data before the first: Python path
                nxt = -1
            if nxt < 0 or nxt > end:
                break
            if op == _SOUND:
                fx[nx, 0], fx[nx, 1], fx[nx, 2], fx[nx, 3], fx[nx, 4] = MVD_SOUND, o, block_nf, nf, -1
                sound_fields(b, o + 1, fx[nx, FX_FIELDS:], ps, ps_inuse, ent, ent_inuse,
                              maxclients, dummy)
                nx += 1
                o = nxt
                continue
            if op == _PRINT:  # a print to everyone: the svc print's row
                fx[nx, 0], fx[nx, 1], fx[nx, 2], fx[nx, 3], fx[nx, 4] = _SVC_PRINT, o, block_nf, nf, -1
                text_fields(b, _SVC_PRINT, o + 1, nxt, fx[nx, FX_FIELDS:])
                nx += 1
                o = nxt
                continue
            start = payload_start(op, o + 1)
            if start >= 0:
                unicast = op == _UNICAST or op == _UNICAST_R
                n_fx = fast_payload(b, start, nxt, fx, nx, block_nf, nf, u8(b, o + 2) if unicast else -1)
                if n_fx >= 0:
                    nx = n_fx
                    o = nxt
                    continue
            side[ns, 0], side[ns, 1], side[ns, 2], side[ns, 3] = op, extra, o, end
            side[ns, 4], side[ns, 5], side[ns, 6] = nf, block_nf, nxt
            ns += 1
            o = nxt
            if op != _SERVERDATA:
                continue
        o, hi, nst, gun = frame_body(b, o, end, nf, ps, ps_inuse, ent, ent_inuse, ent_state,
                                     ent_delta, states, nst, maxclients, hi)
        if o < 0:
            break
        gun_seen = gun_seen or gun
        npl, ne, npe = snapshot(nf, maxclients, dummy, hi, ps, ps_inuse, ent_inuse, ent_state,
                                ent_delta, p_frame, p_client, p_state, npl, e_frame, e_num, e_state,
                                e_fresh, ne, pe_row, pe_pose, npe)
        nf += 1
    pos[POS_AT], pos[POS_O], pos[POS_END], pos[POS_BLOCK_NF] = at, o, end, block_nf
    pos[POS_NF], pos[POS_NPL], pos[POS_NE], pos[POS_NST] = nf, npl, ne, nst
    pos[POS_NS], pos[POS_NX], pos[POS_NPE] = ns, nx, npe
    pos[POS_MAXCLIENTS], pos[POS_DUMMY], pos[POS_GUN], pos[POS_HI] = maxclients, dummy, gun_seen, hi
    return status


@njit(cache=True)
def frame_body(b, o, end, nf, ps, ps_inuse, ent, ent_inuse, ent_state, ent_delta, states, nst,
               maxclients, hi):
    """Portal bits, packet players and packet entities at ``o``, applied to the current
    states (each entity delta also kept as a new row of ``states``); -> (offset after,
    highest entity in use, states in use, whether a gun index was sent), offset -1 on a
    fault."""
    o += 1 + u8(b, o)
    gun = False
    while True:
        if o + 1 > end:
            return -1, hi, nst, gun
        num = u8(b, o)
        if num == 255:
            o += 1
            break
        if num >= maxclients or o + 3 > end:
            return -1, hi, nst, gun
        bits = u16(b, o + 1)
        gun = gun or (bits & _PPS_WEAPONINDEX) != 0
        o = packet_playerstate(b, o + 3, bits, ps, num)
        ps_inuse[num] = not bits & _PPS_REMOVE
    while True:
        if o >= end:
            return -1, hi, nst, gun
        num, bits, o = entity_bits(b, o)
        if num == 0:
            break
        if num >= MAX_EDICTS or o > end:
            return -1, hi, nst, gun
        o = delta_entity(b, o, bits, ent, num)
        ent_inuse[num] = not bits & _U_REMOVE
        hi = max(hi, num)
        for j in range(NE):
            states[nst, j] = ent[num, j]
        ent_state[num], ent_delta[num] = nst, nf
        nst += 1
    if o > end:
        return -1, hi, nst, gun
    return o, hi, nst, gun


@njit(cache=True)
def snapshot(nf, maxclients, dummy, hi, ps, ps_inuse, ent_inuse, ent_state, ent_delta, p_frame,
             p_client, p_state, npl, e_frame, e_num, e_state, e_fresh, ne, pe_row, pe_pose, npe):
    """Frame ``nf``'s rows: every player in the game (not the dummy) and every entity
    present (its current state; an event only from a delta of this frame), with the pose
    of in-game players' entities; -> the new row counts."""
    for c in range(maxclients):
        if ps_inuse[c] and c != dummy:
            p_frame[npl], p_client[npl] = nf, c
            for j in range(NP):
                p_state[npl, j] = ps[c, j]
            npl += 1
    for k in range(1, hi + 1):
        if ent_inuse[k]:
            e_frame[ne], e_num[ne] = nf, k
            e_state[ne], e_fresh[ne] = ent_state[k], ent_delta[k] == nf
            c = k - 1  # an in-game player's entity: its pose comes from the playerstate
            if c < maxclients and c != dummy and ps_inuse[c] and ps[c, 0] == PM_NORMAL:
                pe_row[npe] = ne
                for j in range(5):
                    pe_pose[npe, j] = ps[c, _POSE[j]]
                npe += 1
            ne += 1
    return npl, ne, npe
