"""Event rows of the messages the compiled scans decode themselves, as whole columns.

Muzzle flashes, temp entities and sounds are the frequent messages (thousands
per demo). The scans of ``dm2_fast`` and ``mvd2_fast`` decode their fields into
rows of ``side_fields`` layout; here those rows become event blocks, the same
rows ``messages.parse_*`` and ``mvd2.MvdDecoder._parse_sound`` would add one
by one (tested: the fast and the reference paths give equal tables).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from .bytereader import COORD_SCALE
from .columns import DemoColumns, repeat_string
from .protocol import CS_SOUNDS, MAX_SOUNDS, TE, Mvd, Svc

#: "no value" in a decoded field (the scans' ``NONE``)
NONE = -(1 << 40)
#: op of an MVD sound record among svc ops (an MVD sound also names the player it comes from)
MVD_SOUND = 256 + int(Mvd.SOUND)
FAST_OPS = np.array([Svc.MUZZLEFLASH, Svc.MUZZLEFLASH2, Svc.TEMP_ENTITY, Svc.SOUND, MVD_SOUND],
                    np.int64)
#: op -> is one of FAST_OPS (a table lookup: np.isin costs a sort on every call)
IS_FAST_OP = np.zeros(512, bool)
IS_FAST_OP[FAST_OPS] = True
#: temp entity names by type (a u8 on the wire), null where unknown
_TE_NAME_ARRAY = pa.array([{int(t): t.name.lower() for t in TE}.get(k) for k in range(256)],
                          pa.string())


def values_as_of(key: np.ndarray, index: np.ndarray, h_key: np.ndarray, h_index: np.ndarray,
                 h_value: list[str | None]) -> pa.Array:
    """For each query (stream position ``key``, configstring ``index``), the value
    that index last got before that position in the history ``h_*`` (null if none):
    what a client's table held when the message arrived."""
    if not len(h_key):
        return pa.nulls(len(key), pa.string())
    key, index, h_key, h_index = (np.asarray(a, np.int64) for a in (key, index, h_key, h_index))
    order = np.lexsort((h_key, h_index))
    hk = h_index[order] * (1 << 40) + h_key[order]
    at = np.searchsorted(hk, index * (1 << 40) + key, side="left") - 1
    ok = (at >= 0) & (h_index[order][np.maximum(at, 0)] == index)
    rows = np.where(ok, order[np.maximum(at, 0)], len(h_value))
    return pa.array(list(h_value) + [None], pa.string()).take(pa.array(rows))


def add_side_events(cols: DemoColumns, op: np.ndarray, key: np.ndarray, frame: np.ndarray,
                    fields: np.ndarray, maxclients: int, sound_text) -> None:
    """Event blocks of the decoded messages: ``op`` (``FAST_OPS``), stream position
    ``key``, ``frame``, and ``fields`` (n, 6) as ``dm2_fast.side_fields`` lays them
    out. ``sound_text(rows)`` gives the sound names of the sound rows ``rows``."""

    def col(rows, j, type_, scale=None):
        v = fields[rows, j]
        m = v == NONE
        v = v * scale if scale else v
        return pa.array(np.where(m, 0, v), type_, mask=m)

    for code in (int(Svc.MUZZLEFLASH), int(Svc.MUZZLEFLASH2)):
        rows = np.flatnonzero(op == code)
        n = len(rows)
        if not n:
            continue
        entity = fields[rows, 0]
        is_player = (code == Svc.MUZZLEFLASH) & (entity <= maxclients)
        cols.add_event_block(key[rows], {
            "frame": frame[rows], "kind": repeat_string("muzzleflash", n),
            "client": pa.array(np.where(is_player, entity - 1, 0), pa.int16(), mask=~is_player),
            "text": repeat_string("player" if code == Svc.MUZZLEFLASH else "monster", n),
            "level": fields[rows, 1].astype(np.int16), "entity": entity.astype(np.int32)})
    rows = np.flatnonzero(op == Svc.TEMP_ENTITY)
    if len(rows):
        kinds = fields[rows, 0]
        cols.add_event_block(key[rows], {
            "frame": frame[rows], "kind": repeat_string("temp_entity", len(kinds)),
            "text": _TE_NAME_ARRAY.take(pa.array(kinds)),
            "level": kinds.astype(np.int16), "entity": col(rows, 1, pa.int32()),
            "x": col(rows, 2, pa.float32(), COORD_SCALE), "y": col(rows, 3, pa.float32(), COORD_SCALE),
            "z": col(rows, 4, pa.float32(), COORD_SCALE)})
    rows = np.flatnonzero((op == Svc.SOUND) | (op == MVD_SOUND))
    if len(rows):
        entity = fields[rows, 2]
        from_player = (op[rows] == MVD_SOUND) & (entity >= 1) & (entity <= maxclients)
        cols.add_event_block(key[rows], {
            "frame": frame[rows], "kind": repeat_string("sound", len(rows)),
            "text": sound_text(rows), "client": pa.array(np.where(from_player, entity - 1, 0),
                                                         pa.int16(), mask=~from_player),
            "level": fields[rows, 0].astype(np.int16), "index": fields[rows, 1].astype(np.int32),
            "entity": col(rows, 2, pa.int32()), "x": col(rows, 3, pa.float32(), COORD_SCALE),
            "y": col(rows, 4, pa.float32(), COORD_SCALE), "z": col(rows, 5, pa.float32(), COORD_SCALE)})


def sound_names(key: np.ndarray, index: np.ndarray, cs_key: np.ndarray, cs_index: np.ndarray,
                cs_value: list[str | None]) -> pa.Array:
    """Names of sounds ``index`` (u8 on the wire) heard at stream positions ``key``,
    from the configstrings set at ``cs_key`` (null past MAX_SOUNDS or before it is set)."""
    ok = index < MAX_SOUNDS
    names = values_as_of(key, np.where(ok, index, 0) + CS_SOUNDS, cs_key, cs_index, cs_value)
    return names if ok.all() else pa.array(np.asarray(names.to_pylist(), object), pa.string(),
                                           mask=~ok)


def nul_strings(buf: bytes, starts: np.ndarray, ends: np.ndarray) -> list[str]:
    """``buf[s:e - 1].decode("latin-1")`` for each NUL-terminated string ``buf[s:e]`` (the
    NUL at ``e - 1``), gathered and decoded at once rather than one slice each."""
    if not len(starts):
        return []
    lens = ends - starts
    pos = np.repeat(starts - np.cumsum(lens) + lens, lens) + np.arange(int(lens.sum()))
    return np.frombuffer(buf, np.uint8)[pos].tobytes().decode("latin-1").split("\0")[:-1]
