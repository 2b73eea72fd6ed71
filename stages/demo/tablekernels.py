"""Compiled (numba) splits of decoded state matrices into typed table columns.

The decoders keep one row per entity (or playerstate) per frame, all fields of
a row side by side, because that is how deltas are applied. A table wants the
opposite: one contiguous array per field. Taking each field out with numpy
reads the whole matrix once per field (every row's cache line, for a few bytes
of it); these kernels read each row once and write every field's column in the
same pass, already in its schema type and unit. Outputs are passed in, so the
caller can take them from Arrow's memory pool (reused from one demo to the next).

Units: coordinates (1/8 unit) and 8-bit angles (360/256 degrees) are products
computed in float32, which is exact: the wire values are at most 16-bit and the
scales 2**-3 and 45 / 2**5, so every product fits float32's 24-bit mantissa.
16-bit view angles are wrapped to [-180, 180) and scaled in float64, then
rounded to float32.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import jitcache  # noqa: F401  (first: drops compiled code older than its constants)

from .bytereader import ANGLE8_SCALE, ANGLE16_SCALE, COORD_SCALE
from .delta import E, P, STATS0
from .protocol import MAX_MODELS, MAX_STATS, STAT_AMMO, STAT_ARMOR, STAT_FRAGS, STAT_HEALTH

_COORD = np.float32(COORD_SCALE)
_ANGLE8 = np.float32(ANGLE8_SCALE)

# entity and playerstate field positions as plain ints (numba folds them into the code)
_E_MODEL, _E_MODEL2, _E_FRAME = E["modelindex"], E["modelindex2"], E["frame"]
_E_SKIN, _E_EFFECTS, _E_RENDERFX = E["skin"], E["effects"], E["renderfx"]
_E_ORIGIN, _E_ANGLE = E["origin_x"], E["angle_x"]
_E_SOUND, _E_EVENT, _E_SOLID = E["sound"], E["event"], E["solid"]
#: the wire fields an entities row keeps (the event aside: it is kept only where fresh)
_E_KEPT = (_E_MODEL, _E_MODEL2, _E_FRAME, _E_SKIN, _E_EFFECTS, _E_RENDERFX, _E_ORIGIN,
           _E_ORIGIN + 1, _E_ORIGIN + 2, _E_ANGLE, _E_ANGLE + 1, _E_ANGLE + 2, _E_SOUND, _E_SOLID)
#: per wire field, -1 where an entities row keeps it and 0 elsewhere: the kept fields of two
#: rows compare in one pass without a branch (with an exit at the first difference, and the
#: pose loop inlined, ``entity_changes`` took 3.4x as long on lights-base3)
_KEPT_MASK = np.zeros(len(E), np.int32)
_KEPT_MASK[list(_E_KEPT)] = -1
_P_TYPE, _P_FLAGS, _P_GUN = P["pm_type"], P["pm_flags"], P["gunindex"]
_P_ORIGIN, _P_VELOCITY, _P_ANGLES = P["origin_x"], P["velocity_x"], P["pitch"]


@njit(cache=True)
def angle16_deg(v):
    """One i16 wire angle -> degrees in [-180, 180), rounded to float32."""
    w = ((np.int64(v) + 32768) % 65536) - 32768
    return np.float32(w * ANGLE16_SCALE)


@njit(cache=True)
def model_slot(index):
    """Row of a model name table (``[None] + CS_MODELS[1:]``): 0 for none or out of range."""
    return index if 0 < index < MAX_MODELS else 0


@njit(cache=True)
def nulls_to_bitmap(name, valid):
    """Entries -1 (no name) of ``name`` made 0, and Arrow's validity bitmap of them packed
    into ``valid`` ((n + 7) // 8 bytes, the bits past the last row 0); -> how many."""
    n = name.shape[0]
    missing = 0
    for byte in range(valid.shape[0]):
        bits = 0
        for j in range(min(8, n - 8 * byte)):
            i = 8 * byte + j
            if name[i] < 0:
                name[i] = 0
                missing += 1
            else:
                bits |= 1 << j
        valid[byte] = bits
    return missing


@njit(cache=True, inline="always")
def _differs(states, row_state, row_fresh, pose_row, pose, i, j):
    """Whether entity rows i and j differ in a column of the table: the wire fields it
    keeps (raw, so equal here means equal there), the event (only in a fresh row), or
    the ``pose`` row it is given instead (``pose_row``: -1 for none; empty: none has)."""
    a, b = row_state[i], row_state[j]
    acc = 0
    if a != b:
        for c in range(_KEPT_MASK.shape[0]):
            acc |= (states[a, c] ^ states[b, c]) & _KEPT_MASK[c]
    ea = states[a, _E_EVENT] if row_fresh[i] else 0
    eb = states[b, _E_EVENT] if row_fresh[j] else 0
    if acc != 0 or ea != eb:
        return True
    return pose_row.shape[0] > 0 and _pose_differs(pose_row, pose, i, j)


@njit(cache=True)
def _pose_differs(pose_row, pose, i, j):
    """Whether rows i and j have different ``pose`` rows (one of them none: -1). Not inlined:
    inlined, its loop slowed the common case of ``entity_changes`` (no pose) 1.6x."""
    pa, pb = pose_row[i], pose_row[j]
    if (pa < 0) != (pb < 0):
        return True
    if pa >= 0:
        for c in range(pose.shape[1]):
            if pose[pa, c] != pose[pb, c]:
                return True
    return False


@njit(cache=True)
def entity_changes(frames, frame, number, states, row_state, row_fresh, pose_row, pose, keep_all, src,
                   removed, out_frame):
    """The rows of the changes table, from every entity row of a demo.

    ``frames``: the demo's frames, ascending (every row's among them); rows come in frame
    order, numbers ascending within a frame (else -> -1). Frame k gets a row for each
    entity that appears in it (absent from frame k - 1), that differs from its row of
    frame k - 1 (``_differs``), and, flagged ``removed``, for each entity of frame k - 1
    that it lacks (that row repeats the entity's last values). Every row of a frame with
    ``keep_all`` is kept. Output row m: ``src[m]`` the entity row it copies,
    ``out_frame[m]`` its frame; -> how many (at most 2 * rows).
    """
    n = frame.shape[0]
    plain = pose_row.shape[0] == 0
    m = 0
    a = 0  # this frame's rows: a .. b
    p0, p1 = 0, 0  # the previous frame's
    for k in range(frames.shape[0]):
        f = frames[k]
        b = a
        while b < n and frame[b] == f:
            if b > a and number[b] < number[b - 1]:
                return -1
            b += 1
        if b < n and frame[b] < f:
            return -1
        i, j = a, p0
        while i < b or j < p1:
            if j >= p1 or (i < b and number[i] < number[j]):  # appears
                src[m], removed[m], out_frame[m] = i, False, f
                m += 1
                i += 1
            elif i >= b or number[j] < number[i]:  # left
                src[m], removed[m], out_frame[m] = j, True, f
                m += 1
                j += 1
            else:
                same = (plain and row_state[i] == row_state[j] and row_fresh[i] == row_fresh[j]
                        and not keep_all[k])  # (carried over: the common case)
                if not same and (keep_all[k] or _differs(states, row_state, row_fresh, pose_row, pose, i, j)):
                    src[m], removed[m], out_frame[m] = i, False, f
                    m += 1
                i += 1
                j += 1
        p0, p1 = a, b
        a = b
    return m if a == n else -1


@njit(cache=True)
def split_entities(states, src, row_state, row_fresh, row_number, names, number,
                   ints16, ints32, ints64, floats, name, valid):
    """Entity rows into columns: output row i is entity row ``src[i]``, which has the
    state ``states[row_state[src[i]]]`` (a row of len(ENTITY_FIELDS) wire integers) and
    its event only if ``row_fresh[src[i]]`` (an entity carried over from an earlier frame
    has none).

    ``number``: ``row_number[src]`` as int16; ``ints16`` rows: modelindex, modelindex2, sound, event;
    ``ints32``: anim_frame, solid; ``ints64``: skin, effects, renderfx; ``floats``:
    origin x, y, z, angle x, y, z; ``name``: the model's entry in the names set,
    ``names[model_slot]`` (0 where it has none), and ``valid`` ((n + 7) // 8 bytes)
    Arrow's validity bitmap of that, so the dictionary column is made from these buffers
    as they are. Returns how many rows have no model name. (Rows are read by index, not
    as row views: a view costs two atomic reference-count updates.)
    """
    for i in range(src.shape[0]):
        s = src[i]
        r = row_state[s]
        number[i] = row_number[s]
        ints16[0, i] = states[r, _E_MODEL]
        ints16[1, i] = states[r, _E_MODEL2]
        ints16[2, i] = states[r, _E_SOUND]
        ints16[3, i] = states[r, _E_EVENT] if row_fresh[s] else 0
        ints32[0, i] = states[r, _E_FRAME]
        ints32[1, i] = states[r, _E_SOLID]
        ints64[0, i] = states[r, _E_SKIN]
        ints64[1, i] = states[r, _E_EFFECTS]
        ints64[2, i] = states[r, _E_RENDERFX]
        for k in range(3):
            floats[k, i] = np.float32(states[r, _E_ORIGIN + k]) * _COORD
            floats[3 + k, i] = np.float32(states[r, _E_ANGLE + k]) * _ANGLE8
        name[i] = names[model_slot(np.int16(states[r, _E_MODEL]))]
    return nulls_to_bitmap(name, valid)


@njit(cache=True)
def split_players(st, names, ints16, floats, stats, vitals, name, valid):
    """Playerstate rows ``st`` (n, len(PLAYER_FIELDS)) into columns.

    ``ints16`` rows: pm_type, pm_flags, gunindex; ``floats``: origin x, y, z,
    velocity x, y, z, pitch, yaw, roll; ``stats`` (n, MAX_STATS) the raw stats and
    ``vitals`` rows four of them, health, armor, ammo, frags (contiguous columns);
    ``name`` and ``valid``: the gun model's entry in the names set and its validity
    bitmap (as in ``split_entities``). Returns how many rows have no gun model name.
    """
    for i in range(st.shape[0]):
        ints16[0, i] = st[i, _P_TYPE]
        ints16[1, i] = st[i, _P_FLAGS]
        ints16[2, i] = st[i, _P_GUN]
        for k in range(3):
            floats[k, i] = np.float32(st[i, _P_ORIGIN + k]) * _COORD
            floats[3 + k, i] = np.float32(st[i, _P_VELOCITY + k]) * _COORD
            floats[6 + k, i] = angle16_deg(st[i, _P_ANGLES + k])
        for k in range(MAX_STATS):
            stats[i, k] = st[i, STATS0 + k]
        vitals[0, i] = st[i, STATS0 + STAT_HEALTH]
        vitals[1, i] = st[i, STATS0 + STAT_ARMOR]
        vitals[2, i] = st[i, STATS0 + STAT_AMMO]
        vitals[3, i] = st[i, STATS0 + STAT_FRAGS]
        name[i] = names[model_slot(np.int16(st[i, _P_GUN]))]
    return nulls_to_bitmap(name, valid)
