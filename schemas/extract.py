"""Tables of the ``extract`` stage: per-frame states and actions, movement primitives.

Every row of ``states`` and ``actions`` is one *valid* frame of one (demo, client)
trajectory. ``segment`` is a trajectory id unique over the whole table: a new
segment starts at a demo's first frame, at a respawn, at a teleport and after a
gap in serverframes, and nothing is differenced across segments. Consumers that
build transition graphs must never link the last frame of one segment to the
first frame of the next.
"""

from __future__ import annotations

import pyarrow as pa

from . import f

_KEY = [
    f("demo_id", pa.string(), nullable=False),
    f("client", pa.int16(), nullable=False),
    f("frame", pa.int32(), doc="serverframe", nullable=False),
    f("map", pa.string(), doc="bsp name from ingest.demos, e.g. q2dm1"),
    f("time_s", pa.float64(), unit="s", doc="since the demo's first frame"),
    f("segment", pa.int64(), nullable=False,
      doc="trajectory id, unique over the table; breaks at start/respawn/death/teleport/gap"),
]

STATES = pa.schema(_KEY + [
    f("break_reason", pa.string(),
      doc="why this frame starts a segment: start|respawn|death|teleport|gap; null inside a segment"),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("alive", pa.bool_(), doc="pm_type is normal (not dead/gibbed/spectator/frozen)"),
    f("health", pa.int16(), doc="stat 1"),
    f("armor", pa.int16(), doc="stat 5"),
    f("weapon", pa.string(), doc="item name of the held weapon, from the view model; null if unknown"),
    f("inventory", pa.list_(pa.string()),
      doc="sorted item names held since the last respawn (pickups + weapon models); baseq2 names, mods keep theirs"),
    f("has_weapon", pa.bool_(),
      doc="holds the weapon of interest (extract param weapon_of_interest, default Railgun)"),
])

ACTIONS = pa.schema(_KEY + [
    f("yaw", pa.float32(), unit="deg",
      doc="yaw change to the next frame, wrapped to [-180, 180) (absolute yaw with angles='absolute')"),
    f("pitch", pa.float32(), unit="deg", doc="pitch change to the next frame (absolute with angles='absolute')"),
    f("forward", pa.float32(), unit="qu/s",
      doc="velocity along the horizontal view direction, from origin differences to the next frame"),
    f("side", pa.float32(), unit="qu/s", doc="velocity to the player's right (origin differences)"),
    f("up", pa.float32(), unit="qu/s", doc="vertical velocity (origin differences)"),
    f("demo_forward", pa.float32(), unit="qu/s",
      doc="the demo's own velocity along the view direction; null where the demo has none (.mvd2)"),
    f("demo_side", pa.float32(), unit="qu/s", doc="the demo's own velocity to the right"),
    f("demo_up", pa.float32(), unit="qu/s", doc="the demo's own vertical velocity"),
    f("terminal", pa.bool_(), doc="last frame of its segment: angle change undefined, set to 0"),
    f("primitive", pa.int32(), doc="id of the nearest movement primitive (primitives.primitive)"),
])

PRIMITIVES = pa.schema([
    f("primitive", pa.int32(), nullable=False),
    f("yaw", pa.float32(), unit="deg", doc="centroid, original units"),
    f("pitch", pa.float32(), unit="deg"),
    f("forward", pa.float32(), unit="qu/s"),
    f("side", pa.float32(), unit="qu/s"),
    f("up", pa.float32(), unit="qu/s"),
    f("count", pa.int64(), doc="actions assigned to this primitive"),
])

TABLES: dict[str, pa.Schema] = {
    "states": STATES,
    "actions": ACTIONS,
    "primitives": PRIMITIVES,
}
