"""``usercmd_t`` and the ``clc_move`` message: what a client tells the server each tick.

A usercmd is delta-coded against the one before it (``CM`` bits say which
fields follow), and ``clc_move`` carries the last three, so a dropped packet
costs nothing: the server replays the older two when it sees a gap. Layout
(``stages.demo.netprotocol``)::

    u8 clc_move, u8 checksum, i32 lastframe, usercmd(null -> c-2), (c-2 -> c-1), (c-1 -> c)
    usercmd: u8 bits, [i16 pitch] [i16 yaw] [i16 roll] [i16 forward] [i16 side] [i16 up]
             [u8 buttons] [u8 impulse], u8 msec, u8 lightlevel

The checksum (``crc.sequence_crc_byte``) covers the bytes after it and is
keyed by the netchan sequence of the packet that carries the move.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from ..demo.bytereader import ByteReader
from ..demo.netprotocol import CM, CMDS_PER_MOVE, MAX_CMD_MSEC, MOVE_MAX, Clc
from ..synth.dm2_writer import ByteWriter
from .crc import sequence_crc_byte

ANGLE16_PER_DEGREE = 65536.0 / 360.0


def angle16(degrees: float) -> int:
    """``ANGLE2SHORT``: degrees -> the signed 16-bit wire angle."""
    return ((int(degrees * ANGLE16_PER_DEGREE) & 0xFFFF) ^ 0x8000) - 0x8000


def wrap16(v: int) -> int:
    """An integer as the signed 16-bit value a short on the wire holds."""
    return ((int(v) & 0xFFFF) ^ 0x8000) - 0x8000


@dataclass(frozen=True)
class UserCmd:
    """One usercmd; angles in wire units (already minus the playerstate's delta_angles)."""

    msec: int = 0
    buttons: int = 0
    pitch: int = 0
    yaw: int = 0
    roll: int = 0
    forward: int = 0
    side: int = 0
    up: int = 0
    impulse: int = 0
    lightlevel: int = 0

    @classmethod
    def make(cls, msec: int, pitch_deg: float, yaw_deg: float, delta_angles: Sequence[int],
             forward: float = 0.0, side: float = 0.0, up: float = 0.0, buttons: int = 0
             ) -> UserCmd:
        """A usercmd that looks at (pitch, yaw) in world degrees and wishes these moves.

        ``delta_angles`` are the playerstate's (pitch, yaw, roll) delta angles: the
        server adds them to the command's angles, so they are taken off here.
        """
        def move(v: float) -> int:
            return int(max(-MOVE_MAX, min(MOVE_MAX, round(v))))

        return cls(msec=int(max(1, min(MAX_CMD_MSEC, msec))), buttons=int(buttons) & 0xFF,
                   pitch=wrap16(angle16(pitch_deg) - delta_angles[0]),
                   yaw=wrap16(angle16(yaw_deg) - delta_angles[1]),
                   roll=wrap16(-delta_angles[2]),
                   forward=move(forward), side=move(side), up=move(up))


NULL_CMD = UserCmd()

# (field, bit, writer) in wire order
_FIELDS = (("pitch", CM.ANGLE1, "i16"), ("yaw", CM.ANGLE2, "i16"), ("roll", CM.ANGLE3, "i16"),
           ("forward", CM.FORWARD, "i16"), ("side", CM.SIDE, "i16"), ("up", CM.UP, "i16"),
           ("buttons", CM.BUTTONS, "u8"), ("impulse", CM.IMPULSE, "u8"))


def write_delta_usercmd(w: ByteWriter, old: UserCmd, new: UserCmd) -> None:
    """``MSG_WriteDeltaUsercmd``: the fields of ``new`` that differ from ``old``."""
    bits = 0
    for name, bit, _ in _FIELDS:
        if getattr(new, name) != getattr(old, name):
            bits |= bit
    w.u8(bits)
    for name, bit, kind in _FIELDS:
        if bits & bit:
            getattr(w, kind)(getattr(new, name))
    w.u8(new.msec)
    w.u8(new.lightlevel)


def read_delta_usercmd(r: ByteReader, old: UserCmd) -> UserCmd:
    """The inverse of :func:`write_delta_usercmd` (a relay or a test reads moves back)."""
    bits = r.u8()
    values = {}
    for name, bit, kind in _FIELDS:
        values[name] = getattr(r, kind)() if bits & bit else getattr(old, name)
    return UserCmd(msec=r.u8(), lightlevel=r.u8(), **values)


def encode_move(cmds: Sequence[UserCmd], lastframe: int, sequence: int) -> bytes:
    """The ``clc_move`` message sent in netchan packet ``sequence``.

    ``cmds`` are the last three usercmds, oldest first; ``lastframe`` is the
    last server frame received intact (the server deltas from it), -1 for none.
    """
    if len(cmds) != CMDS_PER_MOVE:
        raise ValueError(f"clc_move carries {CMDS_PER_MOVE} usercmds, not {len(cmds)}")
    body = ByteWriter()
    body.i32(lastframe)
    prev = NULL_CMD
    for cmd in cmds:
        write_delta_usercmd(body, prev, cmd)
        prev = cmd
    data = bytes(body.buf)
    return bytes([Clc.MOVE, sequence_crc_byte(data, sequence)]) + data


def decode_move(r: ByteReader, sequence: int) -> tuple[int, list[UserCmd], bool]:
    """Read a ``clc_move`` body (after its op): (lastframe, the three cmds, checksum ok)."""
    checksum = r.u8()
    start = r.offset
    lastframe = r.i32()
    cmds, prev = [], NULL_CMD
    for _ in range(CMDS_PER_MOVE):
        prev = read_delta_usercmd(r, prev)
        cmds.append(prev)
    ok = sequence_crc_byte(bytes(r.buf[start:r.offset]), sequence) == checksum
    return lastframe, cmds, ok
