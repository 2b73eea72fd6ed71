"""Every table of the graph stage from in-memory cluster tables, in one call.

The graph stage writes these; the evaluate stage rebuilds them on each fold's
training frames with the graph stage's own parameters.
"""

from __future__ import annotations

import pyarrow as pa

from schemas import graph as schema

from .tables_prob import (
    build_action_given_prev,
    build_action_given_state,
    build_action_prior,
    build_forward,
    build_transitions,
)
from .waypoint_graph import build_distances, build_edges, build_nodes, build_patterns


def build_tables(assignments: pa.Table, waypoints: pa.Table, *, alpha: float = 0.1,
                 forward_mode: str = "change", distances: bool = True,
                 n_primitives: int | None = None) -> dict[str, pa.Table]:
    """Waypoint graph, patterns and the 2005 tables; ``n_primitives`` is the k of the
    primitives' k-means, so smoothing also covers primitives unseen on this map."""
    edges = build_edges(assignments, waypoints)
    nodes = build_nodes(assignments, waypoints, edges)
    transitions = build_transitions(assignments)
    return {
        "nodes": nodes,
        "edges": edges,
        "distances": build_distances(edges, nodes) if distances else schema.DISTANCES.empty_table(),
        "patterns": build_patterns(assignments),
        "transitions": transitions,
        "forward": build_forward(assignments, transitions, alpha, forward_mode),
        "action_given_state": build_action_given_state(assignments, alpha, n_primitives),
        "action_given_prev": build_action_given_prev(assignments, alpha, n_primitives),
        "action_prior": build_action_prior(assignments, alpha, n_primitives),
    }
