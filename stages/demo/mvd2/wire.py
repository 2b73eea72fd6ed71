"""Compiled (numba) MVD message bodies for the .mvd2 scan: lengths, payloads, fields.

One small function per MVD message the scan steps over or decodes (``skip``,
``serverdata``, ``payload_start``), the packet playerstate, and the fields of
sounds and of payloads made only of muzzle flashes, temp entities and sounds
(``fast_payload``), as rows of ``FX_ROW``. No bounds checks: as ``fastwire``'s,
callers pad the buffer and check the offset returned.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import jitcache  # noqa: F401  (first: drops compiled code older than its constants)

from ..fastevents import NONE, TEXT_OPS
from ..fastmessages import side_fields, skip_message
from ..fastwire import i8, i16, i32, stats, string_end, u8, u16
from ..protocol import CS_MAXCLIENTS, MAX_CLIENTS, MAX_CONFIGSTRINGS, MAX_EDICTS, PM_NORMAL, SND, Svc
from ..protocol_mvd import Mvd
from .messages import (_PPS_BLEND, _PPS_FOV, _PPS_GUNANGLES, _PPS_GUNOFFSET, _PPS_KICKANGLES,
                       _PPS_M_ORIGIN, _PPS_M_ORIGIN2, _PPS_M_TYPE, _PPS_RDFLAGS, _PPS_STATS,
                       _PPS_VIEWANGLE2, _PPS_VIEWANGLES, _PPS_VIEWOFFSET, _PPS_WEAPONFRAME,
                       _PPS_WEAPONINDEX)

#: a message the scan decodes: op (the svc op, or fastevents.MVD_SOUND), offset, frames
#: before its block, frames before it, the client of its unicast (-1: none), then six
#: fields: those of fastmessages.side_fields for a sound, muzzle flash or temp entity;
#: for a text message (``fastevents.TEXT_OPS``) its level or configstring index (NONE: neither), its
#: string's offset and the offset after its NUL. int64 rows written by position, read by
#: name through ``fastmessages.rows``
FX_ROW = np.dtype([("op", np.int64), ("start", np.int64), ("block_before", np.int64),
                   ("before", np.int64), ("client", np.int64), ("fields", np.int64, (6,))])
FX_WIDTH, FX_FIELDS = FX_ROW.itemsize // 8, 5

# MVD ops and flag bits as plain ints (numba folds globals into the compiled code)
_NOP, _CONFIGSTRING = int(Mvd.NOP), int(Mvd.CONFIGSTRING)
_UNICAST, _UNICAST_R, _MULTICAST_ALL, _MULTICAST_ALL_R = (int(Mvd.UNICAST), int(Mvd.UNICAST_R),
                                                          int(Mvd.MULTICAST_ALL), int(Mvd.MULTICAST_ALL_R))
_MULTICAST_PHS, _MULTICAST_PVS_R = int(Mvd.MULTICAST_PHS), int(Mvd.MULTICAST_PVS_R)
_SOUND, _PRINT = int(Mvd.SOUND), int(Mvd.PRINT)
_SND_VOLUME, _SND_ATTN, _SND_OFFSET = int(SND.VOLUME), int(SND.ATTENUATION), int(SND.OFFSET)
_SVC_MUZZLEFLASH, _SVC_MUZZLEFLASH2 = int(Svc.MUZZLEFLASH), int(Svc.MUZZLEFLASH2)
_SVC_TEMP_ENTITY, _SVC_SOUND, _SVC_NOP = int(Svc.TEMP_ENTITY), int(Svc.SOUND), int(Svc.NOP)
_SVC_PRINT, _SVC_CONFIGSTRING = int(Svc.PRINT), int(Svc.CONFIGSTRING)


@njit(cache=True)
def packet_playerstate(b, o, bits, s, r):
    """Apply an MVD packet playerstate (``PPS`` bits) to row ``r`` of ``s``; as
    ``messages.parse_packet_playerstate``."""
    if bits & _PPS_M_TYPE:
        s[r, 0] = u8(b, o); o += 1
    if bits & _PPS_M_ORIGIN:
        s[r, 1], s[r, 2] = i16(b, o), i16(b, o + 2); o += 4
    if bits & _PPS_M_ORIGIN2:
        s[r, 3] = i16(b, o); o += 2
    if bits & _PPS_VIEWOFFSET:
        s[r, 13], s[r, 14], s[r, 15] = i8(b, o), i8(b, o + 1), i8(b, o + 2); o += 3
    if bits & _PPS_VIEWANGLES:
        s[r, 16], s[r, 17] = i16(b, o), i16(b, o + 2); o += 4
    if bits & _PPS_VIEWANGLE2:
        s[r, 18] = i16(b, o); o += 2
    if bits & _PPS_KICKANGLES:
        s[r, 19], s[r, 20], s[r, 21] = i8(b, o), i8(b, o + 1), i8(b, o + 2); o += 3
    if bits & _PPS_WEAPONINDEX:
        s[r, 22] = u8(b, o); o += 1
    if bits & _PPS_WEAPONFRAME:
        s[r, 23] = u8(b, o); o += 1
    if bits & _PPS_GUNOFFSET:
        s[r, 24], s[r, 25], s[r, 26] = i8(b, o), i8(b, o + 1), i8(b, o + 2); o += 3
    if bits & _PPS_GUNANGLES:
        s[r, 27], s[r, 28], s[r, 29] = i8(b, o), i8(b, o + 1), i8(b, o + 2); o += 3
    if bits & _PPS_BLEND:
        for k in range(4):
            s[r, 30 + k] = u8(b, o + k)
        o += 4
    if bits & _PPS_FOV:
        s[r, 34] = u8(b, o); o += 1
    if bits & _PPS_RDFLAGS:
        s[r, 35] = u8(b, o); o += 1
    if bits & _PPS_STATS:
        o = stats(b, o, s, r)
    return o


@njit(cache=True)
def configstring_list(b, o, end):
    """A serverdata's configstrings at ``o`` (u16 index, string; MAX_CONFIGSTRINGS ends
    them) -> (indices, string starts, offsets after each NUL, offset after the list), the
    offset -1 if the list does not read to its end before ``end``."""
    cap = 256
    index, start, stop = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64)
    n = 0
    while True:
        if o + 2 > end:
            return index[:0], start[:0], stop[:0], -1
        k = u16(b, o)
        o += 2
        if k == MAX_CONFIGSTRINGS:
            return index[:n], start[:n], stop[:n], o
        s = o
        o = string_end(b, o, end)
        if k > MAX_CONFIGSTRINGS or o < 0:
            return index[:0], start[:0], stop[:0], -1
        if n == cap:
            cap *= 2
            index, start, stop = grow_to(index, cap), grow_to(start, cap), grow_to(stop, cap)
        index[n], start[n], stop[n] = k, s, o
        n += 1


@njit(cache=True)
def grow_to(a, n):
    out = np.empty(n, a.dtype)
    out[:len(a)] = a
    return out


@njit(cache=True)
def serverdata(b, o, end, extra):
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
def payload_start(op, o):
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
def skip(b, op, extra, o, end, maxclients):
    """Offset after the non-frame message ``op`` whose body starts at ``o``; -1 on a fault."""
    if op == _NOP:
        return o
    if op == _CONFIGSTRING:  # u16 index, string
        if u16(b, o) >= MAX_CONFIGSTRINGS:
            return -1
        return string_end(b, o + 2, end)
    start = payload_start(op, o)
    if start >= 0:
        if (op == _UNICAST or op == _UNICAST_R) and u8(b, o + 1) >= maxclients:
            return -1
        return start + (u8(b, o) | (extra << 8))
    if op == _SOUND:
        o = sound_entity_at(b, o)
        if (u16(b, o) >> 3) >= MAX_EDICTS:
            return -1
        return o + 2
    if op == _PRINT:  # u8 level, string
        return string_end(b, o + 1, end)
    return -1


@njit(cache=True)
def sound_entity_at(b, o):
    """Offset of the u16 entity << 3 | channel of an MVD sound whose body starts at ``o``."""
    flags = u8(b, o)
    return (o + 2 + (flags & _SND_VOLUME != 0) + (flags & _SND_ATTN != 0)
            + (flags & _SND_OFFSET != 0))


@njit(cache=True)
def fast_payload(b, o, end, fx, n, block_before, before, client):
    """Decode a payload ``b[o:end]`` (of a unicast to ``client``, or -1) made only of muzzle
    flashes, temp entities, sounds, text messages and nops into ``fx`` rows from ``n``;
    -> the new row count, or -1 if it holds anything else (the Python handlers then read
    it whole)."""
    while o < end:
        op = u8(b, o)
        text = op in TEXT_OPS
        if not (text or op == _SVC_MUZZLEFLASH or op == _SVC_MUZZLEFLASH2 or op == _SVC_TEMP_ENTITY
                or op == _SVC_SOUND or op == _SVC_NOP):
            return -1
        nxt = skip_message(b, op, o + 1, end)
        if nxt < 0 or nxt > end:
            return -1
        if op != _SVC_NOP:
            fx[n, 0], fx[n, 1], fx[n, 2], fx[n, 3], fx[n, 4] = op, o, block_before, before, client
            if text:
                text_fields(b, op, o + 1, nxt, fx[n, FX_FIELDS:])
            else:
                side_fields(b, op, o + 1, fx[n, FX_FIELDS:])
            n += 1
        o = nxt
    return n


@njit(cache=True)
def text_fields(b, op, o, after, f):
    """A text message's fields (body at ``o``, the message ending at ``after``) into ``f``:
    level (print) or index (configstring), string offset, offset after its NUL."""
    f[:] = NONE
    if op == _SVC_PRINT:
        f[0], o = u8(b, o), o + 1
    elif op == _SVC_CONFIGSTRING:
        f[0], o = u16(b, o), o + 2
    f[1], f[2] = o, after


@njit(cache=True)
def sound_fields(b, o, f, ps, ps_inuse, ent, ent_inuse, maxclients, dummy):
    """An MVD sound's fields into ``f[0:6]`` (flags, index, entity, origin): the entity's
    origin now, an in-game player's from its playerstate (as ``MvdDecoder.entity_origin``)."""
    f[:] = NONE
    f[0], f[1] = u8(b, o), u8(b, o + 1)
    num = u16(b, sound_entity_at(b, o)) >> 3
    f[2] = num
    if ent_inuse[num]:
        c = num - 1
        if 0 <= c < maxclients and c != dummy and ps_inuse[c] and ps[c, 0] == PM_NORMAL:
            f[3], f[4], f[5] = ps[c, 1], ps[c, 2], ps[c, 3]
        else:
            f[3], f[4], f[5] = ent[num, 8], ent[num, 9], ent[num, 10]
