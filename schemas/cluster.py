"""Tables of the ``cluster`` stage: Neural Gas prototypes per map and frame assignments.

Prototype ids (``waypoint``, ``situation``, ``state``) are 0-based and unique
*within a map*; the key of a prototype is (``map``, id). ``wins`` counts the
training frames for which the prototype is the nearest one.
"""

from __future__ import annotations

import pyarrow as pa

from . import f

WAYPOINTS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("waypoint", pa.int32(), nullable=False),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("wins", pa.int64()),
])

SITUATIONS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("situation", pa.int32(), nullable=False),
    f("health", pa.float32(), doc="prototype health"),
    f("armor", pa.float32(), doc="prototype armor"),
    f("inventory", pa.list_(pa.string()), doc="items with prototype value >= 0.5"),
    f("features", pa.list_(pa.string()), doc="names of the vector's dimensions (health, armor, items)"),
    f("vector", pa.list_(pa.float32()), doc="prototype in original units (items in [0, 1])"),
    f("wins", pa.int64()),
])

STATES = pa.schema([
    f("map", pa.string(), nullable=False),
    f("state", pa.int32(), nullable=False),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("has_weapon", pa.float32(), doc="prototype value of holds-the-weapon-of-interest, in [0, 1]"),
    f("armor", pa.float32()),
    f("wins", pa.int64()),
])

ASSIGNMENTS = pa.schema([
    f("demo_id", pa.string(), nullable=False),
    f("client", pa.int16(), nullable=False),
    f("frame", pa.int32(), nullable=False),
    f("map", pa.string()),
    f("time_s", pa.float64(), unit="s"),
    f("segment", pa.int64(), doc="trajectory id from extract (breaks at respawn/teleport/gap)"),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("alive", pa.bool_(), doc="a living player's frame (pm_type normal): only these are learned "
                               "from and scored; dead, spectator and intermission frames are kept, "
                               "flagged, and assigned like the others"),
    f("waypoint", pa.int32(), doc="nearest waypoint of the frame's map; null only for NaN input"),
    f("situation", pa.int32()),
    f("state", pa.int32()),
    f("primitive", pa.int32(), doc="movement primitive of the frame's action"),
])

TABLES: dict[str, pa.Schema] = {
    "waypoints": WAYPOINTS,
    "situations": SITUATIONS,
    "states": STATES,
    "assignments": ASSIGNMENTS,
}
