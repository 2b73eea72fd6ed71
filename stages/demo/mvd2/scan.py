"""Compiled fast path of the .mvd2 decoder (numba), the same shape as the Python one.

``scan`` walks all blocks and messages in one compiled loop: every frame body
(packet players and packet entities, with ``fastwire``'s entity primitives)
goes straight into snapshot arrays, with the poses of in-game players' entities;
sounds, and unicast / multicast payloads made only of muzzle flashes, temp
entities and sounds, are decoded into ``fx`` rows (``fastevents`` turns them into
one event block). Every other message is only located and stepped over by its
exact length: those (serverdata, configstrings, prints, layouts, payloads with
anything else; a few hundred in 5 minutes of play) are then read, in stream
order, by the reference decoder's own handlers (``fast.py``).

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

from ..delta import ENTITY_FIELDS, PLAYER_FIELDS
from ..fastevents import MVD_SOUND, NONE
from ..fastmessages import side_fields, skip_message
from ..fastwire import (_U_EVENT, _U_REMOVE, delta_entity, entity_bits, grow, i8, i16, i32, stats,
                        string_end, u8, u16)
from ..protocol import CS_MAXCLIENTS, MAX_CLIENTS, MAX_CONFIGSTRINGS, MAX_EDICTS, SND, Svc
from ..protocol_mvd import MVD_MAX_MSGLEN, MVD_SVCMD_BITS, MVD_SVCMD_MASK, PM_NORMAL, PPS, Mvd
from .messages import (_PPS_BLEND, _PPS_FOV, _PPS_GUNANGLES, _PPS_GUNOFFSET, _PPS_KICKANGLES,
                       _PPS_M_ORIGIN, _PPS_M_ORIGIN2, _PPS_M_TYPE, _PPS_RDFLAGS, _PPS_STATS,
                       _PPS_VIEWANGLE2, _PPS_VIEWANGLES, _PPS_VIEWOFFSET, _PPS_WEAPONFRAME,
                       _PPS_WEAPONINDEX, _POSE)

NE, NP = len(ENTITY_FIELDS), len(PLAYER_FIELDS)
_PPS_REMOVE = int(PPS.REMOVE)
PAD = 1024  # zero bytes after the file: a composite may overrun this far before its check
OK, ERR = 0, 1
#: a message left to the Python handlers, and a sound, muzzle flash or temp entity decoded
#: here (op: the svc op, or fastevents.MVD_SOUND; ``fields``: fastmessages.side_fields);
#: int64 rows written by position, read by name through ``fastmessages.rows``
SIDE_ROW = np.dtype([("op", np.int64), ("extra", np.int64), ("start", np.int64), ("end", np.int64),
                     ("before", np.int64), ("block_before", np.int64), ("after", np.int64)])
FX_ROW = np.dtype([("op", np.int64), ("start", np.int64), ("block_before", np.int64),
                   ("before", np.int64), ("unused", np.int64), ("fields", np.int64, (6,))])
SIDE_WIDTH, FX_WIDTH, FX_FIELDS = SIDE_ROW.itemsize // 8, FX_ROW.itemsize // 8, 5

# MVD ops and flag bits as plain ints (numba folds globals into the compiled code)
_NOP, _SERVERDATA, _CONFIGSTRING, _FRAME = int(Mvd.NOP), int(Mvd.SERVERDATA), int(Mvd.CONFIGSTRING), \
    int(Mvd.FRAME)
_UNICAST, _UNICAST_R, _MULTICAST_ALL, _MULTICAST_ALL_R = (int(Mvd.UNICAST), int(Mvd.UNICAST_R),
                                                          int(Mvd.MULTICAST_ALL), int(Mvd.MULTICAST_ALL_R))
_MULTICAST_PHS, _MULTICAST_PVS_R = int(Mvd.MULTICAST_PHS), int(Mvd.MULTICAST_PVS_R)
_SOUND, _PRINT = int(Mvd.SOUND), int(Mvd.PRINT)
_SND_VOLUME, _SND_ATTN, _SND_OFFSET = int(SND.VOLUME), int(SND.ATTENUATION), int(SND.OFFSET)
_SVC_MUZZLEFLASH, _SVC_MUZZLEFLASH2 = int(Svc.MUZZLEFLASH), int(Svc.MUZZLEFLASH2)
_SVC_TEMP_ENTITY, _SVC_SOUND, _SVC_NOP = int(Svc.TEMP_ENTITY), int(Svc.SOUND), int(Svc.NOP)


@njit(cache=True)
def packet_playerstate(b, o, bits, s):
    """Apply an MVD packet playerstate (``PPS`` bits) to row ``s``; as
    ``messages.parse_packet_playerstate``."""
    if bits & _PPS_M_TYPE:
        s[0] = u8(b, o); o += 1
    if bits & _PPS_M_ORIGIN:
        s[1], s[2] = i16(b, o), i16(b, o + 2); o += 4
    if bits & _PPS_M_ORIGIN2:
        s[3] = i16(b, o); o += 2
    if bits & _PPS_VIEWOFFSET:
        s[13], s[14], s[15] = i8(b, o), i8(b, o + 1), i8(b, o + 2); o += 3
    if bits & _PPS_VIEWANGLES:
        s[16], s[17] = i16(b, o), i16(b, o + 2); o += 4
    if bits & _PPS_VIEWANGLE2:
        s[18] = i16(b, o); o += 2
    if bits & _PPS_KICKANGLES:
        s[19], s[20], s[21] = i8(b, o), i8(b, o + 1), i8(b, o + 2); o += 3
    if bits & _PPS_WEAPONINDEX:
        s[22] = u8(b, o); o += 1
    if bits & _PPS_WEAPONFRAME:
        s[23] = u8(b, o); o += 1
    if bits & _PPS_GUNOFFSET:
        s[24], s[25], s[26] = i8(b, o), i8(b, o + 1), i8(b, o + 2); o += 3
    if bits & _PPS_GUNANGLES:
        s[27], s[28], s[29] = i8(b, o), i8(b, o + 1), i8(b, o + 2); o += 3
    if bits & _PPS_BLEND:
        for k in range(4):
            s[30 + k] = u8(b, o + k)
        o += 4
    if bits & _PPS_FOV:
        s[34] = u8(b, o); o += 1
    if bits & _PPS_RDFLAGS:
        s[35] = u8(b, o); o += 1
    if bits & _PPS_STATS:
        o = stats(b, o, s)
    return o


@njit(cache=True)
def _serverdata(b, o, end, extra):
    """-> (offset of the baseline frame, maxclients, dummy), or (-1, 0, 0) if not readable
    here (the Python path then reads it and names what is wrong)."""
    if i32(b, o) != 37:
        return -1, 0, 0
    version = u16(b, o + 4)
    o += 6
    flags = extra
    if version >= 2012:
        flags = u16(b, o)
        o += 2
    if version < 2009 or version > 2013 or (version >= 2011 and flags & ~3):
        return -1, 0, 0
    o = string_end(b, o + 4, end)
    if o < 0:
        return -1, 0, 0
    dummy = i16(b, o)
    o += 2
    maxclients = 0
    while True:
        if o + 2 > end:
            return -1, 0, 0
        index = u16(b, o)
        o += 2
        if index == MAX_CONFIGSTRINGS:
            break
        if index > MAX_CONFIGSTRINGS:
            return -1, 0, 0
        start = o
        o = string_end(b, o, end)
        if o < 0:
            return -1, 0, 0
        if index == CS_MAXCLIENTS:  # atoi
            maxclients = 0
            for k in range(start, o - 1):
                if b[k] < 48 or b[k] > 57 or maxclients > MAX_CLIENTS:
                    break
                maxclients = maxclients * 10 + (b[k] - 48)
    if maxclients < 1 or maxclients > MAX_CLIENTS or dummy < -1 or dummy >= maxclients:
        return -1, 0, 0
    return o, maxclients, dummy


@njit(cache=True)
def _payload_start(op, o):
    """Offset of the svc messages of a unicast / multicast whose body starts at ``o``;
    -1 for other ops."""
    if op == _UNICAST or op == _UNICAST_R:  # length, client, payload
        return o + 2
    if op == _MULTICAST_ALL or op == _MULTICAST_ALL_R:  # length, payload
        return o + 1
    if _MULTICAST_PHS <= op <= _MULTICAST_PVS_R:  # length, leafnum, payload
        return o + 3
    return -1


@njit(cache=True)
def _skip(b, op, extra, o, end, maxclients):
    """Offset after the non-frame message ``op`` whose body starts at ``o``; -1 on a fault."""
    if op == _NOP:
        return o
    if op == _CONFIGSTRING:  # u16 index, string
        if u16(b, o) >= MAX_CONFIGSTRINGS:
            return -1
        return string_end(b, o + 2, end)
    start = _payload_start(op, o)
    if start >= 0:
        if (op == _UNICAST or op == _UNICAST_R) and u8(b, o + 1) >= maxclients:
            return -1
        return start + (u8(b, o) | (extra << 8))
    if op == _SOUND:
        o = _sound_entity_at(b, o)
        if (u16(b, o) >> 3) >= MAX_EDICTS:
            return -1
        return o + 2
    if op == _PRINT:  # u8 level, string
        return string_end(b, o + 1, end)
    return -1


@njit(cache=True)
def _sound_entity_at(b, o):
    """Offset of the u16 entity << 3 | channel of an MVD sound whose body starts at ``o``."""
    flags = u8(b, o)
    return (o + 2 + (flags & _SND_VOLUME != 0) + (flags & _SND_ATTN != 0)
            + (flags & _SND_OFFSET != 0))


@njit(cache=True)
def _fast_payload(b, o, end, fx, n, block_before, before):
    """Decode a payload ``b[o:end]`` made only of muzzle flashes, temp entities, sounds and
    nops into ``fx`` rows from ``n``; -> the new row count, or -1 if it holds anything
    else (the Python handlers then read it whole)."""
    while o < end:
        op = u8(b, o)
        if not (op == _SVC_MUZZLEFLASH or op == _SVC_MUZZLEFLASH2 or op == _SVC_TEMP_ENTITY
                or op == _SVC_SOUND or op == _SVC_NOP):
            return -1
        nxt = skip_message(b, op, o + 1, end)
        if nxt < 0 or nxt > end:
            return -1
        if op != _SVC_NOP:
            fx[n, 0], fx[n, 1], fx[n, 2], fx[n, 3], fx[n, 4] = op, o, block_before, before, 0
            side_fields(b, op, o + 1, fx[n, FX_FIELDS:])
            n += 1
        o = nxt
    return n


@njit(cache=True)
def _sound_fields(b, o, f, ps, ps_inuse, ent, ent_inuse, maxclients, dummy):
    """An MVD sound's fields into ``f[0:6]`` (flags, index, entity, origin): the entity's
    origin now, an in-game player's from its playerstate (as ``MvdDecoder.entity_origin``)."""
    f[:] = NONE
    f[0], f[1] = u8(b, o), u8(b, o + 1)
    num = u16(b, _sound_entity_at(b, o)) >> 3
    f[2] = num
    if ent_inuse[num]:
        c = num - 1
        if 0 <= c < maxclients and c != dummy and ps_inuse[c] and ps[c, 0] == PM_NORMAL:
            f[3], f[4], f[5] = ps[c, 1], ps[c, 2], ps[c, 3]
        else:
            f[3], f[4], f[5] = ent[num, 8], ent[num, 9], ent[num, 10]


#: what ``scan`` returns: per player row (frame, client, state), per entity row (frame,
#: number, state), the side and fx tables (``SIDE_ROW``, ``FX_ROW``), and the entity rows of
#: in-game players with their pose (as ``messages.player_entities``)
MvdScan = namedtuple("MvdScan", ["status", "gun_seen", "n_frames", "player_frame", "player_client",
                                 "player_state", "entity_frame", "entity_number", "entity_state",
                                 "side", "fx", "pose_row", "pose"])


@njit(cache=True)
def scan(b, size):
    """Decode ``b[:size]`` (``b`` padded by PAD zero bytes, magic already checked) into an
    ``MvdScan``; ``status`` is OK at the end marker, ERR at a fault or a second serverdata."""
    ps = np.zeros((MAX_CLIENTS, NP), np.int64)
    ps_inuse = np.zeros(MAX_CLIENTS, np.bool_)
    ent = np.zeros((MAX_EDICTS, NE), np.int32)  # wire fields are at most 32-bit
    ent_inuse = np.zeros(MAX_EDICTS, np.bool_)
    evented = np.zeros(MAX_EDICTS, np.int64)
    p_cap, e_cap = size // 16 + 64, size // 2 + 1024
    p_frame = np.empty(p_cap, np.int64)
    p_client = np.empty(p_cap, np.int64)
    p_state = np.empty((p_cap, NP), np.int64)
    e_frame = np.empty(e_cap, np.int64)
    e_num = np.empty(e_cap, np.int64)
    e_state = np.empty((e_cap, NE), np.int32)
    side = np.empty((256, SIDE_WIDTH), np.int64)
    fx = np.empty((256, FX_WIDTH), np.int64)
    pe_row = np.empty(256, np.int64)
    pe_pose = np.empty((256, 5), np.int64)
    nf = npl = ne = ns = nx = npe = 0
    maxclients, dummy, gun_seen = 0, -1, False
    hi = 0  # highest entity number ever in use: the snapshot loop stops there
    status = ERR  # until the end marker
    at = 4
    while at + 2 <= size:
        n = u16(b, at)
        if n == 0:
            status = OK
            break
        o, end = at + 2, at + 2 + n
        if n > MVD_MAX_MSGLEN or end > size:
            break
        block_nf = nf
        while o < end:
            cmd = u8(b, o)
            op, extra = cmd & MVD_SVCMD_MASK, cmd >> MVD_SVCMD_BITS
            if op == _FRAME and maxclients:
                o += 1
            else:  # a message we only locate; serverdata is followed by its baseline frame
                if op == _SERVERDATA and not maxclients:
                    nxt, maxclients, dummy = _serverdata(b, o + 1, end, extra)
                elif maxclients and op != _SERVERDATA:
                    nxt = _skip(b, op, extra, o + 1, end, maxclients)
                else:  # a second serverdata (new map) or data before the first: Python path
                    nxt = -1
                if nxt < 0 or nxt > end:
                    o = -1
                    break
                if op == _SOUND:
                    fx = grow(fx, nx + 1)
                    fx[nx, 0], fx[nx, 1], fx[nx, 2], fx[nx, 3], fx[nx, 4] = MVD_SOUND, o, block_nf, nf, 0
                    _sound_fields(b, o + 1, fx[nx, FX_FIELDS:], ps, ps_inuse, ent, ent_inuse,
                                  maxclients, dummy)
                    nx += 1
                    o = nxt
                    continue
                start = _payload_start(op, o + 1)
                if start >= 0:
                    fx = grow(fx, nx + (nxt - start) // 2 + 1)
                    n_fx = _fast_payload(b, start, nxt, fx, nx, block_nf, nf)
                    if n_fx >= 0:
                        nx = n_fx
                        o = nxt
                        continue
                side = grow(side, ns + 1)
                side[ns, 0], side[ns, 1], side[ns, 2], side[ns, 3] = op, extra, o, end
                side[ns, 4], side[ns, 5], side[ns, 6] = nf, block_nf, nxt
                ns += 1
                o = nxt
                if op != _SERVERDATA:
                    continue
            o, hi, nev, gun = frame_body(b, o, end, ps, ps_inuse, ent, ent_inuse, evented,
                                         maxclients, hi)
            if o < 0:
                break
            gun_seen = gun_seen or gun
            p_frame, p_client, p_state = (grow(p_frame, npl + maxclients), grow(p_client, npl + maxclients),
                                          grow(p_state, npl + maxclients))
            e_frame, e_num, e_state = (grow(e_frame, ne + MAX_EDICTS), grow(e_num, ne + MAX_EDICTS),
                                       grow(e_state, ne + MAX_EDICTS))
            pe_row, pe_pose = grow(pe_row, npe + maxclients), grow(pe_pose, npe + maxclients)
            npl, ne, npe = snapshot(nf, maxclients, dummy, hi, ps, ps_inuse, ent, ent_inuse,
                                    p_frame, p_client, p_state, npl, e_frame, e_num, e_state, ne,
                                    pe_row, pe_pose, npe)
            for k in range(nev):  # an event lasts one frame
                ent[evented[k], 18] = 0
            nf += 1
        if o < 0:
            break
        at = end
    return MvdScan(status, gun_seen, nf, p_frame[:npl], p_client[:npl], p_state[:npl], e_frame[:ne],
                   e_num[:ne], e_state[:ne], side[:ns], fx[:nx], pe_row[:npe], pe_pose[:npe])


@njit(cache=True)
def frame_body(b, o, end, ps, ps_inuse, ent, ent_inuse, evented, maxclients, hi):
    """Portal bits, packet players and packet entities at ``o``, applied to the current
    states; -> (offset after, highest entity in use, entities with an event (listed in
    ``evented``), whether a gun index was sent), offset -1 on a fault."""
    o += 1 + u8(b, o)
    gun = False
    while True:
        if o + 1 > end:
            return -1, hi, 0, gun
        num = u8(b, o)
        if num == 255:
            o += 1
            break
        if num >= maxclients or o + 3 > end:
            return -1, hi, 0, gun
        bits = u16(b, o + 1)
        gun = gun or (bits & _PPS_WEAPONINDEX) != 0
        o = packet_playerstate(b, o + 3, bits, ps[num])
        ps_inuse[num] = not bits & _PPS_REMOVE
    nev = 0
    while True:
        if o >= end:
            return -1, hi, 0, gun
        num, bits, o = entity_bits(b, o)
        if num == 0:
            break
        if num >= MAX_EDICTS or o > end:
            return -1, hi, 0, gun
        o = delta_entity(b, o, bits, ent[num])
        ent_inuse[num] = not bits & _U_REMOVE
        hi = max(hi, num)
        if bits & _U_EVENT and ent_inuse[num]:
            evented[nev] = num
            nev += 1
    if o > end:
        return -1, hi, 0, gun
    return o, hi, nev, gun


@njit(cache=True)
def snapshot(nf, maxclients, dummy, hi, ps, ps_inuse, ent, ent_inuse, p_frame, p_client, p_state,
             npl, e_frame, e_num, e_state, ne, pe_row, pe_pose, npe):
    """Frame ``nf``'s rows: every player in the game (not the dummy) and every entity
    present, with the pose of in-game players' entities; -> the new row counts."""
    for c in range(maxclients):
        if ps_inuse[c] and c != dummy:
            p_frame[npl], p_client[npl] = nf, c
            p_state[npl, :] = ps[c]
            npl += 1
    for k in range(1, hi + 1):
        if ent_inuse[k]:
            e_frame[ne], e_num[ne] = nf, k
            e_state[ne, :] = ent[k]
            c = k - 1  # an in-game player's entity: its pose comes from the playerstate
            if c < maxclients and c != dummy and ps_inuse[c] and ps[c, 0] == PM_NORMAL:
                pe_row[npe] = ne
                for j in range(5):
                    pe_pose[npe, j] = ps[c, _POSE[j]]
                npe += 1
            ne += 1
    return npl, ne, npe
