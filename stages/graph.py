"""The ``graph`` stage: clustered trajectories -> the papers' graphs and tables.

Outputs, each with its ``map`` (schemas in ``schemas/graph.py``):

* ``nodes``, ``edges``, ``distances``: the waypoint map of the 2004 paper
  (section 2.1): an edge i -> j only where a player moved from node i to node j
  in consecutive frames of one segment, its Euclidean length, and the
  all-pairs shortest directed path lengths (matrix D);
* ``patterns``: movement patterns (2004, section 2.2), the waypoint sequence
  from entering a situation prototype until it changes, repeats collapsed;
* ``waypoint_transitions`` (and ``waypoint_transitions2``, second order): the
  next-waypoint model, counts backed off to a geometric kernel;
* ``transitions``, ``forward``, ``action_given_state``, ``action_given_prev``,
  ``action_prior``: the 2005 paper's probability tables, each backed off to the
  level below; ``smoothing``: how much, per map and table.

Only living players' frames count.

The builders live in ``stages.learn`` (``graph_tables.build_tables``), where
the evaluate stage's refits call them too.

Cost: O(N log N) in frames (sorts and group-bys of the trajectories); the
tables grow with the prototypes and the kernels' supports, not with N, except
``patterns`` (one row per waypoint visit). ``distances`` is waypoints^2.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import polars as pl
import pyarrow as pa

from pipeline.stage import Stage
from schemas import graph as schema

from .learn.graph_tables import build_tables
from .learn.tables_prob import Smoothing

ASSIGNMENT_COLUMNS = ["demo_id", "client", "frame", "map", "segment", "alive", "waypoint",
                      "situation", "state", "primitive"]


@dataclass(frozen=True)
class Params:
    """``smoothing``: how counts back off to the level below (``dirichlet`` or
    ``witten_bell``, see ``stages/learn/smoothing.py``); ``alpha``: the Dirichlet
    concentration of every table, or 0 (the default) to choose it per map and
    table by leave-one-demo-out on the training demos, from a log grid
    0.01 ... 1000 (the choice is in the ``smoothing`` table and the manifest);
    ``distances``: write the all-pairs table (n^2 rows per map)."""

    smoothing: Literal["dirichlet", "witten_bell"] = "dirichlet"
    alpha: float = 0.0
    distances: bool = True

    def __post_init__(self) -> None:
        if self.alpha < 0:
            raise ValueError("alpha must be >= 0")

    def smoother(self) -> Smoothing:
        return Smoothing(self.smoothing, self.alpha)


def run(ctx, params: Params) -> dict[str, pa.Table]:
    assignments = ctx.table("cluster", "assignments", columns=ASSIGNMENT_COLUMNS)
    n_prim = ctx.table("extract", "primitives", columns=["primitive"]).num_rows
    out = build_tables(assignments, ctx.table("cluster", "waypoints"), ctx.table("cluster", "states"),
                       smoothing=params.smoother(), distances=params.distances,
                       n_primitives=n_prim)
    for row in out["smoothing"].to_pylist():
        ctx.record(f"smoothing.{row['map']}.{row['table']}",
                   {k: row[k] for k in ("method", "alpha", "loo_nll", "reach", "tau")})
    maps = set(pl.from_arrow(assignments)["map"].drop_nulls().unique().to_list())
    with_edges = set(out["edges"].column("map").to_pylist())
    for m in sorted(maps - with_edges):
        ctx.warn(f"graph: map {m} has no observed waypoint moves; no edges, no field")
    return out


STAGE = Stage(name="graph", version="4",  # 4: row-order kernel sums, minutes for 2-demo maps; 3: tables in key order; 2: backoff
              params=Params, outputs=schema.TABLES,
              upstream=("cluster", "extract"), run=run, view_reads=("world",),
              doc="waypoint graph, movement patterns and the 2005 probability tables")
