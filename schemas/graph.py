"""Tables of the ``graph`` stage: waypoint graph, state graph, probability tables.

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

TRANSITIONS = pa.schema([
    _MAP,
    f("state", pa.int32(), nullable=False),
    f("next_state", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(s' | s), eq. 2 of the 2005 paper"),
])

FORWARD = pa.schema([
    _MAP,
    f("state", pa.int32(), nullable=False),
    f("primitive", pa.int32(), nullable=False),
    f("next_state", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(s' | s, a), smoothed over the successors of s"),
])

ACTION_GIVEN_STATE = pa.schema([
    _MAP,
    f("state", pa.int32(), nullable=False),
    f("primitive", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(a | s)"),
])

ACTION_GIVEN_PREV = pa.schema([
    _MAP,
    f("prev_primitive", pa.int32(), nullable=False),
    f("primitive", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(a_t | a_t-1)"),
])

ACTION_PRIOR = pa.schema([
    _MAP,
    f("primitive", pa.int32(), nullable=False),
    _COUNT,
    f("prob", pa.float64(), doc="P(a)"),
])

TABLES = {
    "nodes": NODES,
    "edges": EDGES,
    "distances": DISTANCES,
    "patterns": PATTERNS,
    "transitions": TRANSITIONS,
    "forward": FORWARD,
    "action_given_state": ACTION_GIVEN_STATE,
    "action_given_prev": ACTION_GIVEN_PREV,
    "action_prior": ACTION_PRIOR,
}
