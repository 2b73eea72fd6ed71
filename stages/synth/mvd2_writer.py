"""Q2PRO multi-view demo (.mvd2, MVD protocol 37, version 2010) writer.

An MVD is the server's view: every player's playerstate and every entity,
once per server frame, with no frame numbers and no delta frames. Each player
and entity deltas against *its own last sent state* (kept while it is out of
the game), which is what :func:`_last_sent` computes for whole columns. As in
q2pro's ``src/server/mvd.c``, an in-game ``PM_NORMAL`` player's entity is
written without origin and angles (``MSG_ES_FIRSTPERSON``): a reader takes
them from the playerstate.

Layout: ``MVD2``, then blocks of u16 length + data, a zero length ending the
file. Block 0: ``mvd_serverdata`` (configstrings, then the baseline frame
body: frame 0 against the zero state) and frame 0's messages; block k:
frame k's reliable messages, ``mvd_frame``, its unreliable messages.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stages.demo.protocol_mvd import (MVD_CLIENTNUM_NONE, MVD_SVCMD_BITS, PPS,
                                       PROTOCOL_VERSION_MVD_DEFAULT, Mvd)
from stages.demo.protocol import MAX_CONFIGSTRINGS, MVD_MAGIC, PM_NORMAL, PROTOCOL_VERSION_MVD, U

from .demo_model import PLAYER_FIELDS, EntityTrack, Message, MuzzleFlash, PlayerTrack, Print, Sound
from .delta_encode import ENTITY_NAMES, Rows, encode_entity_rows, entity_bits
from .dm2_writer import ByteWriter, write_message


@dataclass
class MvdModel:
    """A server recording: ``players[c]`` is client c's full state per frame, ``ingame[f, c]``
    whether it is in the game; ``dummy`` is the recorder's own spectator slot (-1: none)."""

    players: list[PlayerTrack]
    ingame: np.ndarray
    entities: EntityTrack
    configstrings: dict[int, str]
    gamedir: str = ""
    servercount: int = 1
    dummy: int = -1
    reliable: dict[int, list[Message]] = field(default_factory=dict)
    unreliable: dict[int, list[Message]] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return self.ingame.shape[0]


def _last_sent(sent: np.ndarray) -> np.ndarray:
    """Per frame (axis 0) the index of the latest earlier frame with ``sent``, -1 if none."""
    t = np.arange(sent.shape[0]).reshape((-1,) + (1,) * (sent.ndim - 1))
    last = np.maximum.accumulate(np.where(sent, t, -1), axis=0)
    return np.concatenate([np.full((1,) + sent.shape[1:], -1), last[:-1]], axis=0)


def _take(values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``values[idx]`` along axis 0 (per column for 2-D ``idx``), zeros where ``idx`` is -1."""
    safe = np.maximum(idx, 0)
    got = values[safe, np.arange(idx.shape[1])[None, :]] if idx.ndim == 2 else values[safe]
    mask = (idx < 0).reshape(idx.shape + (1,) * (got.ndim - idx.ndim))
    return np.where(mask, 0, got)


def encode_packet_players(model: MvdModel) -> tuple[np.ndarray, np.ndarray]:
    """Every frame's player list (u8 client, u16 PPS bits, fields ...), ended by 255."""
    n, n_clients = model.ingame.shape
    stack = {name: np.stack([getattr(p, name) for p in model.players], axis=1) for name in PLAYER_FIELDS}
    ref_idx = _last_sent(model.ingame)  # the reader keeps a player's state while it is away
    ref = {name: _take(v, ref_idx) for name, v in stack.items()}
    dif = lambda name, sl=slice(None): (stack[name][..., sl] != ref[name][..., sl]).reshape(  # noqa: E731
        n, n_clients, -1).any(axis=2)
    bits = np.zeros((n, n_clients), np.int64)
    for cond, bit in ((dif("pm_type"), PPS.M_TYPE), (dif("origin", slice(0, 2)), PPS.M_ORIGIN),
                      (dif("origin", slice(2, 3)), PPS.M_ORIGIN2), (dif("viewoffset"), PPS.VIEWOFFSET),
                      (dif("viewangles", slice(0, 2)), PPS.VIEWANGLES),
                      (dif("viewangles", slice(2, 3)), PPS.VIEWANGLE2),
                      (dif("kick_angles"), PPS.KICKANGLES), (dif("gunindex"), PPS.WEAPONINDEX),
                      (dif("gunframe"), PPS.WEAPONFRAME), (dif("gunoffset"), PPS.GUNOFFSET),
                      (dif("gunangles"), PPS.GUNANGLES), (dif("blend"), PPS.BLEND),
                      (dif("fov"), PPS.FOV), (dif("rdflags"), PPS.RDFLAGS), (dif("stats"), PPS.STATS)):
        bits |= np.where(cond, int(bit), 0)
    was_in = np.vstack([np.zeros((1, n_clients), bool), model.ingame[:-1]])
    now = model.ingame
    write = (now & ((bits != 0) | ~was_in)) | (~now & was_in)
    bits = np.where(now, bits, int(PPS.REMOVE))
    f, c = np.nonzero(write)
    b = bits[f, c]
    cur = {name: v[f, c] for name, v in stack.items()}
    old_stats = ref["stats"][f, c]
    statbits = ((cur["stats"] != old_stats).astype(np.uint64)
                << np.arange(32, dtype=np.uint64)).sum(axis=1)
    has = lambda bit: (b & bit) != 0  # noqa: E731
    r = Rows(len(f))
    r.add(c, "u1", True)
    r.add(b, "<u2", True)
    r.add(cur["pm_type"], "u1", has(PPS.M_TYPE))
    r.add(cur["origin"][:, :2], "<i2", has(PPS.M_ORIGIN))
    r.add(cur["origin"][:, 2], "<i2", has(PPS.M_ORIGIN2))
    r.add(cur["viewoffset"], "i1", has(PPS.VIEWOFFSET))
    r.add(cur["viewangles"][:, :2], "<i2", has(PPS.VIEWANGLES))
    r.add(cur["viewangles"][:, 2], "<i2", has(PPS.VIEWANGLE2))
    r.add(cur["kick_angles"], "i1", has(PPS.KICKANGLES))
    r.add(cur["gunindex"], "u1", has(PPS.WEAPONINDEX))
    r.add(cur["gunframe"], "u1", has(PPS.WEAPONFRAME))
    r.add(cur["gunoffset"], "i1", has(PPS.GUNOFFSET))
    r.add(cur["gunangles"], "i1", has(PPS.GUNANGLES))
    r.add(cur["blend"], "u1", has(PPS.BLEND))
    r.add(cur["fov"], "u1", has(PPS.FOV))
    r.add(cur["rdflags"], "u1", has(PPS.RDFLAGS))
    r.add(statbits, "<u4", has(PPS.STATS))
    for k in range(32):
        r.add(cur["stats"][:, k], "<i2", has(PPS.STATS) & (((statbits >> np.uint64(k)) & 1) != 0))
    data, lengths = r.flatten()
    per_frame = np.bincount(f, weights=lengths, minlength=n).astype(np.int64)
    return data, per_frame


def _wire_entities(model: MvdModel) -> dict[str, np.ndarray]:
    """Entity state as the reader holds it: first-person players keep their last sent pose."""
    ents = model.entities
    wire = {name: getattr(ents, name).copy() for name in ENTITY_NAMES}
    n_clients = len(model.players)
    is_player = (ents.numbers >= 1) & (ents.numbers <= n_clients)
    pm = np.zeros(ents.present.shape, np.int64)
    inn = np.zeros(ents.present.shape, bool)
    cols = np.flatnonzero(is_player)
    pm[:, cols] = np.stack([model.players[n - 1].pm_type for n in ents.numbers[cols]], axis=1)
    inn[:, cols] = model.ingame[:, ents.numbers[cols] - 1]
    firstperson = is_player[None, :] & inn & (pm == PM_NORMAL)
    posed = ents.present & ~firstperson
    last = np.maximum.accumulate(np.where(posed, np.arange(len(pm))[:, None], -1), axis=0)
    for name in ("origin", "angles"):
        held = _take(getattr(ents, name), last)
        wire[name] = np.where(firstperson[..., None], held, wire[name])
    return wire


def encode_mvd_entities(model: MvdModel) -> tuple[np.ndarray, np.ndarray]:
    """Every frame's entity list (deltas from each entity's last sent state), ended by 0."""
    ents = model.entities
    wire = _wire_entities(model)
    ref_idx = _last_sent(ents.present)
    was_in = np.vstack([np.zeros((1, ents.present.shape[1]), bool), ents.present[:-1]])
    f, e = np.nonzero(ents.present | was_in)
    cur = {name: v[f, e] for name, v in wire.items()}
    ref = {name: _take(v, ref_idx)[f, e] for name, v in wire.items()}
    now = ents.present[f, e]
    bits = entity_bits(cur, ref)
    bits = np.where(now, bits, np.int64(U.REMOVE))
    keep = ~now | (bits != 0) | ~was_in[f, e]
    sel = np.flatnonzero(keep)
    data, lengths = encode_entity_rows({k: v[sel] for k, v in cur.items()}, bits[sel],
                                       ents.numbers[e[sel]].astype(np.int64))
    per_frame = np.bincount(f[sel], weights=lengths, minlength=model.n_frames).astype(np.int64)
    return data, per_frame


def _mvd_message(w: ByteWriter, msg: Message) -> None:
    """Broadcast prints and entity sounds have MVD ops; muzzle flashes ride a PVS multicast."""
    if isinstance(msg, Print):
        w.u8(Mvd.PRINT)
        w.u8(msg.level)
        w.string(msg.text)
    elif isinstance(msg, Sound):
        if not msg.entity:
            raise ValueError("an MVD sound needs an entity")
        w.u8(Mvd.SOUND)
        w.u8(msg.flags & ~0x0C)  # SND_POS / SND_ENT are implied by the MVD op
        w.u8(msg.soundnum)
        for v in (msg.volume, msg.attenuation, msg.offset):
            if v is not None:
                w.u8(v)
        w.u16((msg.entity << 3) | (msg.channel & 7))
    elif isinstance(msg, MuzzleFlash):
        inner = ByteWriter()
        write_message(inner, msg)
        w.u8(Mvd.MULTICAST_PVS | ((len(inner) >> 8) << MVD_SVCMD_BITS))
        w.u8(len(inner) & 0xFF)
        w.u16(0)  # leafnum: we have no BSP; every viewer gets it
        w.raw(bytes(inner.buf))
    else:
        raise TypeError(f"no MVD form for {msg!r}")


def _messages(msgs: list[Message]) -> bytes:
    w = ByteWriter()
    for m in msgs:
        _mvd_message(w, m)
    return bytes(w.buf)


def encode_mvd2(model: MvdModel) -> bytes:
    """The whole .mvd2 file of ``model`` as bytes."""
    pp, pp_len = encode_packet_players(model)
    pe, pe_len = encode_mvd_entities(model)
    pp_end, pe_end = np.cumsum(pp_len), np.cumsum(pe_len)
    pp_b, pe_b = pp.tobytes(), pe.tobytes()

    def body(i: int) -> bytes:
        return b"".join([b"\0", pp_b[pp_end[i] - pp_len[i]:pp_end[i]], bytes([MVD_CLIENTNUM_NONE]),
                         pe_b[pe_end[i] - pe_len[i]:pe_end[i]], b"\0\0"])

    head = ByteWriter()
    head.u8(Mvd.SERVERDATA)
    head.i32(PROTOCOL_VERSION_MVD)
    head.u16(PROTOCOL_VERSION_MVD_DEFAULT)
    head.i32(model.servercount)
    head.string(model.gamedir)
    head.i16(model.dummy)
    for index, value in sorted(model.configstrings.items()):
        head.u16(index)
        head.string(value)
    head.u16(MAX_CONFIGSTRINGS)
    blocks = [bytes(head.buf) + body(0) + _messages(model.reliable.get(0, []))
              + _messages(model.unreliable.get(0, []))]
    for i in range(1, model.n_frames):
        blocks.append(_messages(model.reliable.get(i, [])) + bytes([Mvd.FRAME]) + body(i)
                      + _messages(model.unreliable.get(i, [])))
    if any(len(b) > 0x8000 for b in blocks):
        raise ValueError("an MVD block exceeds 32 KiB")
    return MVD_MAGIC + b"".join(struct.pack("<H", len(b)) + b for b in blocks) + b"\0\0"


def write_mvd2(model: MvdModel, out: str | Path) -> Path:
    """Write ``model`` as a .mvd2 file at ``out``; returns the path."""
    out = Path(out)
    out.write_bytes(encode_mvd2(model))
    return out
