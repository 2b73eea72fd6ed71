"""Tables of the ``graph`` stage: waypoint graph, state graph, probability tables.

Counts come from living players' frames only. Every smoothed table backs off
to the level below (``stages/learn/tables_prob.py``); ``smoothing`` says how
much, per map and table, as chosen on the training demos.

Every conditional table has a ``prob`` column that sums to 1 over the
conditioned-on variable for each value of the conditioning variables (and map).
"""

from __future__ import annotations

import pyarrow as pa

from . import f

_MAP = f("map", pa.string(), nullable=False)
_COUNT = f("count", pa.int64(), doc="observations (before smoothing)")

NODES = pa.schema([
    _MAP,
    f("waypoint", pa.int32(), nullable=False),
    f("x", pa.float32(), unit="qu"),
    f("y", pa.float32(), unit="qu"),
    f("z", pa.float32(), unit="qu"),
    f("visits", pa.int64(), doc="assigned frames"),
    f("out_degree", pa.int32(), doc="observed successor waypoints"),
])

EDGES = pa.schema([
    _MAP,
    f("src", pa.int32(), doc="waypoint left", nullable=False),
    f("dst", pa.int32(), doc="waypoint entered next in the same segment", nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="count / observed moves out of src"),
    f("length", pa.float64(), unit="qu", doc="Euclidean distance of the prototypes"),
])

DISTANCES = pa.schema([
    _MAP,
    f("src", pa.int32(), nullable=False),
    f("dst", pa.int32(), nullable=False),
    f("distance", pa.float64(), unit="qu",
      doc="shortest directed path length over edges (matrix D of the 2004 paper); "
          "unreachable pairs are absent"),
])

PATTERNS = pa.schema([
    _MAP,
    f("pattern", pa.int32(), doc="movement pattern id within its map", nullable=False),
    f("situation", pa.int32(), doc="situation prototype held during the pattern"),
    f("step", pa.int32(), doc="0-based position of the waypoint in the pattern"),
    f("waypoint", pa.int32(), nullable=False),
    f("demo_id", pa.string()),
    f("client", pa.int16()),
    f("segment", pa.int32()),
    f("frame", pa.int32(), doc="serverframe the waypoint was entered"),
    f("ends_in_change", pa.bool_(),
      doc="the pattern ended with a situation change (else a trajectory break or the end)"),
])

_BASE = f("base", pa.float64(), doc="the geometric kernel's P: exp(-d / tau) over the support")
WAYPOINT_TRANSITIONS = pa.schema([
    _MAP,
    f("src", pa.int32(), nullable=False),
    f("dst", pa.int32(), nullable=False, doc="a waypoint within a step's reach of src, or seen entered"),
    _COUNT,
    f("prob", pa.float64(), doc="P(next waypoint | current), counts backed off to the kernel"),
    _BASE,
])
WAYPOINT_TRANSITIONS2 = pa.schema([
    _MAP,
    f("prev", pa.int32(), nullable=False, doc="the waypoint before src"),
    f("src", pa.int32(), nullable=False),
    f("dst", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(next | previous, current), backed off to P(next | current)"),
])
TRANSITIONS = pa.schema([
    _MAP,
    f("state", pa.int32(), nullable=False),
    f("next_state", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(s' | s), eq. 2 of the 2005 paper, backed off to a kernel "
                                "over the state prototypes' positions"),
    _BASE,
])
SMOOTHING = pa.schema([
    _MAP,
    f("table", pa.string(), nullable=False),
    f("method", pa.string(), doc="dirichlet | witten_bell"),
    f("alpha", pa.float64(), doc="Dirichlet concentration, fitted or fixed; null for Witten-Bell"),
    f("loo_nll", pa.float64(), unit="bits",
      doc="leave-one-demo-out (one-segment-out for a one-demo map) NLL per event at alpha"),
    f("reach", pa.float64(), unit="qu", doc="kernel support radius (transition tables)"),
    f("tau", pa.float64(), unit="qu", doc="kernel length scale, maximum likelihood"),
])

FORWARD = pa.schema([
    _MAP,
    f("state", pa.int32(), nullable=False),
    f("primitive", pa.int32(), nullable=False),
    f("next_state", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(s' | s, a), s' the next different state, backed off to P(s' | s)"),
])

ACTION_GIVEN_STATE = pa.schema([
    _MAP,
    f("state", pa.int32(), nullable=False),
    f("primitive", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(a | s), backed off to P(a)"),
])

ACTION_GIVEN_PREV = pa.schema([
    _MAP,
    f("prev_primitive", pa.int32(), nullable=False),
    f("primitive", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(a_t | a_t-1), backed off to P(a)"),
])

ACTION_PRIOR = pa.schema([
    _MAP,
    f("primitive", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(a), backed off to uniform over the primitives"),
])

TABLES = {
    "nodes": NODES,
    "edges": EDGES,
    "distances": DISTANCES,
    "patterns": PATTERNS,
    "waypoint_transitions": WAYPOINT_TRANSITIONS,
    "waypoint_transitions2": WAYPOINT_TRANSITIONS2,
    "transitions": TRANSITIONS,
    "forward": FORWARD,
    "action_given_state": ACTION_GIVEN_STATE,
    "action_given_prev": ACTION_GIVEN_PREV,
    "action_prior": ACTION_PRIOR,
    "smoothing": SMOOTHING,
}
