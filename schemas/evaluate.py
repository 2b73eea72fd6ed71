"""Tables of the ``evaluate`` stage: held-out metrics, simulated runs, and how sure we are.

Metric and model names are a contract (reports stay comparable across
versions): see ``METRICS_NAMES`` and ``MODEL_NAMES``. ``test_demo`` is the
held-out demo of a fold (``fold<k>`` when a fold holds several) or ``all`` for
the pool of a map's folds. Every metrics row carries a 95% bootstrap interval
over held-out segments (tasks, for Table-1 metrics).
"""

from __future__ import annotations

import pyarrow as pa

from . import f

METRICS_NAMES = ("next_waypoint_nll", "next_waypoint_top1", "next_state_nll", "next_state_top1",
                 "action_nll", "action_top1", "action_change_nll", "action_change_top1",
                 "table1_solved", "table1_time_ratio", "visit_jsd", "table1_paper_solved",
                 "table1_paper_time_ratio", "pickup_rate_ratio", "next_item_jsd",
                 "pickup_interval_ks")
PREDICTORS = ("graph", "graph2", "kernel", "frequency", "uniform", "eq4", "eq4_fit", "state_only",
              "prev_only", "prior", "ppm", "bc", "bc_action")
#: reference rows beside the models, not models (``stages.evaluation.next_move``)
REFERENCES = ("entropy_rate",)
#: ablations of a model, beside it (``bc`` without its situation features)
ABLATIONS = ("bc_no_situation",)
AGENTS = ("potential_field", "bayes", "random_walk", "pheromone_only", "shortest_path")
MODEL_NAMES = PREDICTORS + REFERENCES + ABLATIONS + AGENTS
ALL = "all"

_MAP = f("map", pa.string(), nullable=False)
_FOLD = f("test_demo", pa.string(), nullable=False,
          doc="the fold's held-out demo (fold<k> for several), or 'all' (pooled)")
_CI = [f("ci_low", pa.float64(), doc="2.5% bootstrap percentile (held-out segments resampled)"),
       f("ci_high", pa.float64(), doc="97.5% bootstrap percentile")]

METRICS = pa.schema([
    _MAP, _FOLD,
    f("metric", pa.string(), nullable=False, doc="one of METRICS_NAMES"),
    f("model", pa.string(), nullable=False, doc="one of MODEL_NAMES (baselines are models)"),
    f("value", pa.float64(), doc="bits/step for *_nll, share for *_top1 and table1_solved "
                                 "(SP 1-4 runs), bot/human time for table1_time_ratio (solved "
                                 "runs from the human's own start), bits for visit_jsd"),
    *_CI,
    f("steps", pa.int64(), doc="held-out steps (runs for table1_*, tasks for visit_jsd)"),
    f("covered", pa.int64(), doc="steps whose current prototype has a support in the model"),
    f("unseen", pa.int64(), doc="covered steps whose observed value had probability 0 (outside "
                                "the support): each costs the floor"),
    f("nll_seen", pa.float64(), unit="bit", doc="*_nll only: mean NLL over the other covered steps"),
    f("split", pa.string(), doc="demo_folds | tail"),
])

COMPARISONS = pa.schema([
    _MAP,
    f("metric", pa.string(), nullable=False),
    f("model", pa.string(), nullable=False, doc="a learned model (graph, graph2, eq4, eq4_fit)"),
    f("baseline", pa.string(), nullable=False),
    f("diff", pa.float64(), unit="bit", doc="model - baseline, pooled over the map's folds"),
    *_CI,
    f("verdict", pa.string(), doc="better | worse | within noise (the paired interval and 0)"),
])

RUNS = pa.schema([
    _MAP, f("test_demo", pa.string(), nullable=False),
    f("model", pa.string(), nullable=False, doc="one of AGENTS"),
    f("task", pa.int32(), nullable=False, doc="pickup sequence id within the fold"),
    f("spawn", pa.int32(), nullable=False,
      doc="0: the human's own start of the task; 1-4: SP 1-4 (see table spawns)"),
    f("start", pa.int32(), doc="start waypoint"),
    f("goals", pa.list_(pa.int32()), doc="goal waypoints in the order the human took the items"),
    f("goal_items", pa.list_(pa.string()), doc="the items (events.item) the goals are"),
    f("goals_reached", pa.int32()),
    f("solved", pa.bool_(), doc="all goals in order within the time limit"),
    f("time_s", pa.float64(), unit="s", doc="game time to the last goal; null when not solved"),
    f("human_s", pa.float64(), unit="s", doc="the human's time for the same pickups"),
    f("moves", pa.int32(), doc="steps the agent took"),
    f("flagged", pa.int32(), doc="steps the model answered with a fallback"),
    f("picked", pa.list_(pa.string()), doc="items the agent picked up on its way, in order"),
    f("path", pa.list_(pa.int32()), doc="waypoints entered, repeats collapsed (table waypoints)"),
    f("human_path", pa.list_(pa.int32()), doc="waypoints the human entered for the task"),
    f("segment", pa.int64(), doc="held-out segment of the task"),
    f("protocol", pa.string(), nullable=False,
      doc="held_out: a held-out player's pickups by models of the other players; paper: a "
          "demonstrated task by the bot fitted on its demonstrations alone (2004's Table 1)"),
    f("in_sample", pa.bool_(), doc="paper: the task was demonstrated once, so its bot was "
                                   "fitted on the demonstration it is timed against"),
    f("demonstrations", pa.int32(), doc="paper: demonstrations the task's bot was fitted on"),
])

SPAWNS = pa.schema([
    _MAP, f("test_demo", pa.string(), nullable=False),
    f("spawn", pa.int32(), nullable=False, doc="SP 1-4"),
    f("x", pa.float32(), unit="qu"), f("y", pa.float32(), unit="qu"), f("z", pa.float32(), unit="qu"),
    f("source", pa.string(), doc="respawn (clustered from the data) | bsp (the map's entities)"),
    f("respawns", pa.int64(), doc="training respawns at this spawn point"),
])

FOLDS = pa.schema([
    _MAP, f("test_demo", pa.string(), nullable=False),
    f("split", pa.string(), doc="demo_folds | tail"),
    f("test_demos", pa.list_(pa.string())),
    f("train_demos", pa.list_(pa.string()), doc="demos with frames in the training set"),
    f("train_frames", pa.int64()), f("test_frames", pa.int64()),
    f("waypoints", pa.int32(), doc="waypoint prototypes of the fold (refit on training)"),
    f("states", pa.int32(), doc="state prototypes of the fold"),
    f("primitives", pa.int32(), doc="movement primitives of the fold (k-means on training)"),
    f("vocabulary_jsd", pa.float64(), unit="bit",
      doc="JSD of the primitive histograms of training and test frames (vocabulary shift)"),
    f("eq4_weights", pa.list_(pa.float64()), doc="eq4_fit's weights (w1..w4)"),
    f("eq4_fitted", pa.bool_()),
    f("tasks", pa.int32(), doc="held-out pickup sequences simulated"),
    f("spawn_source", pa.string()),
    f("item_spots", pa.int32(), doc="places where an agent picks an item up"),
    f("spawns", pa.list_(pa.int32())),
    f("ppm_order", pa.int32(), doc="ppm's order, chosen on inner folds of the training demos"),
    f("ppm_discounts", pa.list_(pa.float64()), doc="ppm's (D1, D2, D3+, alpha) of each order 1.., in a row"),
    f("bc_coef", pa.list_(pa.float64()),
      doc="bc's coefficients, in the order of stages.evaluation.move_features.FEATURES"),
    f("bayes_forward", pa.string(),
      doc="the P(s'|s) the held-out Table 1's bayes agent walked with: graph, ppm or bc "
          "(graph where evaluate.bayes_forward asked for a model the fold could not fit)"),
])

WAYPOINTS = pa.schema([
    _MAP, f("test_demo", pa.string(), nullable=False),
    f("waypoint", pa.int32(), nullable=False, doc="id as used by this fold's runs.path (test_demo paper: the paper protocol's, on every demo)"),
    f("x", pa.float32(), unit="qu"), f("y", pa.float32(), unit="qu"), f("z", pa.float32(), unit="qu"),
])

POTENTIALS = pa.schema([
    _MAP, f("task", pa.int32(), nullable=False, doc="the paper protocol's task (runs.task)"),
    f("situation", pa.int32(), nullable=False,
      doc="the task bot's situation: its items taken so far, in order (0 = none)"),
    f("waypoint", pa.int32(), nullable=False, doc="as in waypoints (test_demo paper)"),
    f("potential", pa.float32(), doc="eq. 1 of 2004 at the waypoint, in the situation's field"),
])

LEARNING_CURVE = pa.schema([
    _MAP,
    f("train_demos", pa.int32(), nullable=False, doc="training demos the models counted"),
    f("model", pa.string(), nullable=False), f("metric", pa.string(), nullable=False),
    f("value", pa.float64(), unit="bit"), *_CI, f("steps", pa.int64()),
])

HUMANNESS = pa.schema([
    _MAP, f("model", pa.string(), nullable=False),
    f("metric", pa.string(), nullable=False, doc="path_length | revisit_rate | turn_angle"),
    f("ks", pa.float64(), doc="Kolmogorov-Smirnov distance to the humans (0 = same)"),
    f("w1", pa.float64(), doc="1-Wasserstein distance, in the metric's units"),
    f("model_median", pa.float64()), f("human_median", pa.float64()),
    f("n_model", pa.int64()), f("n_human", pa.int64()),
])

TABLES: dict[str, pa.Schema] = {"metrics": METRICS, "comparisons": COMPARISONS, "runs": RUNS,
                                "spawns": SPAWNS, "folds": FOLDS, "waypoints": WAYPOINTS,
                                "learning_curve": LEARNING_CURVE, "humanness": HUMANNESS,
                                "potentials": POTENTIALS}
