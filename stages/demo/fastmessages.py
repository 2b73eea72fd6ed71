"""Compiled (numba) svc message lengths and fields, shared by the .dm2 and .mvd2 scans.

``skip_message`` gives the exact wire length of every non-frame server message
(so a scan steps over the ones it leaves to the Python parsers of
``messages.py``); ``side_fields`` decodes the fields of the frequent ones
(muzzle flashes, temp entities, sounds, configstring indices) that
``fastevents`` turns into event blocks. An MVD payload holds the same messages.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import jitcache  # noqa: F401  (first: drops compiled code older than its constants)

from .fastevents import NONE  # "no value" in the side-message fields
from .fastwire import i16, i32, string_end, u8, u16
from .protocol import MAX_EDICTS, PROTOCOL_VERSION_DEFAULT, SND, TE, TE_PAYLOADS, Svc

# temp entity payload sizes (-1: no layout); STEAM adds an i32 when its id != -1
_SIZES = {"p": 6, "d": 1, "b": 1, "s": 2}
_CODES = {"p": 1, "d": 2, "b": 3, "s": 4}
TE_SIZE = np.full(256, -1, dtype=np.int64)
TE_CODES = np.zeros((256, 8), dtype=np.int64)  # field codes in wire order, 0 = end
for _t, _layout in TE_PAYLOADS.items():
    TE_SIZE[_t] = sum(_SIZES[c] for c in _layout)
    TE_CODES[_t, :len(_layout)] = [_CODES[c] for c in _layout]

# plain ints (numba freezes module globals into the compiled code)
_SVC_MUZZLEFLASH = int(Svc.MUZZLEFLASH)
_SVC_MUZZLEFLASH2 = int(Svc.MUZZLEFLASH2)
_SVC_TEMP_ENTITY = int(Svc.TEMP_ENTITY)
_SVC_LAYOUT = int(Svc.LAYOUT)
_SVC_INVENTORY = int(Svc.INVENTORY)
_SVC_NOP = int(Svc.NOP)
_SVC_DISCONNECT = int(Svc.DISCONNECT)
_SVC_RECONNECT = int(Svc.RECONNECT)
_SVC_SOUND = int(Svc.SOUND)
_SVC_PRINT = int(Svc.PRINT)
_SVC_STUFFTEXT = int(Svc.STUFFTEXT)
_SVC_SERVERDATA = int(Svc.SERVERDATA)
_SVC_CONFIGSTRING = int(Svc.CONFIGSTRING)
_SVC_CENTERPRINT = int(Svc.CENTERPRINT)
_SVC_DOWNLOAD = int(Svc.DOWNLOAD)
_SND_VOLUME, _SND_ATTN, _SND_POS, _SND_ENT, _SND_OFFSET = (int(SND.VOLUME), int(SND.ATTENUATION),
                                                          int(SND.POS), int(SND.ENT), int(SND.OFFSET))
_TE_STEAM = int(TE.STEAM)

@njit(cache=True)
def skip_message(b, op, o, end):
    """Offset after the non-frame message ``op`` whose payload starts at ``o``; -1 on a fault."""
    if op == _SVC_MUZZLEFLASH or op == _SVC_MUZZLEFLASH2:  # muzzleflash(2): i16 entity, u8
        e = i16(b, o)
        if e < 1 or e >= MAX_EDICTS:
            return -1
        return o + 3
    if op == _SVC_TEMP_ENTITY:  # temp entity
        n = TE_SIZE[u8(b, o)]
        if n < 0:
            return -1
        if u8(b, o) == _TE_STEAM and i16(b, o + 1) != -1:
            n += 4
        return o + 1 + n
    if op == _SVC_LAYOUT or op == _SVC_STUFFTEXT or op == _SVC_CENTERPRINT:  # layout, stufftext, centerprint
        return string_end(b, o, end)
    if op == _SVC_INVENTORY:
        return o + 512
    if op == _SVC_NOP or op == _SVC_DISCONNECT or op == _SVC_RECONNECT:
        return o
    if op == _SVC_SOUND:  # sound
        flags = u8(b, o)
        o += 2
        o += (flags & _SND_VOLUME != 0) + (flags & _SND_ATTN != 0) + (flags & _SND_OFFSET != 0)
        if flags & _SND_ENT:
            if (u16(b, o) >> 3) >= MAX_EDICTS:
                return -1
            o += 2
        if flags & _SND_POS:
            o += 6
        return o
    if op == _SVC_PRINT:  # print
        return string_end(b, o + 1, end)
    if op == _SVC_SERVERDATA:  # serverdata
        if i32(b, o) != PROTOCOL_VERSION_DEFAULT:
            return -1
        o = string_end(b, o + 9, end)
        if o < 0:
            return -1
        return string_end(b, o + 2, end)
    if op == _SVC_CONFIGSTRING:  # configstring
        return string_end(b, o + 2, end)
    if op == _SVC_DOWNLOAD:  # download
        size = i16(b, o)
        if size < -1:
            return -1
        return o + 3 + max(size, 0)
    return -1


@njit(cache=True)
def side_fields(b, op, o, f):
    """Decoded fields of a muzzle flash, temp entity or sound at ``o`` into ``f[0:6]``.

    muzzleflash: entity, weapon; temp entity: type, first entity, first pos (x, y, z);
    sound: flags, index, entity, pos (x, y, z); configstring: index. Absent values are NONE.
    """
    f[:] = NONE
    if op == _SVC_MUZZLEFLASH or op == _SVC_MUZZLEFLASH2:
        f[0], f[1] = i16(b, o), u8(b, o + 2)
    elif op == _SVC_TEMP_ENTITY:
        t = u8(b, o)
        f[0] = t
        o += 1
        for k in range(8):
            c = TE_CODES[t, k]
            if c == 0:
                break
            if c == 1:
                if f[2] == NONE:
                    f[2], f[3], f[4] = i16(b, o), i16(b, o + 2), i16(b, o + 4)
                o += 6
            elif c == 4:
                if f[1] == NONE:
                    f[1] = i16(b, o)
                o += 2
            else:
                o += 1
    elif op == _SVC_CONFIGSTRING:
        f[0] = i16(b, o)
    elif op == _SVC_SOUND:
        flags = u8(b, o)
        f[0], f[1] = flags, u8(b, o + 1)
        o += 2 + (flags & _SND_VOLUME != 0) + (flags & _SND_ATTN != 0) + (flags & _SND_OFFSET != 0)
        if flags & _SND_ENT:
            f[2] = u16(b, o) >> 3
            o += 2
        if flags & _SND_POS:
            f[3], f[4], f[5] = i16(b, o), i16(b, o + 2), i16(b, o + 4)


#: a message the scan located: one int64 row, written by the compiled code by position;
#: read by name through ``rows`` (a structured view of the same memory, no copy).
#: ``fields`` are ``side_fields`` (NONE where absent)
SIDE_ROW = np.dtype([("op", np.int64), ("start", np.int64), ("end", np.int64),
                     ("before", np.int64), ("after", np.int64), ("fields", np.int64, (6,))])
SIDE_OP, SIDE_START, SIDE_END, SIDE_BEFORE, SIDE_AFTER, SIDE_FIELDS = range(6)
SIDE_WIDTH = SIDE_ROW.itemsize // 8


def rows(table: np.ndarray, row: np.dtype) -> np.ndarray:
    """The (n, width) int64 ``table`` of a scan as n records of ``row`` (named columns)."""
    table = np.ascontiguousarray(table)
    return table.view(row).reshape(len(table))
