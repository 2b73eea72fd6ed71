"""Tables of the ``model`` stage: one summary row per map, the learned fields, and
the goal-reach check of the potential-field agent on the training patterns.

The loadable models themselves are files: ``<map>/model.json`` and
``<map>/arrays.npz`` in the stage's version folder (see ``stages.learn.artifact.load``).
"""

from __future__ import annotations

import pyarrow as pa

from . import f

_MAP = f("map", pa.string(), nullable=False)

MODELS = pa.schema([
    _MAP,
    f("artifact", pa.string(), doc="relative path of model.json in the version folder"),
    f("n_waypoints", pa.int32()),
    f("n_edges", pa.int32()),
    f("n_situations", pa.int32(), doc="situations with a learned field"),
    f("n_patterns", pa.int32()),
    f("n_states", pa.int32()),
    f("n_state_edges", pa.int32()),
    f("n_primitives", pa.int32()),
    f("fit_error", pa.float64(), doc="eq. 2 error summed over situations"),
    f("goal_reach", pa.float64(),
      doc="share of patterns (start != goal) whose goal the field agent reaches"),
    f("goal_reach_control", pa.float64(),
      doc="the same share when each pattern is run in another situation's field"),
    f("goal_reach_patterns", pa.int32(), doc="patterns tried"),
])

FORCES = pa.schema([
    _MAP,
    f("situation", pa.int32(), nullable=False),
    f("waypoint", pa.int32(), nullable=False),
    f("desired", pa.float64(), doc="summed ascending pattern potentials (f_desired)"),
    f("force", pa.float64(), doc="learned F_i (eq. 3)"),
    f("potential", pa.float64(), doc="f_j of eq. 1 from the learned forces"),
])

GOAL_REACH = pa.schema([
    _MAP,
    f("pattern", pa.int32(), nullable=False),
    f("situation", pa.int32()),
    f("start", pa.int32()),
    f("goal", pa.int32()),
    f("length", pa.int32(), doc="waypoints in the observed pattern"),
    f("steps", pa.int32(), doc="moves the agent made"),
    f("max_steps", pa.int32()),
    f("reached", pa.bool_()),
    f("ends_in_change", pa.bool_(), doc="the pattern ended with a situation change"),
    f("control_reached", pa.bool_(),
      doc="reached from the same start in the previous pattern's (different) situation; "
          "null when that situation is the same"),
])

TABLES = {"models": MODELS, "forces": FORCES, "goal_reach": GOAL_REACH}
