"""Tables of the ``ingest`` stage: demos decoded into frames, entities, events."""

from __future__ import annotations

import pyarrow as pa

from . import f

N_STATS = 32

DEMOS = pa.schema([
    f("demo_id", pa.string(), doc="sha256 of the file bytes", nullable=False),
    f("path", pa.string(), doc="path of the first file seen with these bytes"),
    f("format", pa.string(), doc="dm2 | mvd2"),
    f("compressed", pa.bool_(), doc="file was gzip-compressed"),
    f("size_bytes", pa.int64(), unit="byte"),
    f("protocol", pa.int32()),
    f("game_dir", pa.string(), doc="mod folder; empty in the file means baseq2"),
    f("map", pa.string(), doc="bsp name from CS_MODELS+1, e.g. q2dm1"),
    f("map_title", pa.string(), doc="CS_NAME, the level's long name"),
    f("playernum", pa.int16(), doc="recording client of a .dm2; -1 for .mvd2"),
    f("frames", pa.int32(), doc="svc_frame messages decoded"),
    f("invalid_frames", pa.int32(), doc="frames whose delta base was missing"),
    f("duration_s", pa.float64(), unit="s"),
    f("players", pa.int32(), doc="distinct clients with frames"),
    f("status", pa.string(), doc="ok | partial | error"),
    f("error", pa.string()),
])

FRAMES = pa.schema([
    f("demo_id", pa.string(), nullable=False),
    f("client", pa.int16(), doc="client number (playernum for a .dm2)", nullable=False),
    f("pov", pa.bool_(), doc="recording player of a .dm2", nullable=False),
    f("frame", pa.int32(), doc="serverframe", nullable=False),
    f("time_s", pa.float64(), unit="s", doc="since the demo's first frame", nullable=False),
    f("valid", pa.bool_(), doc="false when the delta base never arrived", nullable=False),
    f("origin_x", pa.float32(), unit="qu", nullable=False),
    f("origin_y", pa.float32(), unit="qu", nullable=False),
    f("origin_z", pa.float32(), unit="qu", nullable=False),
    f("velocity_x", pa.float32(), unit="qu/s"),
    f("velocity_y", pa.float32(), unit="qu/s"),
    f("velocity_z", pa.float32(), unit="qu/s"),
    f("pitch", pa.float32(), unit="deg", nullable=False),
    f("yaw", pa.float32(), unit="deg", nullable=False),
    f("roll", pa.float32(), unit="deg", nullable=False),
    f("pm_type", pa.int16(), nullable=False),
    f("pm_flags", pa.int16()),
    f("gunindex", pa.int16()),
    f("weapon", pa.string(), doc="CS_MODELS[gunindex], e.g. models/weapons/v_rail/tris.md2"),
    f("health", pa.int16(), doc="stat 1", nullable=False),
    f("armor", pa.int16(), doc="stat 5", nullable=False),
    f("ammo", pa.int16(), doc="stat 3", nullable=False),
    f("frags", pa.int16(), doc="stat 14", nullable=False),
    f("stats", pa.list_(pa.int16(), N_STATS), doc="all 32 raw stats", nullable=False),
])

#: changes, not every row: an entity's row where it appears (every entity in a demo's
#: first frame), where a column changes and where it leaves (``removed``);
#: ``stages.demo.expand_entities`` rebuilds one row per entity per frame
ENTITIES = pa.schema([
    f("demo_id", pa.string(), nullable=False),
    f("frame", pa.int32(), nullable=False),
    f("number", pa.int16(), nullable=False),
    f("modelindex", pa.int16(), nullable=False),
    f("model", pa.string(), doc="CS_MODELS[modelindex]"),
    f("modelindex2", pa.int16(), nullable=False),
    f("origin_x", pa.float32(), unit="qu", nullable=False),
    f("origin_y", pa.float32(), unit="qu", nullable=False),
    f("origin_z", pa.float32(), unit="qu", nullable=False),
    f("angle_x", pa.float32(), unit="deg", nullable=False),
    f("angle_y", pa.float32(), unit="deg", nullable=False),
    f("angle_z", pa.float32(), unit="deg", nullable=False),
    f("anim_frame", pa.int32(), nullable=False),
    f("skin", pa.int64(), nullable=False),
    f("effects", pa.int64(), nullable=False),
    f("renderfx", pa.int64(), nullable=False),
    f("solid", pa.int32(), nullable=False),
    f("sound", pa.int16(), nullable=False),
    f("event", pa.int16(), nullable=False),
    f("removed", pa.bool_(), doc="the entity left in this frame (its other columns repeat its "
      "last row)", nullable=False),
])

EVENTS = pa.schema([
    f("demo_id", pa.string(), nullable=False),
    f("frame", pa.int32(), doc="serverframe the message arrived after", nullable=False),
    f("kind", pa.string(), doc="print|centerprint|obituary|pickup|sound|temp_entity|muzzleflash|layout|stufftext", nullable=False),
    f("client", pa.int16(), doc="client the event concerns (receiver, pickup player, killer)"),
    f("text", pa.string()),
    f("level", pa.int16(), doc="print level / flash or temp-entity type / sound flags"),
    f("attacker", pa.int16(), doc="obituary killer client, -1 world"),
    f("target", pa.int16(), doc="obituary victim client"),
    f("means", pa.string(), doc="obituary weapon, e.g. railgun"),
    f("item", pa.string(), doc="pickup item name"),
    f("index", pa.int32(), doc="sound / model / configstring index"),
    f("entity", pa.int32()),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
])

CONFIGSTRINGS = pa.schema([
    f("demo_id", pa.string(), nullable=False),
    f("frame", pa.int32(), doc="first serverframe the value holds from; -1 before the first frame"),
    f("index", pa.int32(), nullable=False),
    f("value", pa.string()),
])

ERRORS = pa.schema([
    f("demo_id", pa.string()),
    f("path", pa.string(), nullable=False),
    f("offset", pa.int64(), unit="byte", doc="offset in the (inflated) file"),
    f("message", pa.string(), nullable=False),
])

TABLES: dict[str, pa.Schema] = {
    "demos": DEMOS,
    "frames": FRAMES,
    "entities": ENTITIES,
    "events": EVENTS,
    "configstrings": CONFIGSTRINGS,
    "errors": ERRORS,
}
