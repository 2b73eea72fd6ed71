"""Constants of the Quake II map formats (``qcommon/qfiles.h``), in one place.

A ``.pak`` is a 12-byte header (``PACK``, directory offset, directory length)
and a directory of 64-byte entries (56-byte NUL-padded name, offset, length).
A ``.bsp`` (IBSP version 38) is an 8-byte header and 19 lumps (offset,
length), each an array of fixed-size little-endian records, except the
entity lump, which is text.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

import numpy as np

# -- PACK
PAK_MAGIC = b"PACK"
PAK_HEADER = 12                     # magic, dirofs i32, dirlen i32
PAK_ENTRY = 64                      # name[56], filepos i32, filelen i32
PAK_NAME = 56

# -- IBSP
BSP_MAGIC = b"IBSP"
BSP_VERSION = 38
N_LUMPS = 19
BSP_HEADER = 8 + 8 * N_LUMPS        # magic, version, 19 x (fileofs, filelen)


class Lump(IntEnum):
    """Lump indices of the IBSP v38 header."""

    ENTITIES = 0
    PLANES = 1
    VERTEXES = 2
    VISIBILITY = 3
    NODES = 4
    TEXINFO = 5
    FACES = 6
    LIGHTING = 7
    LEAFS = 8
    LEAFFACES = 9
    LEAFBRUSHES = 10
    EDGES = 11
    SURFEDGES = 12
    MODELS = 13
    BRUSHES = 14
    BRUSHSIDES = 15
    POP = 16
    AREAS = 17
    AREAPORTALS = 18


# Records of the lumps we read, as numpy dtypes (little-endian, packed).
PLANE = np.dtype([("normal", "<f4", 3), ("dist", "<f4"), ("type", "<i4")])           # 20 bytes
VERTEX = np.dtype([("point", "<f4", 3)])                                               # 12
TEXINFO = np.dtype([("vecs", "<f4", (2, 4)), ("flags", "<u4"), ("value", "<i4"),
                    ("texture", "S32"), ("nexttexinfo", "<i4")])                       # 76
FACE = np.dtype([("planenum", "<u2"), ("side", "<i2"), ("firstedge", "<i4"),
                 ("numedges", "<i2"), ("texinfo", "<i2"), ("styles", "u1", 4),
                 ("lightofs", "<i4")])                                                 # 20
EDGE = np.dtype([("v", "<u2", 2)])                                                     # 4
SURFEDGE = np.dtype("<i4")                                                             # 4
MODEL = np.dtype([("mins", "<f4", 3), ("maxs", "<f4", 3), ("origin", "<f4", 3),
                  ("headnode", "<i4"), ("firstface", "<i4"), ("numfaces", "<i4")])     # 48
# The collision lumps (read by ``collision``): the BSP tree, its leafs and their brushes.
NODE = np.dtype([("planenum", "<i4"), ("children", "<i4", 2), ("mins", "<i2", 3),
                 ("maxs", "<i2", 3), ("firstface", "<u2"), ("numfaces", "<u2")])       # 28
LEAF = np.dtype([("contents", "<i4"), ("cluster", "<i2"), ("area", "<i2"), ("mins", "<i2", 3),
                 ("maxs", "<i2", 3), ("firstleafface", "<u2"), ("numleaffaces", "<u2"),
                 ("firstleafbrush", "<u2"), ("numleafbrushes", "<u2")])                 # 28
LEAFBRUSH = np.dtype("<u2")                                                            # 2
BRUSH = np.dtype([("firstside", "<i4"), ("numsides", "<i4"), ("contents", "<i4")])    # 12
BRUSHSIDE = np.dtype([("planenum", "<u2"), ("texinfo", "<i2")])                       # 4

RECORDS: dict[Lump, np.dtype] = {
    Lump.PLANES: PLANE, Lump.VERTEXES: VERTEX, Lump.TEXINFO: TEXINFO, Lump.FACES: FACE,
    Lump.EDGES: EDGE, Lump.SURFEDGES: SURFEDGE, Lump.MODELS: MODEL, Lump.NODES: NODE,
    Lump.LEAFS: LEAF, Lump.LEAFBRUSHES: LEAFBRUSH, Lump.BRUSHES: BRUSH, Lump.BRUSHSIDES: BRUSHSIDE,
}


class Surf(IntFlag):
    """``texinfo.flags`` bits (SURF_*)."""

    LIGHT = 0x1
    SLICK = 0x2
    SKY = 0x4       # not drawn: the sky box shows through
    WARP = 0x8
    TRANS33 = 0x10
    TRANS66 = 0x20
    FLOWING = 0x40
    NODRAW = 0x80   # not drawn (clip, hint, trigger faces)


class Contents(IntFlag):
    """Brush and leaf ``contents`` bits (CONTENTS_*, ``q_shared.h``)."""

    SOLID = 0x1
    WINDOW = 0x2
    LAVA = 0x8
    SLIME = 0x10
    WATER = 0x20
    PLAYERCLIP = 0x10000
    MONSTER = 0x2000000
    LADDER = 0x20000000


MASK_PLAYERSOLID = Contents.SOLID | Contents.PLAYERCLIP | Contents.WINDOW | Contents.MONSTER
MASK_SOLID = Contents.SOLID | Contents.WINDOW  # what an item falls onto (droptofloor)
MASK_WATER = Contents.WATER | Contents.LAVA | Contents.SLIME

HIDDEN = Surf.SKY | Surf.NODRAW  # faces a player never sees as a wall

# Entity classes of the tables (by prefix) and of brush models left out of the mesh.
SPAWN_PREFIX = ("info_player_",)
ITEM_PREFIXES = ("weapon_", "ammo_", "item_", "key_")  # key_: keys are items too
SPAWNFLAG_NOT_DEATHMATCH = 0x800  # an entity a deathmatch server never spawns (baseq2 g_spawn.c)
TRIGGER_PREFIX = ("trigger_",)  # invisible brush entities: the game never draws them
