"""Protocol-34 .dm2 writer: a :class:`~stages.synth.demo_model.DemoModel` to bytes.

The writer plays the server's part: it derives every playerstate and entity
delta from full states against the frame each frame names as ``deltaframe``
(or from zeros and the spawn baselines when there is none), with the rules of
id Software's ``MSG_WriteDeltaEntity`` and ``SV_WritePlayerstateToClient``.

Two layers, as in q2pro's ``msg.c``:

* :class:`ByteWriter`, one method per wire primitive, mirroring
  :class:`~stages.demo.bytereader.ByteReader`; used for the header and the
  few messages (prints, sounds) that are not per frame;
* column encoders (:mod:`stages.synth.delta_encode`) that build every frame's
  playerinfo and entity list at once as a byte matrix plus an "is sent"
  mask, so a whole demo is encoded with numpy, not per byte.

File framing: int32 block length, the block, ... and int32 -1 at the end.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from stages.demo.protocol import DM2_END_OF_DEMO, MAX_CONFIGSTRINGS, PROTOCOL_VERSION_DEFAULT, Svc

from .delta_encode import Rows, encode_baselines, encode_packetentities, encode_playerinfo
from .demo_model import (
    CenterPrint,
    ConfigString,
    DemoModel,
    Message,
    MuzzleFlash,
    PlayerTrack,
    Print,
    Sound,
    StuffText,
)

MAX_BLOCK = 1390  # keep blocks under the id client's MAX_MSGLEN (1400) like real demos


class ByteWriter:
    """Little-endian appends to a bytearray; the inverse of ``ByteReader``.

    >>> w = ByteWriter(); w.i16(16); w.string("ab"); bytes(w.buf)
    b'\\x10\\x00ab\\x00'
    """

    __slots__ = ("buf",)

    def __init__(self) -> None:
        self.buf = bytearray()

    def __len__(self) -> int:
        return len(self.buf)

    def u8(self, v: int) -> None:
        self.buf += struct.pack("<B", v)

    def i8(self, v: int) -> None:
        self.buf += struct.pack("<b", v)

    def u16(self, v: int) -> None:
        self.buf += struct.pack("<H", v)

    def i16(self, v: int) -> None:
        self.buf += struct.pack("<h", v)

    def i32(self, v: int) -> None:
        self.buf += struct.pack("<i", v)

    def u32(self, v: int) -> None:
        self.buf += struct.pack("<I", v)

    def raw(self, data: bytes) -> None:
        self.buf += data

    def string(self, s: str) -> None:
        data = s.encode("latin-1")
        if b"\0" in data:
            raise ValueError("protocol strings cannot hold NUL")
        self.buf += data + b"\0"

    def coord(self, x: float) -> None:
        self.i16(int(round(x * 8.0)))

    def pos(self, xyz: Iterable[float]) -> None:
        for x in xyz:
            self.coord(x)

    def angle8(self, deg: float) -> None:
        self.u8(int(deg * 256.0 / 360.0) & 255)

    def angle16(self, deg: float) -> None:
        self.i16(((int(round(deg * 65536.0 / 360.0)) + 32768) & 0xFFFF) - 32768)


# --------------------------------------------------------------------------
# Single messages
# --------------------------------------------------------------------------


def write_serverdata(w: ByteWriter, model: DemoModel) -> None:
    w.u8(Svc.SERVERDATA)
    w.i32(PROTOCOL_VERSION_DEFAULT)
    w.i32(model.servercount)
    w.u8(1)  # attract loop: a client writes 1 into every demo it records
    w.string(model.gamedir)
    w.i16(model.playernum)
    w.string(model.levelname)


def write_message(w: ByteWriter, msg: Message) -> None:
    """One non-frame message (print, centerprint, stufftext, configstring, sound)."""
    if isinstance(msg, Print):
        w.u8(Svc.PRINT)
        w.u8(msg.level)
        w.string(msg.text)
    elif isinstance(msg, CenterPrint):
        w.u8(Svc.CENTERPRINT)
        w.string(msg.text)
    elif isinstance(msg, StuffText):
        w.u8(Svc.STUFFTEXT)
        w.string(msg.text)
    elif isinstance(msg, ConfigString):
        if not 0 <= msg.index < MAX_CONFIGSTRINGS:
            raise ValueError(f"configstring index {msg.index} out of range")
        w.u8(Svc.CONFIGSTRING)
        w.i16(msg.index)
        w.string(msg.value)
    elif isinstance(msg, Sound):
        w.u8(Svc.SOUND)
        w.u8(msg.flags)
        w.u8(msg.soundnum)
        if msg.volume is not None:
            w.u8(msg.volume)
        if msg.attenuation is not None:
            w.u8(msg.attenuation)
        if msg.offset is not None:
            w.u8(msg.offset)
        if msg.entity:
            w.i16((msg.entity << 3) | (msg.channel & 7))
        if msg.origin is not None:
            for c in msg.origin:
                w.i16(c)
    elif isinstance(msg, MuzzleFlash):
        w.u8(Svc.MUZZLEFLASH)
        w.i16(msg.entity)
        w.u8(msg.weapon)
    else:
        raise TypeError(f"not a message: {msg!r}")



def _frame_headers(model: DemoModel) -> tuple[np.ndarray, np.ndarray]:
    n = model.n_frames
    area = np.frombuffer(model.areabits, np.uint8)
    r = Rows(n)
    r.add(np.full(n, Svc.FRAME), "u1", True)
    r.add(model.serverframes, "<i4", True)
    r.add(model.deltaframes, "<i4", True)
    r.add(np.zeros(n), "u1", True)  # suppress count (protocol 34 has the byte)
    r.add(np.full(n, len(area)), "u1", True)
    if len(area):
        r.add(np.broadcast_to(area, (n, len(area))), "u1", True)
    return r.flatten()


def _blocks(messages: Iterable[bytes], limit: int = MAX_BLOCK) -> list[bytes]:
    """Pack whole messages into blocks of at most ``limit`` bytes (one if larger)."""
    blocks, cur = [], bytearray()
    for m in messages:
        if cur and len(cur) + len(m) > limit:
            blocks.append(bytes(cur))
            cur = bytearray()
        cur += m
    if cur:
        blocks.append(bytes(cur))
    return blocks


def _encode_messages(msgs: Iterable[Message]) -> bytes:
    w = ByteWriter()
    for m in msgs:
        write_message(w, m)
    return bytes(w.buf)


def encode_dm2(model: DemoModel) -> bytes:
    """The whole .dm2 file of ``model`` as bytes.

    Reliable messages of a dropped frame are carried by the next written frame
    (a netchan retransmits them); unreliable ones are lost with their packet.
    """
    head = ByteWriter()
    write_serverdata(head, model)
    msgs = [bytes(head.buf)]
    for index, value in sorted(model.configstrings.items()):
        w = ByteWriter()
        write_message(w, ConfigString(index, value))
        msgs.append(bytes(w.buf))
    msgs += encode_baselines(model.baselines)
    msgs.append(_encode_messages([StuffText("precache\n")]))
    blocks = _blocks(msgs)

    base_idx = model.delta_index()
    ref = PlayerTrack(**{name: np.where(
        (base_idx >= 0).reshape((-1,) + (1,) * (getattr(model.player, name).ndim - 1)),
        getattr(model.player, name)[np.maximum(base_idx, 0)], 0).astype(
            getattr(model.player, name).dtype) for name in model.player.__dataclass_fields__})
    fh, fh_len = _frame_headers(model)
    pi, pi_len = encode_playerinfo(model.player, ref)
    pe, pe_len = encode_packetentities(model.entities, model.baselines, base_idx)
    fh_end, pi_end, pe_end = np.cumsum(fh_len), np.cumsum(pi_len), np.cumsum(pe_len)
    fh_b, pi_b, pe_b = fh.tobytes(), pi.tobytes(), pe.tobytes()
    carried: list[Message] = []
    for i in range(model.n_frames):
        carried += model.reliable.get(i, [])
        if model.dropped[i]:
            continue
        parts = [_encode_messages(carried)] if carried else []
        carried = []
        parts += [fh_b[fh_end[i] - fh_len[i]:fh_end[i]], pi_b[pi_end[i] - pi_len[i]:pi_end[i]],
                  bytes([Svc.PACKETENTITIES]), pe_b[pe_end[i] - pe_len[i]:pe_end[i]], b"\0\0"]
        if i in model.unreliable:
            parts.append(_encode_messages(model.unreliable[i]))
        blocks.append(b"".join(parts))
    out = [struct.pack("<i", len(b)) + b for b in blocks]
    out.append(struct.pack("<i", DM2_END_OF_DEMO))
    return b"".join(out)


def write_dm2(model: DemoModel, out: str | Path) -> Path:
    """Write ``model`` as a protocol-34 .dm2 file at ``out``; returns the path."""
    out = Path(out)
    out.write_bytes(encode_dm2(model))
    return out
