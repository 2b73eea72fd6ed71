"""Tables of ``pipeline export``: one row per step (a living frame) and one per episode.

An *episode* is one trajectory of extract's ``states``: a segment of living frames of one
player in one demo (a life, cut further at teleports and gaps, as extract cuts it), so
its frames are consecutive serverframes, 0.1 s apart. ``episode_index`` numbers them
0..N-1 in the order of extract's segments; ``index`` numbers every step of the export.

``STEPS`` and ``EPISODES`` are the tables of ``--format episodes``. The LeRobot export
(``--format lerobot``) packs the same values into LeRobot v3.0's columns: ``LEROBOT_*``.
The state and action vectors and their component names are built in
``stages.export.steps`` (the inventory's components depend on the corpus).
"""

from __future__ import annotations

import pyarrow as pa

from . import f

_INDEX = [
    f("episode_index", pa.int64(), nullable=False, doc="the step's episode, 0-based"),
    f("frame_index", pa.int64(), nullable=False, doc="step within its episode, 0-based"),
    f("index", pa.int64(), nullable=False, doc="step within the whole export, 0-based"),
    f("timestamp", pa.float32(), unit="s", nullable=False, doc="frame_index / fps"),
    f("task_index", pa.int64(), nullable=False, doc="the episode's task (tasks.task_index)"),
]

STEPS = pa.schema(_INDEX + [
    f("demo_id", pa.string(), nullable=False),
    f("client", pa.int16(), nullable=False),
    f("frame", pa.int32(), nullable=False, doc="serverframe"),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("vel_x", pa.float32(), unit="qu/s",
      doc="world velocity from the origin difference to the previous frame (the next on an "
          "episode's first frame)"),
    f("vel_y", pa.float32(), unit="qu/s"),
    f("vel_z", pa.float32(), unit="qu/s"),
    f("yaw", pa.float32(), unit="deg", doc="view yaw, wrapped to [-180, 180)"),
    f("pitch", pa.float32(), unit="deg", doc="view pitch, wrapped to [-180, 180)"),
    f("health", pa.int16()),
    f("armor", pa.int16()),
    f("inventory", pa.list_(pa.string()), doc="items held (extract states.inventory)"),
    f("waypoint", pa.int32(), doc="nearest Neural Gas waypoint of the map (cluster)"),
    f("situation", pa.int32(), doc="situation prototype of health, armor, inventory (cluster)"),
    f("forward", pa.float32(), unit="qu/s", doc="action: velocity along the view direction"),
    f("side", pa.float32(), unit="qu/s", doc="action: velocity to the right"),
    f("up", pa.float32(), unit="qu/s", doc="action: vertical velocity"),
    f("turn_yaw", pa.float32(), unit="deg", doc="action: yaw change to the next frame"),
    f("turn_pitch", pa.float32(), unit="deg", doc="action: pitch change to the next frame"),
    f("primitive", pa.int32(), doc="action: k-means movement primitive (extract primitives)"),
])

EPISODES = pa.schema([
    f("episode_index", pa.int64(), nullable=False),
    f("demo_id", pa.string(), nullable=False),
    f("client", pa.int16(), nullable=False),
    f("map", pa.string()),
    f("segment", pa.int64(), nullable=False, doc="extract's segment id"),
    f("life", pa.int32(), nullable=False,
      doc="the player's life in the demo, 1-based (lives start at the first frame or a respawn)"),
    f("break_reason", pa.string(), doc="why the episode starts: start|respawn|teleport|gap"),
    f("first_frame", pa.int32(), nullable=False, doc="serverframe of the first step"),
    f("start_time_s", pa.float64(), unit="s", doc="time of the first step since the demo's start"),
    f("length", pa.int64(), nullable=False, doc="steps"),
    f("dataset_from_index", pa.int64(), nullable=False, doc="index of the first step"),
    f("dataset_to_index", pa.int64(), nullable=False, doc="index after the last step"),
    f("task_index", pa.int64(), nullable=False),
    f("task", pa.string(), nullable=False,
      doc='items picked up in the episode, in order, joined by " > "; "free play" if none'),
])

TASKS = pa.schema([
    f("task_index", pa.int64(), nullable=False),
    f("task", pa.string(), nullable=False),
])

#: LeRobot's per-frame columns beside the feature vectors
LEROBOT_INDEX = pa.schema(_INDEX)

#: LeRobot's episode columns (meta/episodes/...); the rest of EPISODES follows them
LEROBOT_EPISODE_FILES = pa.schema([
    f("episode_index", pa.int64(), nullable=False),
    f("tasks", pa.list_(pa.string()), nullable=False),
    f("length", pa.int64(), nullable=False),
    f("data/chunk_index", pa.int64(), nullable=False),
    f("data/file_index", pa.int64(), nullable=False),
    f("dataset_from_index", pa.int64(), nullable=False),
    f("dataset_to_index", pa.int64(), nullable=False),
    f("meta/episodes/chunk_index", pa.int64(), nullable=False),
    f("meta/episodes/file_index", pa.int64(), nullable=False),
])

#: meta/tasks.parquet as pandas writes a frame indexed by the task text (LeRobot's and
#: Rerun's readers look for that index column)
LEROBOT_TASKS = pa.schema([
    f("task_index", pa.int64(), nullable=False),
    f("__index_level_0__", pa.string(), nullable=False),
])

TABLES: dict[str, pa.Schema] = {"steps": STEPS, "episodes": EPISODES, "tasks": TASKS}
