"""Compiled (numba) wire primitives and delta composites of the .dm2 and .mvd2 scans.

Same shape as ``bytereader``/``delta``: one small function per primitive taking
``(buf, offset)``, composites built only from them. They do no bounds checks:
callers pad the buffer (``dm2.scan.PAD``) and check the offset after each
composite. States are rows ``r`` of 2-d int arrays ``s`` in ``delta.ENTITY_FIELDS`` /
``delta.PLAYER_FIELDS`` order, updated in place (an array and a row, not a row view:
each view costs two atomic reference-count updates, as much as a small delta).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import intrinsic

from . import jitcache  # noqa: F401  (first: drops compiled code older than its constants)

from .delta import STATS0
from .protocol import U

# flag bits as plain ints, shared with the reference decoder (numba folds globals into code)
from .delta import (
    _U_ANGLE1, _U_ANGLE2, _U_ANGLE3, _U_EFFECTS16, _U_EFFECTS8, _U_EVENT, _U_FRAME16, _U_FRAME8,
    _U_MODEL, _U_MODEL2, _U_MODEL3, _U_MODEL4, _U_OLDORIGIN, _U_ORIGIN1, _U_ORIGIN2, _U_ORIGIN3,
    _U_RENDERFX16, _U_RENDERFX8, _U_SKIN16, _U_SKIN8, _U_SOLID, _U_SOUND, _PS_BLEND, _PS_FOV,
    _PS_KICKANGLES, _PS_M_DELTA_ANGLES, _PS_M_FLAGS, _PS_M_GRAVITY, _PS_M_ORIGIN, _PS_M_TIME,
    _PS_M_TYPE, _PS_M_VELOCITY, _PS_RDFLAGS, _PS_VIEWANGLES, _PS_VIEWOFFSET, _PS_WEAPONFRAME,
    _PS_WEAPONINDEX,
)
_U_REMOVE = int(U.REMOVE)
_U_MORE1, _U_MORE2, _U_MORE3, _U_NUMBER16 = (int(U.MOREBITS1), int(U.MOREBITS2),
                                              int(U.MOREBITS3), int(U.NUMBER16))

# ---- borrowed arrays ---------------------------------------------------------


@intrinsic
def borrow(typingctx, arr):
    """``arr`` without its reference count: the same data, shape and strides, no owner.

    numba counts references to every array it passes or names, with two atomic
    updates each time (measured: more than half the time of the .dm2 scan). A scan
    hands its inner loops borrowed arrays, whose counts are no-ops. Only for arrays
    the caller keeps alive (its own locals) while the callee runs; never return one.
    """
    def codegen(context, builder, sig, args):
        src = context.make_array(sig.args[0])(context, builder, value=args[0])
        out = context.make_array(sig.return_type)(context, builder)
        context.populate_array(out, data=src.data, shape=src.shape, strides=src.strides,
                               itemsize=src.itemsize, meminfo=None, parent=None)
        return out._getvalue()
    return arr(arr), codegen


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
    if bits & _U_MORE1:
        bits |= u8(b, o) << 8
        o += 1
        if bits & _U_MORE2:
            bits |= u8(b, o) << 16
            o += 1
            if bits & _U_MORE3:
                bits |= u8(b, o) << 24
                o += 1
    if bits & _U_NUMBER16:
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
def delta_entity(b, o, bits, s, r):
    """Apply the fields of ``bits`` to row ``r`` of states ``s`` in place (as
    delta.parse_delta_entity)."""
    s[r, 14], s[r, 15], s[r, 16] = s[r, 8], s[r, 9], s[r, 10]
    s[r, 18] = 0
    if bits & _U_MODEL:
        s[r, 0] = u8(b, o); o += 1
    if bits & _U_MODEL2:
        s[r, 1] = u8(b, o); o += 1
    if bits & _U_MODEL3:
        s[r, 2] = u8(b, o); o += 1
    if bits & _U_MODEL4:
        s[r, 3] = u8(b, o); o += 1
    if bits & _U_FRAME8:
        s[r, 4] = u8(b, o); o += 1
    if bits & _U_FRAME16:
        s[r, 4] = i16(b, o); o += 2
    s[r, 5], o = _sized(b, o, bits, _U_SKIN8, _U_SKIN16, s[r, 5])
    s[r, 6], o = _sized(b, o, bits, _U_EFFECTS8, _U_EFFECTS16, s[r, 6])
    s[r, 7], o = _sized(b, o, bits, _U_RENDERFX8, _U_RENDERFX16, s[r, 7])
    if bits & _U_ORIGIN1:
        s[r, 8] = i16(b, o); o += 2
    if bits & _U_ORIGIN2:
        s[r, 9] = i16(b, o); o += 2
    if bits & _U_ORIGIN3:
        s[r, 10] = i16(b, o); o += 2
    if bits & _U_ANGLE1:
        s[r, 11] = i8(b, o); o += 1
    if bits & _U_ANGLE2:
        s[r, 12] = i8(b, o); o += 1
    if bits & _U_ANGLE3:
        s[r, 13] = i8(b, o); o += 1
    if bits & _U_OLDORIGIN:
        s[r, 14], s[r, 15], s[r, 16] = i16(b, o), i16(b, o + 2), i16(b, o + 4); o += 6
    if bits & _U_SOUND:
        s[r, 17] = u8(b, o); o += 1
    if bits & _U_EVENT:
        s[r, 18] = u8(b, o); o += 1
    if bits & _U_SOLID:
        s[r, 19] = u16(b, o); o += 2
    return o


@njit(cache=True)
def _i16x3(b, o, s, r, k):
    s[r, k], s[r, k + 1], s[r, k + 2] = i16(b, o), i16(b, o + 2), i16(b, o + 4)
    return o + 6


@njit(cache=True)
def _i8x3(b, o, s, r, k):
    s[r, k], s[r, k + 1], s[r, k + 2] = i8(b, o), i8(b, o + 1), i8(b, o + 2)
    return o + 3


@njit(cache=True)
def playerstate(b, o, s, r):
    """Apply an svc_playerinfo body to row ``r`` of ``s`` in place (as delta.parse_playerstate)."""
    flags = u16(b, o)
    o += 2
    if flags & _PS_M_TYPE:
        s[r, 0] = u8(b, o); o += 1
    if flags & _PS_M_ORIGIN:
        o = _i16x3(b, o, s, r, 1)
    if flags & _PS_M_VELOCITY:
        o = _i16x3(b, o, s, r, 4)
    if flags & _PS_M_TIME:
        s[r, 7] = u8(b, o); o += 1
    if flags & _PS_M_FLAGS:
        s[r, 8] = u8(b, o); o += 1
    if flags & _PS_M_GRAVITY:
        s[r, 9] = i16(b, o); o += 2
    if flags & _PS_M_DELTA_ANGLES:
        o = _i16x3(b, o, s, r, 10)
    if flags & _PS_VIEWOFFSET:
        o = _i8x3(b, o, s, r, 13)
    if flags & _PS_VIEWANGLES:
        o = _i16x3(b, o, s, r, 16)
    if flags & _PS_KICKANGLES:
        o = _i8x3(b, o, s, r, 19)
    if flags & _PS_WEAPONINDEX:
        s[r, 22] = u8(b, o); o += 1
    if flags & _PS_WEAPONFRAME:
        s[r, 23] = u8(b, o); o += 1
        o = _i8x3(b, o, s, r, 24)
        o = _i8x3(b, o, s, r, 27)
    if flags & _PS_BLEND:
        for k in range(4):
            s[r, 30 + k] = u8(b, o + k)
        o += 4
    if flags & _PS_FOV:
        s[r, 34] = u8(b, o); o += 1
    if flags & _PS_RDFLAGS:
        s[r, 35] = u8(b, o); o += 1
    return stats(b, o, s, r)


@njit(cache=True)
def stats(b, o, s, r):
    """u32 mask, then one i16 per set bit, into the 32 stat slots of row ``r`` of ``s``."""
    mask = u32(b, o)
    o += 4
    for k in range(32):
        if mask & (1 << k):
            s[r, STATS0 + k] = i16(b, o)
            o += 2
    return o


@njit(cache=True)
def grow(a, need):
    if need <= a.shape[0]:
        return a
    new = np.empty((max(need, 2 * a.shape[0]),) + a.shape[1:], dtype=a.dtype)
    new[:a.shape[0]] = a
    return new


@njit(cache=True)
def grow_rows(e_frame, e_num, e_state, e_fresh, need):
    """The four per-entity-row arrays of a scan, grown together."""
    return grow(e_frame, need), grow(e_num, need), grow(e_state, need), grow(e_fresh, need)
