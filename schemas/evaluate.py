"""Tables of the ``evaluate`` stage: held-out metrics and simulated runs.

Metric and model names are a contract (reports stay comparable across
versions): see ``METRICS`` and ``MODELS``. ``test_demo`` is ``all`` for the
step-weighted pool of a map's folds.
"""

from __future__ import annotations

import pyarrow as pa

from . import f

METRICS_NAMES = ("next_waypoint_nll", "next_waypoint_top1", "next_state_nll", "next_state_top1",
                 "action_nll", "action_top1", "table1_solved", "table1_time_ratio", "visit_jsd")
MODEL_NAMES = ("graph", "uniform", "frequency", "eq4", "state_only", "prev_only", "prior",
               "potential_field", "bayes", "random_walk")
ALL = "all"

METRICS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("test_demo", pa.string(), nullable=False, doc="held-out demo id, or 'all' (pooled)"),
    f("metric", pa.string(), nullable=False, doc="one of METRICS_NAMES"),
    f("model", pa.string(), nullable=False, doc="one of MODEL_NAMES (baselines are models)"),
    f("value", pa.float64(), doc="bits/step for *_nll, share for *_top1 and table1_solved "
                                 "(SP 1-4 runs), bot/human time for table1_time_ratio (solved "
                                 "runs from the human's own start), bits for visit_jsd"),
    f("steps", pa.int64(), doc="held-out steps (or runs, for table1_*; visits, for visit_jsd)"),
    f("covered", pa.int64(), doc="steps whose current prototype was seen in training"),
    f("unseen", pa.int64(), doc="covered steps whose observed move never occurred in training"),
    f("nll_seen", pa.float64(), unit="bit",
      doc="*_nll only: mean NLL over covered steps whose move occurred in training"),
    f("split", pa.string(), doc="leave_one_demo_out | tail"),
])

RUNS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("test_demo", pa.string(), nullable=False),
    f("model", pa.string(), nullable=False, doc="potential_field | bayes | random_walk"),
    f("task", pa.int32(), nullable=False, doc="pickup sequence id within the fold"),
    f("spawn", pa.int32(), nullable=False,
      doc="0: the human's own start of the task; 1-4: rank of the spawn node (SP 1-4)"),
    f("start", pa.int32(), doc="start node: waypoint (potential_field) or state"),
    f("goals", pa.list_(pa.int32()), doc="goal waypoints in the order the human reached them"),
    f("goals_reached", pa.int32()),
    f("solved", pa.bool_(), doc="all goals in order within the time limit"),
    f("time_s", pa.float64(), unit="s", doc="game time to the last goal; null when not solved"),
    f("human_s", pa.float64(), unit="s", doc="the human's time for the same pickups"),
    f("moves", pa.int32(), doc="steps the agent took"),
    f("flagged", pa.int32(), doc="steps the model answered with a fallback (a situation without "
                                 "a field, a state without successors)"),
    f("path", pa.list_(pa.int32()), doc="waypoints the agent entered (state agents: the "
                                        "waypoint nearest each state), repeats collapsed; ids "
                                        "of the fold's refit waypoints (table waypoints)"),
    f("human_path", pa.list_(pa.int32()), doc="waypoints the human entered for the task"),
])

FOLDS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("test_demo", pa.string(), nullable=False),
    f("split", pa.string(), doc="leave_one_demo_out | tail"),
    f("train_demos", pa.list_(pa.string()), doc="demos with frames in the training set"),
    f("train_frames", pa.int64()),
    f("test_frames", pa.int64()),
    f("waypoints", pa.int32(), doc="waypoint prototypes of the fold (refit on training)"),
    f("states", pa.int32(), doc="state prototypes (cluster stage)"),
    f("tasks", pa.int32(), doc="held-out pickup sequences simulated"),
    f("spawns", pa.list_(pa.int32()), doc="spawn waypoints SP 1-4 (commonest training starts)"),
])

WAYPOINTS = pa.schema([
    f("map", pa.string(), nullable=False),
    f("test_demo", pa.string(), nullable=False),
    f("waypoint", pa.int32(), nullable=False, doc="id as used by this fold's runs.path"),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
])

TABLES: dict[str, pa.Schema] = {"metrics": METRICS, "runs": RUNS, "folds": FOLDS,
                                "waypoints": WAYPOINTS}
