"""The ``graph`` stage: clustered trajectories -> the papers' graphs and tables.

Outputs, each with its ``map`` (schemas in ``schemas/graph.py``):

* ``nodes``, ``edges``, ``distances``: the waypoint map of the 2004 paper
  (section 2.1): an edge i -> j only where a player moved from node i to node j
  in consecutive frames of one segment, its Euclidean length, and the
  all-pairs shortest directed path lengths (matrix D);
* ``patterns``: movement patterns (2004, section 2.2), the waypoint sequence
  from entering a situation prototype until it changes, repeats collapsed;
* ``transitions``, ``forward``, ``action_given_state``, ``action_given_prev``,
  ``action_prior``: the 2005 paper's probability tables (see ``tables_prob``).

Pure entry points for refitting on a split: ``build_tables(assignments,
waypoints, params)`` and the builders ``build_patterns``, ``build_nodes``,
``build_distances``, ``distance_matrix`` here and in ``stages.tables_prob``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl
import pyarrow as pa
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from pipeline.stage import Stage
from schemas import graph as schema

from .tables_prob import (
    FORWARD_MODES,
    with_xyz,
    build_action_given_prev,
    build_action_given_state,
    build_action_prior,
    build_edges,
    build_forward,
    build_transitions,
    ordered,
)

MIN_LENGTH = 1e-3  # qu; csgraph drops explicit zeros, so coincident prototypes keep an edge


@dataclass(frozen=True)
class Params:
    """``alpha``: additive smoothing of the 2005 conditionals (0 = raw frequencies).
    On the duel demo (last 30% of frames held out) 0.1 gave the best eq. 4
    log-likelihood of the observed primitive (-4.5 vs -5.0 at 0.01 and 1.0, -16 at
    0) at the same top-1 (0.16). ``forward_mode``:
    ``change`` (next different state) or ``frame`` (next frame's state).
    ``distances``: write the all-pairs table (n^2 rows per map)."""

    alpha: float = 0.1
    forward_mode: str = "change"
    distances: bool = True

    def __post_init__(self) -> None:
        if self.alpha < 0:
            raise ValueError("alpha must be >= 0")
        if self.forward_mode not in FORWARD_MODES:
            raise ValueError(f"forward_mode must be one of {FORWARD_MODES}")


def distance_matrix(src: np.ndarray, dst: np.ndarray, length: np.ndarray, n: int) -> np.ndarray:
    """All-pairs shortest directed path lengths (Dijkstra); inf where unreachable."""
    w = np.maximum(np.asarray(length, dtype=np.float64), MIN_LENGTH)
    g = csr_matrix((w, (np.asarray(src), np.asarray(dst))), shape=(n, n))
    return shortest_path(g, method="D", directed=True)


def build_nodes(assignments: pa.Table, waypoints: pa.Table, edges: pa.Table) -> pa.Table:
    """Waypoint prototypes with their visit count and observed out-degree."""
    wp = with_xyz(waypoints).select("map", "waypoint", "x", "y", "z")
    visits = (pl.from_arrow(assignments).filter(pl.col("waypoint").is_not_null())
              .group_by("map", "waypoint").agg(pl.len().cast(pl.Int64).alias("visits")))
    deg = (pl.from_arrow(edges).group_by("map", pl.col("src").alias("waypoint"))
           .agg(pl.len().cast(pl.Int32).alias("out_degree")))
    wp = wp.cast({"waypoint": pl.Int32})
    out = (wp.join(visits.cast({"waypoint": pl.Int32}), on=["map", "waypoint"], how="left")
             .join(deg.cast({"waypoint": pl.Int32}), on=["map", "waypoint"], how="left")
             .with_columns(pl.col("visits").fill_null(0), pl.col("out_degree").fill_null(0)))
    return out.sort("map", "waypoint").to_arrow()


def build_distances(edges: pa.Table, nodes: pa.Table) -> pa.Table:
    """Long table of the finite off-diagonal entries of D, per map."""
    e, nd = pl.from_arrow(edges), pl.from_arrow(nodes)
    parts = []
    for (m,), sub in e.group_by("map", maintain_order=True):
        ids = nd.filter(pl.col("map") == m)["waypoint"]
        n = int(max(ids.max() if len(ids) else -1, sub["src"].max(), sub["dst"].max())) + 1
        d = distance_matrix(sub["src"].to_numpy(), sub["dst"].to_numpy(),
                            sub["length"].fill_null(MIN_LENGTH).to_numpy(), n)
        i, j = np.nonzero(np.isfinite(d) & ~np.eye(n, dtype=bool))
        parts.append(pa.table({"map": pa.array([m] * len(i), pa.string()),
                               "src": i.astype(np.int32), "dst": j.astype(np.int32),
                               "distance": d[i, j]}))
    return pa.concat_tables(parts) if parts else schema.DISTANCES.empty_table()


def build_patterns(assignments: pa.Table | pl.DataFrame) -> pa.Table:
    """Movement patterns: per segment, maximal runs of one situation, as waypoint lists.

    A run ends when the situation changes (``ends_in_change``; mostly an item
    pickup) or the segment ends. Consecutive repeats of a waypoint are one step.
    """
    df = ordered(assignments).filter(pl.col("waypoint").is_not_null()
                                     & pl.col("situation").is_not_null())
    new = (~pl.col("cont")) | (pl.col("situation") != pl.col("situation").shift(1)).fill_null(True)
    df = df.with_columns(_new=new)
    df = df.with_columns(
        _pid=pl.col("_new").cum_sum(),
        _chg=(pl.col("cont").shift(-1) & pl.col("_new").shift(-1)).fill_null(False),
        _keep=pl.col("_new") | (pl.col("waypoint") != pl.col("waypoint").shift(1)).fill_null(True))
    ends = df.group_by("_pid").agg(pl.col("_chg").last().alias("ends_in_change"))
    out = (df.filter("_keep").join(ends, on="_pid", how="left")
             .with_columns(pattern=(pl.col("_pid").rank("dense").over("map") - 1).cast(pl.Int32),
                           step=(pl.int_range(pl.len()).over("_pid")).cast(pl.Int32)))
    cols = [c for c in schema.PATTERNS.names]
    return out.select(cols).sort("map", "pattern", "step").to_arrow()


def build_tables(assignments: pa.Table, waypoints: pa.Table, params: Params = Params(),
                 n_primitives: int | None = None) -> dict[str, pa.Table]:
    """Every graph table from in-memory cluster tables (used by ``run`` and ``evaluate``)."""
    edges = build_edges(assignments, waypoints)
    nodes = build_nodes(assignments, waypoints, edges)
    transitions = build_transitions(assignments)
    a = params.alpha
    out = {
        "nodes": nodes,
        "edges": edges,
        "distances": build_distances(edges, nodes) if params.distances
        else schema.DISTANCES.empty_table(),
        "patterns": build_patterns(assignments),
        "transitions": transitions,
        "forward": build_forward(assignments, transitions, a, params.forward_mode),
        "action_given_state": build_action_given_state(assignments, a, n_primitives),
        "action_given_prev": build_action_given_prev(assignments, a, n_primitives),
        "action_prior": build_action_prior(assignments, a, n_primitives),
    }
    return out


ASSIGNMENT_COLUMNS = ["demo_id", "client", "frame", "map", "segment", "waypoint",
                      "situation", "state", "primitive"]


def run(ctx, params: Params) -> dict[str, pa.Table]:
    assignments = ctx.table("cluster", "assignments")
    keep = [c for c in ASSIGNMENT_COLUMNS if c in assignments.column_names]
    if "segment" not in keep:
        ctx.warn("graph: assignments has no `segment`; one trajectory per (demo, client)")
    assignments = assignments.select(keep)
    waypoints = ctx.table("cluster", "waypoints")
    try:  # the k of k-means, so smoothing also covers primitives unseen on this map
        n_prim = ctx.table("extract", "primitives", columns=["primitive"]).num_rows
    except Exception:  # noqa: BLE001 - without it, the largest observed id + 1
        n_prim = None
    out = build_tables(assignments, waypoints, params, n_prim)
    maps = set(pl.from_arrow(assignments)["map"].drop_nulls().unique().to_list())
    with_edges = set(out["edges"].column("map").to_pylist())
    for m in sorted(maps - with_edges):
        ctx.warn(f"graph: map {m} has no observed waypoint moves; no edges, no field")
    return out


STAGE = Stage(name="graph", version="1", params=Params, outputs=schema.TABLES,
              upstream=("cluster", "extract"), run=run, view_reads=("world",),
              doc="waypoint graph, movement patterns and the 2005 probability tables")
