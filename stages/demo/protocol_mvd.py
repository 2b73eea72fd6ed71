"""MVD (protocol 37) constants: Q2PRO multi-view demos (.mvd2).

From q2pro's ``inc/common/protocol.h``; the svc messages inside MVD payloads and
every limit are protocol 34's (``protocol.py``).
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

from .protocol import MAX_CLIENTS

PROTOCOL_VERSION_MVD_MINIMUM = 2009  # minor version, u16 after the protocol
PROTOCOL_VERSION_MVD_DEFAULT = 2010
PROTOCOL_VERSION_MVD_EXTENDED_LIMITS = 2011  # wider fields, but only with MVF.EXTLIMITS
PROTOCOL_VERSION_MVD_EXTENDED_LIMITS_2 = 2012  # stream flags become a u16 after the version
PROTOCOL_VERSION_MVD_CURRENT = 2013

MVD_SVCMD_BITS = 5  # MVD command byte: op in the low 5 bits, "extra bits" above
MVD_SVCMD_MASK = (1 << MVD_SVCMD_BITS) - 1
MVD_CLIENTNUM_NONE = MAX_CLIENTS - 1  # u8 that ends the packet-players list
MVD_MAX_MSGLEN = 0x8000  # a .mvd2 block is a u16 length; beyond 32 KiB is invalid


class Mvd(IntEnum):
    """MVD stream opcodes (low 5 bits of the command byte)."""

    BAD = 0
    NOP = 1
    DISCONNECT = 2  # reserved, never written
    RECONNECT = 3  # reserved, never written
    SERVERDATA = 4  # i32 protocol, u16 version, [u16 flags >= 2012], i32 servercount,
    #                 string gamedir, i16 dummy client (-1 none), (u16 index, string)* until
    #                 index MAX_CONFIGSTRINGS, then a baseline frame body (as FRAME)
    CONFIGSTRING = 5  # u16 index, string
    FRAME = 6  # u8 n, n portal bytes, players (u8 client, u16 PPS bits, fields) until
    #            MVD_CLIENTNUM_NONE, entities (U_* header + fields) until number 0
    FRAME_NODELTA = 7  # reserved, never written
    UNICAST = 8  # u8 length (| extra bits << 8), u8 client, length bytes of svc messages
    UNICAST_R = 9  # reliable unicast
    MULTICAST_ALL = 10  # u8 length (| extra bits << 8), length bytes of svc messages
    MULTICAST_PHS = 11  # u8 length (| extra << 8), u16 leafnum, length bytes
    MULTICAST_PVS = 12  # as MULTICAST_PHS
    MULTICAST_ALL_R = 13  # reliable variants of the three above
    MULTICAST_PHS_R = 14
    MULTICAST_PVS_R = 15
    SOUND = 16  # u8 flags, u8 index, [u8 vol] [u8 attn] [u8 ofs], u16 entity << 3 | channel
    PRINT = 17  # u8 level, string (broadcast)
    STUFFTEXT = 18  # reserved, never written


class MVF(IntFlag):
    """MVD stream flags (extra bits of serverdata; a u16 from version 2012)."""

    NOMSGS = 1  # prints to players were not recorded
    SINGLEPOV = 2
    EXTLIMITS = 4  # extended limits: a different wire layout, refused by our reader
    EXTLIMITS_2 = 8


class PPS(IntFlag):
    """MVD packet-playerstate bits (u16); fields follow in this order.

    No velocity, pm_flags, pm_time, gravity or delta_angles: an MVD does not
    carry them.
    """

    M_TYPE = 1 << 0  # u8 pm_type
    M_ORIGIN = 1 << 1  # 2 x i16 (x, y; 1/8)
    M_ORIGIN2 = 1 << 2  # i16 (z; 1/8)
    VIEWOFFSET = 1 << 3  # 3 x i8 (/4)
    VIEWANGLES = 1 << 4  # 2 x i16 angle16 (pitch, yaw)
    VIEWANGLE2 = 1 << 5  # i16 angle16 (roll)
    KICKANGLES = 1 << 6  # 3 x i8 (/4)
    BLEND = 1 << 7  # 4 x u8; read after gunangles
    FOV = 1 << 8  # u8; after blend
    WEAPONINDEX = 1 << 9  # u8
    WEAPONFRAME = 1 << 10  # u8
    GUNOFFSET = 1 << 11  # 3 x i8 (/4)
    GUNANGLES = 1 << 12  # 3 x i8 (/4)
    RDFLAGS = 1 << 13  # u8; after fov
    STATS = 1 << 14  # u32 mask, one i16 per set bit
    REMOVE = 1 << 15  # the player left the game
