"""Tables of the ``world`` stage: the demos' maps read from their BSP files.

Every table has the ``map`` name as the demos give it (ingest ``demos.map``).
``entity`` is the block's 0-based position in the map's entity lump
(0 = ``worldspawn``); it joins ``spawns``, ``items``, ``entities`` and
``pickups``. Positions are the lump's ``origin`` keys, as the mapper placed
them: the game drops items onto the floor at spawn, so an item sits up to a
few units lower in a demo.
"""

from __future__ import annotations

import pyarrow as pa

from . import f

MAPS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("status", pa.string(), doc="ok | partial (some of it unreadable) | error | missing (no file)",
      nullable=False),
    f("path", pa.string(), doc="the .bsp, or the .pak holding it"),
    f("member", pa.string(), doc="entry name inside the pak, e.g. maps/q2dm1.bsp"),
    f("size_bytes", pa.int64(), unit="byte"),
    f("sha256", pa.string(), doc="of the BSP's bytes (the pak entry's, inside a pak)"),
    f("title", pa.string(), doc="worldspawn's message key, the level's long name"),
    f("entities", pa.int32()),
    f("spawns", pa.int32()),
    f("items", pa.int32()),
    f("triangles", pa.int64()),
])

SPAWNS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("entity", pa.int32(), nullable=False),
    f("classname", pa.string(), doc="info_player_deathmatch | _start | _coop | _intermission",
      nullable=False),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("angle", pa.float32(), unit="deg", doc="yaw the player faces at spawn ('angle', or the yaw of 'angles')"),
])

ITEMS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("entity", pa.int32(), nullable=False),
    f("classname", pa.string(), doc="weapon_* | ammo_* | item_* | key_*", nullable=False),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("spawnflags", pa.int32(), doc="bit 0x800: not in deathmatch (baseq2 SPAWNFLAG_NOT_DEATHMATCH)"),
])

ENTITIES = pa.schema([
    f("map", pa.string(), nullable=False),
    f("entity", pa.int32(), nullable=False),
    f("key", pa.string(), nullable=False),
    f("value", pa.string()),
])

MESHES = pa.schema([
    f("map", pa.string(), nullable=False),
    f("path", pa.string(), doc="npz in the stage folder: vertices, normals, triangles, face, model",
      nullable=False),
    f("vertices", pa.int64()),
    f("triangles", pa.int64()),
    f("faces", pa.int32(), doc="faces drawn (world model and drawn brush entities)"),
    f("faces_total", pa.int32(), doc="faces in the face lump"),
    f("faces_sky", pa.int32(), doc="left out: SURF_SKY"),
    f("faces_nodraw", pa.int32(), doc="left out: SURF_NODRAW"),
    f("faces_trigger", pa.int32(), doc="left out: brush models of trigger_* entities"),
    f("min_x", pa.float32(), unit="qu"),
    f("min_y", pa.float32(), unit="qu"),
    f("min_z", pa.float32(), unit="qu"),
    f("max_x", pa.float32(), unit="qu"),
    f("max_y", pa.float32(), unit="qu"),
    f("max_z", pa.float32(), unit="qu"),
])

PICKUPS = pa.schema([
    f("demo_id", pa.string(), nullable=False),
    f("client", pa.int16()),
    f("frame", pa.int32()),
    f("map", pa.string(), nullable=False),
    f("item", pa.string(), doc="pickup name from the event, e.g. Rocket Launcher"),
    f("entity", pa.int32(), doc="the item entity picked up; null when none of its class lies "
                                "within world.pickup_radius_qu (a dropped item, a mod's item)"),
    f("classname", pa.string()),
    f("x", pa.float32(), unit="qu", doc="the item entity's origin"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("distance", pa.float32(), unit="qu", doc="from the player's origin in that frame"),
])

ERRORS = pa.schema([
    f("map", pa.string()),
    f("path", pa.string(), nullable=False),
    f("member", pa.string(), doc="pak entry, when the fault is inside one"),
    f("offset", pa.int64(), unit="byte", doc="absolute offset in path"),
    f("message", pa.string(), nullable=False),
])

NAV_NODES = pa.schema([
    f("map", pa.string(), nullable=False),
    f("node", pa.int32(), nullable=False, doc="0-based, per map"),
    f("x", pa.float32(), unit="qu", doc="origin of a player standing there (floor + 24)"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("area", pa.int32(), doc="BSP area of the leaf holding the origin (doors split areas)"),
    f("component", pa.int32(), doc="strongly connected component, 0 the largest"),
])

NAV_EDGES = pa.schema([
    f("map", pa.string(), nullable=False),
    f("src", pa.int32(), nullable=False, doc="nav_nodes.node the move starts on"),
    f("dst", pa.int32(), nullable=False),
    f("kind", pa.string(), nullable=False,
      doc="walk | step (a stair <= 18 qu) | drop (a fall, one-way) | jump (a running jump) "
          "| ladder | door (through a door that opens on touch: wait for it) "
          "| teleport (into a misc_teleporter, out at its destination) "
          "| swim (out of water onto a bank by pmove's water jump, or up an underwater step)"),
    f("length", pa.float32(), unit="qu", doc="straight-line distance src to dst"),
])

NAV_COVERAGE = pa.schema([
    f("map", pa.string(), nullable=False),
    f("entity", pa.int32(), nullable=False, doc="a spawn's or item's entity"),
    f("classname", pa.string(), nullable=False),
    f("what", pa.string(), nullable=False, doc="spawn (info_player_deathmatch) | item"),
    f("node", pa.int32(), doc="nearest nav node to where it comes to rest (for a spawn whose "
                              "pad is off the spawns' component but leads there along the "
                              "edges: the floor it drops to from the pad)"),
    f("distance", pa.float32(), unit="qu", doc="to that node"),
    f("component", pa.int32(), doc="that node's component"),
    f("home", pa.bool_(), doc="within 32 qu of a node of the spawns' component (the one "
                              "holding most spawns)"),
])

TABLES: dict[str, pa.Schema] = {
    "maps": MAPS,
    "spawns": SPAWNS,
    "items": ITEMS,
    "entities": ENTITIES,
    "meshes": MESHES,
    "pickups": PICKUPS,
    "errors": ERRORS,
    "nav_nodes": NAV_NODES,
    "nav_edges": NAV_EDGES,
    "nav_coverage": NAV_COVERAGE,
}
