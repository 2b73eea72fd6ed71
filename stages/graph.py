"""The ``graph`` stage: clustered trajectories -> the papers' graphs and tables.

Outputs, each with its ``map`` (schemas in ``schemas/graph.py``):

* ``nodes``, ``edges``, ``distances``: the waypoint map of the 2004 paper
  (section 2.1): an edge i -> j only where a player moved from node i to node j
  in consecutive frames of one segment, its Euclidean length, and the
  all-pairs shortest directed path lengths (matrix D);
* ``patterns``: movement patterns (2004, section 2.2), the waypoint sequence
  from entering a situation prototype until it changes, repeats collapsed;
* ``transitions``, ``forward``, ``action_given_state``, ``action_given_prev``,
  ``action_prior``: the 2005 paper's probability tables.

The builders live in ``stages.learn`` (``graph_tables.build_tables``), where
the evaluate stage's refits call them too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import polars as pl
import pyarrow as pa

from pipeline.stage import Stage
from schemas import graph as schema

from .learn.graph_tables import build_tables

ASSIGNMENT_COLUMNS = ["demo_id", "client", "frame", "map", "segment", "waypoint",
                      "situation", "state", "primitive"]


@dataclass(frozen=True)
class Params:
    """``alpha``: additive smoothing of the 2005 conditionals (0 = raw frequencies).
    On the duel demo (last 30% of frames held out) 0.1 gave the best eq. 4
    log-likelihood of the observed primitive (-4.5 vs -5.0 at 0.01 and 1.0, -16 at
    0) at the same top-1 (0.16). ``forward_mode``:
    ``change`` (next different state) or ``frame`` (next frame's state).
    ``distances``: write the all-pairs table (n^2 rows per map)."""

    alpha: float = 0.1
    forward_mode: Literal["change", "frame"] = "change"
    distances: bool = True

    def __post_init__(self) -> None:
        if self.alpha < 0:
            raise ValueError("alpha must be >= 0")


def run(ctx, params: Params) -> dict[str, pa.Table]:
    assignments = ctx.table("cluster", "assignments", columns=ASSIGNMENT_COLUMNS)
    waypoints = ctx.table("cluster", "waypoints")
    n_prim = ctx.table("extract", "primitives", columns=["primitive"]).num_rows
    out = build_tables(assignments, waypoints, alpha=params.alpha,
                       forward_mode=params.forward_mode, distances=params.distances,
                       n_primitives=n_prim)
    maps = set(pl.from_arrow(assignments)["map"].drop_nulls().unique().to_list())
    with_edges = set(out["edges"].column("map").to_pylist())
    for m in sorted(maps - with_edges):
        ctx.warn(f"graph: map {m} has no observed waypoint moves; no edges, no field")
    return out


STAGE = Stage(name="graph", version="1", params=Params, outputs=schema.TABLES,
              upstream=("cluster", "extract"), run=run, view_reads=("world",),
              doc="waypoint graph, movement patterns and the 2005 probability tables")
