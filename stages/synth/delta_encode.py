"""Column encoders of protocol-34 deltas: every frame's playerinfo or entity list at once.

Each encoder builds, for a batch of records (frames, or (frame, entity)
pairs), a byte matrix of every field a record could carry plus a mask of the
fields it does carry (from the U_* / PS_* bits, computed as id Software's
``MSG_WriteDeltaEntity`` and ``SV_WritePlayerstateToClient`` do); flattening
the masked matrix in row order gives all records back to back. No Python
runs per byte or per field; a record's bytes are sliced out by its length.
"""

from __future__ import annotations

import numpy as np

from stages.demo.protocol import PS, U, Svc

from .demo_model import EntityTrack, PlayerTrack

ENTITY_NAMES = ("modelindex", "modelindex2", "modelindex3", "modelindex4", "frame", "skin",
                "effects", "renderfx", "origin", "angles", "sound", "event", "solid")


def _bytes_of(values: np.ndarray, dtype: str, n_rows: int) -> np.ndarray:
    """(n_rows, k) little-endian bytes of ``values`` cast to ``dtype``."""
    if n_rows == 0:
        return np.zeros((0, np.dtype(dtype).itemsize), np.uint8)
    arr = np.ascontiguousarray(np.asarray(values).astype(dtype).reshape(n_rows, -1))
    return arr.view(np.uint8).reshape(n_rows, -1)


class Rows:
    """Accumulates (bytes, sent) column groups for a batch of variable-length records."""

    def __init__(self, n_rows: int) -> None:
        self.n = n_rows
        self.cols: list[np.ndarray] = []
        self.masks: list[np.ndarray] = []

    def add(self, values, dtype: str, sent) -> None:
        b = _bytes_of(values, dtype, self.n)
        self.cols.append(b)
        self.masks.append(np.broadcast_to(np.asarray(sent, bool).reshape(-1, 1), b.shape))

    def flatten(self) -> tuple[np.ndarray, np.ndarray]:
        """All sent bytes in row-major order, and each row's byte count."""
        if not self.cols:
            return np.zeros(0, np.uint8), np.zeros(self.n, np.int64)
        mat = np.concatenate(self.cols, axis=1)
        mask = np.concatenate(self.masks, axis=1)
        return mat[mask], mask.sum(axis=1)


def _differs(cur: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Per row: any element differs (trailing axes collapsed)."""
    d = cur != ref
    return d.reshape(d.shape[0], -1).any(axis=1) if d.ndim > 1 else d


def playerstate_bits(cur: PlayerTrack, ref: PlayerTrack) -> tuple[np.ndarray, np.ndarray]:
    """PS_* flag word and stat mask per frame, as ``SV_WritePlayerstateToClient`` sets them."""
    dif = {name: _differs(getattr(cur, name), getattr(ref, name)) for name in
           ("pm_type", "origin", "velocity", "pm_time", "pm_flags", "gravity", "delta_angles",
            "viewoffset", "viewangles", "kick_angles", "gunindex", "blend", "fov", "rdflags")}
    gun = _differs(cur.gunframe, ref.gunframe) | _differs(cur.gunoffset, ref.gunoffset) \
        | _differs(cur.gunangles, ref.gunangles)
    pairs = [("pm_type", PS.M_TYPE), ("origin", PS.M_ORIGIN), ("velocity", PS.M_VELOCITY),
             ("pm_time", PS.M_TIME), ("pm_flags", PS.M_FLAGS), ("gravity", PS.M_GRAVITY),
             ("delta_angles", PS.M_DELTA_ANGLES), ("viewoffset", PS.VIEWOFFSET),
             ("viewangles", PS.VIEWANGLES), ("kick_angles", PS.KICKANGLES),
             ("gunindex", PS.WEAPONINDEX), ("blend", PS.BLEND), ("fov", PS.FOV),
             ("rdflags", PS.RDFLAGS)]
    bits = np.zeros(len(cur), np.uint32)
    for name, bit in pairs:
        bits |= np.where(dif[name], np.uint32(bit), np.uint32(0))
    bits |= np.where(gun, np.uint32(PS.WEAPONFRAME), np.uint32(0))
    statdiff = cur.stats != ref.stats
    statbits = (statdiff.astype(np.uint64) << np.arange(32, dtype=np.uint64)).sum(axis=1)
    return bits, statbits.astype(np.uint32)


def encode_playerinfo(cur: PlayerTrack, ref: PlayerTrack) -> tuple[np.ndarray, np.ndarray]:
    """svc_playerinfo of every frame of ``cur`` delta'd from ``ref`` (same length).

    Returns the concatenated bytes and the per-frame message lengths.
    """
    n = len(cur)
    bits, statbits = playerstate_bits(cur, ref)
    r = Rows(n)
    r.add(np.full(n, Svc.PLAYERINFO), "u1", True)
    r.add(bits, "<u2", True)
    has = lambda bit: (bits & bit) != 0  # noqa: E731
    r.add(cur.pm_type, "u1", has(PS.M_TYPE))
    r.add(cur.origin, "<i2", has(PS.M_ORIGIN))
    r.add(cur.velocity, "<i2", has(PS.M_VELOCITY))
    r.add(cur.pm_time, "u1", has(PS.M_TIME))
    r.add(cur.pm_flags, "u1", has(PS.M_FLAGS))
    r.add(cur.gravity, "<i2", has(PS.M_GRAVITY))
    r.add(cur.delta_angles, "<i2", has(PS.M_DELTA_ANGLES))
    r.add(cur.viewoffset, "i1", has(PS.VIEWOFFSET))
    r.add(cur.viewangles, "<i2", has(PS.VIEWANGLES))
    r.add(cur.kick_angles, "i1", has(PS.KICKANGLES))
    r.add(cur.gunindex, "u1", has(PS.WEAPONINDEX))
    r.add(cur.gunframe, "u1", has(PS.WEAPONFRAME))
    r.add(cur.gunoffset, "i1", has(PS.WEAPONFRAME))
    r.add(cur.gunangles, "i1", has(PS.WEAPONFRAME))
    r.add(cur.blend, "u1", has(PS.BLEND))
    r.add(cur.fov, "u1", has(PS.FOV))
    r.add(cur.rdflags, "u1", has(PS.RDFLAGS))
    r.add(statbits, "<u4", True)
    for i in range(cur.stats.shape[1]):
        r.add(cur.stats[:, i], "<i2", (statbits >> np.uint32(i)) & 1)
    return r.flatten()


def _size_bits(value: np.ndarray, bit8: int, bit16: int) -> np.ndarray:
    """Width flags of skin/effects/renderfx: byte, short (0 .. 2**15-1: readers differ on its
    sign beyond) or both = long."""
    small = value >= 0  # negative values (packed laser colours read as i32) need the long form
    return np.where(small & (value < 0x100), bit8,
                    np.where(small & (value < 0x8000), bit16, bit8 | bit16))


def entity_bits(cur: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> np.ndarray:
    """U_* bits of rows ``cur`` against ``ref`` (``MSG_WriteDeltaEntity``), without morebits."""
    bits = np.zeros(len(cur["frame"]), np.int64)
    on = lambda cond, bit: np.where(cond, np.int64(bit), np.int64(0))  # noqa: E731
    for axis, bit in enumerate((U.ORIGIN1, U.ORIGIN2, U.ORIGIN3)):
        bits |= on(cur["origin"][:, axis] != ref["origin"][:, axis], bit)
    for axis, bit in enumerate((U.ANGLE1, U.ANGLE2, U.ANGLE3)):
        bits |= on(cur["angles"][:, axis] != ref["angles"][:, axis], bit)
    for name, b8, b16 in (("skin", U.SKIN8, U.SKIN16), ("effects", U.EFFECTS8, U.EFFECTS16),
                          ("renderfx", U.RENDERFX8, U.RENDERFX16)):
        bits |= np.where(cur[name] != ref[name], _size_bits(cur[name], b8, b16), 0)
    bits |= np.where(cur["frame"] != ref["frame"],
                     np.where((cur["frame"] >= 0) & (cur["frame"] < 256), U.FRAME8, U.FRAME16), 0)
    bits |= on(cur["event"] != 0, U.EVENT)
    for name, bit in (("modelindex", U.MODEL), ("modelindex2", U.MODEL2),
                      ("modelindex3", U.MODEL3), ("modelindex4", U.MODEL4),
                      ("sound", U.SOUND), ("solid", U.SOLID)):
        bits |= on(cur[name] != ref[name], bit)
    return bits


def encode_entity_rows(cur: dict[str, np.ndarray], bits: np.ndarray,
                       numbers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Delta entries (header, number, fields in read order) for rows of entity state."""
    n = len(bits)
    bits = bits | np.where(numbers >= 256, np.int64(U.NUMBER16), np.int64(0))
    bits = bits | np.where(bits & 0xFF000000, U.MOREBITS3 | U.MOREBITS2 | U.MOREBITS1,
                           np.where(bits & 0x00FF0000, U.MOREBITS2 | U.MOREBITS1,
                                    np.where(bits & 0x0000FF00, U.MOREBITS1, 0)))
    has = lambda bit: (bits & bit) != 0  # noqa: E731
    r = Rows(n)
    for k in range(4):
        r.add((bits >> (8 * k)) & 0xFF, "u1", True if k == 0 else ((bits >> (8 * k)) & 0xFF) != 0)
    r.add(numbers & 0xFF, "u1", True)
    r.add(numbers >> 8, "u1", has(U.NUMBER16))
    for name, bit in (("modelindex", U.MODEL), ("modelindex2", U.MODEL2),
                      ("modelindex3", U.MODEL3), ("modelindex4", U.MODEL4)):
        r.add(cur[name], "u1", has(bit))
    r.add(cur["frame"], "u1", has(U.FRAME8))
    r.add(cur["frame"], "<i2", has(U.FRAME16))
    for name, b8, b16 in (("skin", U.SKIN8, U.SKIN16), ("effects", U.EFFECTS8, U.EFFECTS16),
                          ("renderfx", U.RENDERFX8, U.RENDERFX16)):
        v = cur[name]
        r.add(v & 0xFF, "u1", has(b8) & ~has(b16))
        r.add(v, "<i2", has(b16) & ~has(b8))
        r.add(v, "<i4", has(b8) & has(b16))
    for axis, bit in enumerate((U.ORIGIN1, U.ORIGIN2, U.ORIGIN3)):
        r.add(cur["origin"][:, axis], "<i2", has(bit))
    for axis, bit in enumerate((U.ANGLE1, U.ANGLE2, U.ANGLE3)):
        r.add(cur["angles"][:, axis], "u1", has(bit))
    r.add(cur["sound"], "u1", has(U.SOUND))
    r.add(cur["event"], "u1", has(U.EVENT))
    r.add(cur["solid"], "<i2", has(U.SOLID))
    return r.flatten()


def _entity_rows(track: EntityTrack, frame_idx: np.ndarray, ent_idx: np.ndarray) -> dict:
    return {name: getattr(track, name)[frame_idx, ent_idx] for name in ENTITY_NAMES}




def encode_packetentities(ents: EntityTrack, baselines: EntityTrack,
                          base_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """svc_packetentities of every frame; returns bytes and per-frame lengths.

    An entity is written when it is new relative to the delta frame (from its
    baseline, always, as the server forces it), when it changed, or when it
    carries an event; one present in the delta frame but not now gets
    ``U_REMOVE``. Entries are in ascending number order, then number 0 ends.
    """
    n_frames, n_ents = ents.present.shape
    has_base = base_idx >= 0
    bi = np.where(has_base, base_idx, 0)
    base_present = ents.present[bi] & has_base[:, None]
    cur_f, cur_e = np.nonzero(ents.present | base_present)
    cur = _entity_rows(ents, cur_f, cur_e)
    in_base = base_present[cur_f, cur_e]
    baseline = {name: np.where(
        baselines.present[0].reshape((-1,) + (1,) * (getattr(baselines, name).ndim - 2)),
        getattr(baselines, name)[0], 0) for name in ENTITY_NAMES}
    ref_base = _entity_rows(ents, bi[cur_f], cur_e)
    ref = {name: np.where(in_base.reshape((-1,) + (1,) * (cur[name].ndim - 1)), ref_base[name],
                          baseline[name][cur_e]) for name in ENTITY_NAMES}
    bits = entity_bits(cur, ref)
    now = ents.present[cur_f, cur_e]
    bits = np.where(now, bits, np.int64(U.REMOVE))
    keep = ~now | (bits != 0) | ~in_base
    sel = np.flatnonzero(keep)
    data, lengths = encode_entity_rows({k: v[sel] for k, v in cur.items()}, bits[sel],
                                       ents.numbers[cur_e[sel]].astype(np.int64))
    per_frame = np.bincount(cur_f[sel], weights=lengths, minlength=n_frames).astype(np.int64)
    return data, per_frame


def encode_baselines(baselines: EntityTrack) -> list[bytes]:
    """svc_spawnbaseline messages: each baseline as a forced delta from the zero state."""
    idx = np.flatnonzero(baselines.present[0])
    rows = _entity_rows(baselines, np.zeros(len(idx), np.int64), idx)
    zero = {k: np.zeros_like(v) for k, v in rows.items()}
    data, lengths = encode_entity_rows(rows, entity_bits(rows, zero),
                                       baselines.numbers[idx].astype(np.int64))
    ends = np.cumsum(lengths)
    return [bytes([Svc.SPAWNBASELINE]) + data[e - n:e].tobytes() for e, n in zip(ends, lengths)]
