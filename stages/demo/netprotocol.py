"""Protocol-34 constants of a live connection: the client's side of the wire.

A sibling of ``protocol.py`` (server -> client messages, what a demo holds);
kept apart so that editing it never invalidates the compiled demo decoders,
whose cache is keyed on ``protocol.py``. Values follow id Software's
``qcommon/qcommon.h``, ``qcommon/net_chan.c`` and ``client/cl_input.c`` and
yquake2's ``src/common/netchan.c``; each was checked against a real ``q2ded``
(``tests/stages/client/``).

Netchan packet (UDP, little-endian)::

    u32 sequence      bit 31: this packet carries the reliable message
    u32 acknowledge   bit 31: the reliable toggle last received
    u16 qport         client -> server only
    reliable bytes, then unreliable bytes

Out-of-band packets start with the sequence -1 (``OOB_HEADER``) and carry text.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

# --------------------------------------------------------------------------
# Connection
# --------------------------------------------------------------------------

PORT_SERVER = 27910  # default server port
OOB_HEADER = b"\xff\xff\xff\xff"
MAX_PACKETLEN = 1400  # id's MAX_MSGLEN: a longer datagram is not protocol 34
NETCHAN_HEADER_SERVER = 8  # sequence + ack (server packets carry no qport)
RELIABLE_BIT = 1 << 31
SEQUENCE_MASK = RELIABLE_BIT - 1
MAX_RELIABLE = 1024  # bytes a client queues before the netchan overflows (MAX_MSGLEN in id's)

# --------------------------------------------------------------------------
# Client -> server messages
# --------------------------------------------------------------------------


class Clc(IntEnum):
    """Client-to-server message opcodes (protocol 34)."""

    BAD = 0
    NOP = 1
    MOVE = 2  # u8 checksum, i32 lastframe (-1: no delta), 3 delta usercmds
    USERINFO = 3  # string
    STRINGCMD = 4  # string (a console command executed by the server)


# --------------------------------------------------------------------------
# usercmd_t delta bits (CM_*), in wire order
# --------------------------------------------------------------------------


class CM(IntFlag):
    """Usercmd delta bits (u8); fields follow in this order, then u8 msec, u8 lightlevel."""

    ANGLE1 = 1 << 0  # i16 pitch (angle16 units, minus the playerstate's delta_angles)
    ANGLE2 = 1 << 1  # i16 yaw
    ANGLE3 = 1 << 2  # i16 roll
    FORWARD = 1 << 3  # i16 forward move (qu/s wished; pmove caps at pm_maxspeed 300)
    SIDE = 1 << 4  # i16 side move (positive = right)
    UP = 1 << 5  # i16 up move (positive = jump, negative = crouch)
    BUTTONS = 1 << 6  # u8
    IMPULSE = 1 << 7  # u8


class Button(IntFlag):
    """usercmd buttons."""

    ATTACK = 1
    USE = 2
    ANY = 128  # any key: what a dead player presses to respawn


MOVE_MAX = 400  # a client's run speed (cl_forwardspeed 200 x 2); pmove clips to 300
MAX_CMD_MSEC = 250  # a usercmd's msec is one byte; id's client caps it at 250
CMDS_PER_MOVE = 3  # clc_move repeats the last three usercmds against loss
SEQUENCE_CRC_TABLE_LEN = 1024  # chktbl of qcommon/crc.c (960 given, the rest zero)
SEQUENCE_CRC_SPAN = 60  # the checksum covers at most the first 60 bytes of the moves

# --------------------------------------------------------------------------
# Server commands stuffed to the client during the handshake
# --------------------------------------------------------------------------

STUFF_FORWARD = "cmd"  # "cmd <rest>": send <rest> back as a stringcmd
STUFF_PRECACHE = "precache"  # "precache <n>": the client answers "begin <n>"
STUFF_RECONNECT = ("reconnect", "changing")  # the server changes map: a new connection
