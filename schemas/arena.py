"""Tables of the ``arena`` stage: the models' bots in a real Quake II server.

``runs`` is the in-game Table 1 of Thurau et al. 2004 (a task from each of
four spawn points); ``humanness`` compares the bots' movement with the
humans' on the same map; ``paths`` holds every run's trajectory for the
recording; ``table1`` is Table 1 in the paper's form, a row per task. Bot demos are files of the version folder (``demos/*.dm2``),
named by ``runs.demo``.
"""

from __future__ import annotations

import pyarrow as pa

from . import f

HUMANNESS_METRICS = ("speed", "yaw_rate", "pitch", "jump_rate", "pickup_interval")

RUNS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("run", pa.int32(), nullable=False, doc="run number on the map, in play order"),
    f("task", pa.int32(), nullable=False, doc="task id on the map"),
    f("task_source", pa.string(), doc="human (a pickup sequence of a demo) | item (one map item)"),
    f("goal_items", pa.list_(pa.string()), doc="item class names to pick up, in order"),
    f("spawn", pa.int32(), nullable=False,
      doc="index of the deathmatch spawn point in the map's entity lump (-1: none within 64 qu)"),
    f("spawn_x", pa.float32(), unit="qu"),
    f("spawn_y", pa.float32(), unit="qu"),
    f("spawn_z", pa.float32(), unit="qu", doc="the bot's first origin of the life"),
    f("model", pa.string(), doc="model version folder / map"),
    f("motion", pa.string(), doc="primitives | eq4 | direct"),
    f("solved", pa.bool_(), doc="every goal item picked up in order within the time limit, "
                                "read from the run's recorded demo (the client's count where "
                                "the demo is missing or did not decode ok)"),
    f("client_solved", pa.bool_(), doc="the same, as the client counted the server's pickup "
                                       "messages live"),
    f("protocol", pa.string(), doc="model (the map's model, today's tasks) | paper (a bot per "
                                   "demonstrated task, the evaluate stage's paper protocol)"),
    f("paper_task", pa.int32(), doc="the paper protocol's task id (null: protocol model)"),
    f("limit_s", pa.float64(), unit="s", doc="the run's time limit (game s)"),
    f("reached_graph", pa.bool_(), doc="the bot came within reach of a waypoint of the "
                                       "learned graph"),
    f("graph_s", pa.float64(), unit="s", doc="game time from spawn to the first waypoint reached"),
    f("goals_reached", pa.int32()),
    f("time_s", pa.float64(), unit="s", doc="game time from spawn to the last goal (solved) or "
                                             "to the end of the run; read from the demo, whose "
                                             "first frame is about a frame before the spawn"),
    f("human_s", pa.float64(), unit="s", doc="the human's time for the pickups (human tasks; "
                                              "paper: the held-out demonstration's)"),
    f("moves", pa.int32(), doc="usercmds the bot sent"),
    f("frames", pa.int32(), doc="server frames of the life"),
    f("ended", pa.string(), doc="solved | stuck | time limit | died | not in demo (the client "
                                "counted the goals; its recorded demo does not show them)"),
    f("reason", pa.string(), doc="why a run failed, in words (stuck on geometry, off the "
                                 "waypoint graph, a field without gradient, ...)"),
    f("off_graph_qu", pa.float32(), unit="qu",
      doc="distance from the spawn to the nearest waypoint of the model"),
    f("nav_routes", pa.int32(), doc="navigation routes followed (joining the waypoint graph "
                                    "from far away, or unsticking)"),
    f("nav_frames", pa.int32(), doc="frames steered along world's navigation graph"),
    f("model_frames", pa.int32(), doc="frames steered by the model (waypoints, primitives)"),
    f("pickups", pa.list_(pa.string()), doc="every item picked up in the life, in order"),
    f("demo", pa.string(), doc="the life's demo, relative to the version folder"),
    f("demo_status", pa.string(), doc="ingest status of that demo (ok | partial | error)"),
    f("demo_frames", pa.int32(), doc="frames ingest decoded from it"),
    f("wall_s", pa.float64(), unit="s", doc="wall-clock seconds the run took"),
])

HUMANNESS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("reference", pa.string(), doc="whose demos the bots are compared with: demonstrator "
                                    "(pipeline demonstrate's scripted stand-in, demos with a task "
                                    "line) | human (the other demos of the map)"),
    f("metric", pa.string(), nullable=False, doc="one of HUMANNESS_METRICS"),
    f("unit", pa.string()),
    f("ks", pa.float64(), doc="two-sample Kolmogorov-Smirnov statistic, bot vs human (NaN: a "
                              "side has no values)"),
    f("w1", pa.float64(), doc="1-Wasserstein distance, in the metric's unit"),
    f("n_bot", pa.int64()),
    f("n_human", pa.int64()),
    f("bot_median", pa.float64()),
    f("human_median", pa.float64()),
])

PATHS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("run", pa.int32(), nullable=False),
    f("time_s", pa.float64(), unit="s", doc="game time since the life's spawn"),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("yaw", pa.float32(), unit="deg"),
    f("pitch", pa.float32(), unit="deg"),
])

TABLE1 = pa.schema([
    f("map", pa.string(), nullable=False),
    f("task", pa.int32(), nullable=False, doc="the arena's task id (runs.task)"),
    f("paper_task", pa.int32(), doc="the paper protocol's task id"),
    f("source", pa.string(), doc="who showed the task: demonstrator | human | item"),
    f("goal_items", pa.list_(pa.string()), doc="pickup names, in order"),
    f("spawns", pa.list_(pa.int32()), doc="the runs' spawn points, in play order"),
    f("times_s", pa.list_(pa.float64()), unit="s",
      doc="each run's game time, null where it failed"),
    f("runs", pa.int32()),
    f("solved", pa.int32()),
    f("mean_s", pa.float64(), unit="s", doc="mean time of the solved runs"),
    f("demo_s", pa.list_(pa.float64()), unit="s", doc="the demonstrations' own times"),
    f("demo_mean_s", pa.float64(), unit="s"),
    f("held_out_s", pa.float64(), unit="s", doc="the held-out demonstration's time"),
])

TABLES: dict[str, pa.Schema] = {"runs": RUNS, "humanness": HUMANNESS, "paths": PATHS,
                                "table1": TABLE1}
