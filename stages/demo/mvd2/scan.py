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

import numpy as np
from numba import njit

from .. import jitcache  # noqa: F401  (first: drops compiled code older than its constants)

from ..delta import ENTITY_FIELDS, PLAYER_FIELDS
from ..fastevents import MVD_SOUND, NONE
from ..fastmessages import side_fields, skip_message
from ..fastwire import (_U_EVENT, _U_REMOVE, delta_entity, entity_bits, i8, i16, i32, stats,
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
SIDE_WIDTH = 7  # op, extra bits, offset of the command byte, block end, frames before,
#                 frames before the block, offset after the message
FX_WIDTH = 11  # op (svc op, or fastevents.MVD_SOUND), offset, frames before the block,
#               frames before, unused (0), then the six fields of fastmessages.side_fields
#               (at 5:11, where side_fields writes them)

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
            side_fields(b, op, o + 1, fx[n])
            n += 1
        o = nxt
    return n


@njit(cache=True)
def _sound_row(b, o, row, ps, ps_inuse, ent, ent_inuse, maxclients, dummy):
    """An MVD sound's fields into ``row[5:11]`` (flags, index, entity, origin): the entity's
    origin now, an in-game player's from its playerstate (as ``MvdDecoder.entity_origin``)."""
    row[5:11] = NONE
    row[5], row[6] = u8(b, o), u8(b, o + 1)
    num = u16(b, _sound_entity_at(b, o)) >> 3
    row[7] = num
    if ent_inuse[num]:
        c = num - 1
        if 0 <= c < maxclients and c != dummy and ps_inuse[c] and ps[c, 0] == PM_NORMAL:
            row[8], row[9], row[10] = ps[c, 1], ps[c, 2], ps[c, 3]
        else:
            row[8], row[9], row[10] = ent[num, 8], ent[num, 9], ent[num, 10]


@njit(cache=True)
def _grow(a, need):
    if need <= a.shape[0]:
        return a
    new = np.empty((max(need, 2 * a.shape[0]),) + a.shape[1:], dtype=a.dtype)
    new[:a.shape[0]] = a
    return new


@njit(cache=True)
def scan(b, size):
    """Decode ``b[:size]`` (``b`` padded by PAD zero bytes, magic already checked).

    Returns ``(status, gun_seen, n_frames, p_frame, p_client, p_state, n_players,
    e_frame, e_num, e_state, n_ents, side, n_side, fx, n_fx, pe_row, pe_pose,
    n_pe)``: ``side`` rows are
    the messages left to the Python handlers, ``fx`` rows (``FX_WIDTH``) the sounds,
    muzzle flashes and temp entities decoded here, ``pe_*`` the entity rows of in-game
    players with their pose (as ``messages.player_entities``).
    """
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
    at = 4
    while True:
        if at + 2 > size:
            return ERR, gun_seen, nf, p_frame, p_client, p_state, npl, e_frame, e_num, e_state, ne, side, ns, fx, nx, pe_row, pe_pose, npe
        n = u16(b, at)
        if n == 0:
            return OK, gun_seen, nf, p_frame, p_client, p_state, npl, e_frame, e_num, e_state, ne, side, ns, fx, nx, pe_row, pe_pose, npe
        o, end = at + 2, at + 2 + n
        if n > MVD_MAX_MSGLEN or end > size:
            return ERR, gun_seen, nf, p_frame, p_client, p_state, npl, e_frame, e_num, e_state, ne, side, ns, fx, nx, pe_row, pe_pose, npe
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
                    return ERR, gun_seen, nf, p_frame, p_client, p_state, npl, e_frame, e_num, e_state, ne, side, ns, fx, nx, pe_row, pe_pose, npe
                if op == _SOUND:
                    fx = _grow(fx, nx + 1)
                    fx[nx, 0], fx[nx, 1], fx[nx, 2], fx[nx, 3], fx[nx, 4] = MVD_SOUND, o, block_nf, nf, 0
                    _sound_row(b, o + 1, fx[nx], ps, ps_inuse, ent, ent_inuse, maxclients, dummy)
                    nx += 1
                    o = nxt
                    continue
                start = _payload_start(op, o + 1)
                if start >= 0:
                    fx = _grow(fx, nx + (nxt - start) // 2 + 1)
                    n_fx = _fast_payload(b, start, nxt, fx, nx, block_nf, nf)
                    if n_fx >= 0:
                        nx = n_fx
                        o = nxt
                        continue
                side = _grow(side, ns + 1)
                side[ns, 0], side[ns, 1], side[ns, 2], side[ns, 3] = op, extra, o, end
                side[ns, 4], side[ns, 5], side[ns, 6] = nf, block_nf, nxt
                ns += 1
                o = nxt
                if op != _SERVERDATA:
                    continue
            # ---- frame body: portal bits, packet players, packet entities ----
            o += 1 + u8(b, o)
            while True:
                if o + 1 > end:
                    return ERR, gun_seen, nf, p_frame, p_client, p_state, npl, e_frame, e_num, e_state, ne, side, ns, fx, nx, pe_row, pe_pose, npe
                num = u8(b, o)
                if num == 255:
                    o += 1
                    break
                if num >= maxclients or o + 3 > end:
                    return ERR, gun_seen, nf, p_frame, p_client, p_state, npl, e_frame, e_num, e_state, ne, side, ns, fx, nx, pe_row, pe_pose, npe
                bits = u16(b, o + 1)
                gun_seen = gun_seen or (bits & _PPS_WEAPONINDEX) != 0
                o = packet_playerstate(b, o + 3, bits, ps[num])
                ps_inuse[num] = not bits & _PPS_REMOVE
            nev = 0
            while True:
                if o >= end:
                    return ERR, gun_seen, nf, p_frame, p_client, p_state, npl, e_frame, e_num, e_state, ne, side, ns, fx, nx, pe_row, pe_pose, npe
                num, bits, o = entity_bits(b, o)
                if num == 0:
                    break
                if num >= MAX_EDICTS or o > end:
                    return ERR, gun_seen, nf, p_frame, p_client, p_state, npl, e_frame, e_num, e_state, ne, side, ns, fx, nx, pe_row, pe_pose, npe
                o = delta_entity(b, o, bits, ent[num])
                ent_inuse[num] = not bits & _U_REMOVE
                hi = max(hi, num)
                if bits & _U_EVENT and ent_inuse[num]:
                    evented[nev] = num
                    nev += 1
            if o > end:
                return ERR, gun_seen, nf, p_frame, p_client, p_state, npl, e_frame, e_num, e_state, ne, side, ns, fx, nx, pe_row, pe_pose, npe
            # ---- snapshot ----
            p_frame, p_client, p_state = (_grow(p_frame, npl + maxclients),
                                          _grow(p_client, npl + maxclients),
                                          _grow(p_state, npl + maxclients))
            for c in range(maxclients):
                if ps_inuse[c] and c != dummy:
                    p_frame[npl], p_client[npl] = nf, c
                    for j in range(NP):
                        p_state[npl, j] = ps[c, j]
                    npl += 1
            e_frame, e_num, e_state = (_grow(e_frame, ne + MAX_EDICTS), _grow(e_num, ne + MAX_EDICTS),
                                       _grow(e_state, ne + MAX_EDICTS))
            pe_row, pe_pose = _grow(pe_row, npe + maxclients), _grow(pe_pose, npe + maxclients)
            for k in range(1, hi + 1):
                if ent_inuse[k]:
                    e_frame[ne], e_num[ne] = nf, k
                    for j in range(NE):
                        e_state[ne, j] = ent[k, j]
                    c = k - 1  # an in-game player's entity: its pose comes from the playerstate
                    if c < maxclients and c != dummy and ps_inuse[c] and ps[c, 0] == PM_NORMAL:
                        pe_row[npe] = ne
                        for j in range(5):
                            pe_pose[npe, j] = ps[c, _POSE[j]]
                        npe += 1
                    ne += 1
            for k in range(nev):
                ent[evented[k], 18] = 0
            nf += 1
        at = end
