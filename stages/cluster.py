"""The ``cluster`` stage: Neural Gas waypoints, situations and states per map.

Positions on different maps are unrelated, so every map is clustered on its
own (maps run in parallel through ``ctx.map``), with :class:`BatchNeuralGas`
(see :mod:`stages.learn.neural_gas` for its parameters and defaults):

* ``waypoints`` from the positions (x, y, z) of all valid frames: the waypoint
  map of Thurau et al. 2004;
* ``situations`` from the situation variables of the 2004 paper: health and
  armor (each divided by ``situation_scale`` = 100, so 100 points weigh like
  one item) and one 0/1 dimension per item seen in the map's inventories;
* ``states`` from the 5-d state of the 2005 paper (x, y, z, has_weapon, armor),
  z-scored per dimension except that x, y, z share one scale so distances stay
  isotropic; ``states`` = 200 (the paper used 150-250).

Waypoint count
--------------
``waypoints = 0`` (the default) picks the count from the map and the data:
``clip(min(cells, ceil(n / points_per_waypoint)), min_waypoints, max_waypoints)``
where ``cells`` is the number of distinct ``waypoint_cell_qu`` (64 qu) cubes the
players visited -- the explored extent of the map, so a larger map gets more
waypoints -- and ``n / points_per_waypoint`` (17, the 2004 paper's 19,000
positions for 1,100 prototypes) keeps enough data behind each prototype. The
bounds are the 2005 paper's 50 for small worlds and the 2004 paper's 1,100.
Any count is finally capped by the number of distinct rows.

Prototypes are fitted on the frames of living players (``alive``: pm_type
normal), where a human actually stood; frames of dead or spectating players are
then assigned to their nearest prototype like all others, and flagged
(``assignments.alive``). Each fit sees at most ``max_fit_rows`` training rows
(a seeded sample; 200k by default: the 2004 paper fit 1,100 prototypes to
19,000 positions); the quantization error of the fit and over all rows is in
the manifest (``facts``), so the cost of the sample is visible. ``wins`` counts the
fitted frames. Degenerate input never stops the stage: rows with NaN are left unassigned,
too few distinct rows shrink the prototype count, an empty map gets no
prototypes; each case is reported through ``ctx.warn``. ``assignments`` maps
every valid frame to its prototypes and primitive; ``history.json`` holds the
quantization error per Neural Gas epoch (rows ``map, kind, epoch, lambda,
quantization_error``) for the recording.

Cost: the fits are bounded (at most ``max_fit_rows`` rows each, whatever the
corpus); assigning every frame is O(N log K) for positions (a k-d tree) and
O(N K) for the 5-20-dimensional spaces (K = 100-200), in chunks: linear in N,
with no N x K matrix.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import polars as pl
import pyarrow as pa

from pipeline.stage import Stage
from schemas.cluster import ASSIGNMENTS, TABLES

from .learn.prototypes import KINDS, MapSpaces, fit_job, map_jobs, prototype_tables


FRAME_KEY = ["demo_id", "client", "frame"]


@dataclass(frozen=True)
class Params:
    waypoints: int = 0               # 0 = auto from map extent and data
    waypoint_cell_qu: float = 64.0
    points_per_waypoint: int = 17
    min_waypoints: int = 50
    max_waypoints: int = 1100
    situations: int = 100
    situation_scale: float = 100.0
    states: int = 200
    ng_max_iter: int = 10
    ng_lambda_initial: float = 1.0
    max_fit_rows: int = 200_000
    seed: int = 0


def _jobs(states: pl.DataFrame, p: Params) -> tuple[list, dict[str, MapSpaces]]:
    jobs, spaces = [], {}
    for (map_name,), st in states.group_by(["map"], maintain_order=True):
        map_jobs_, spaces[map_name] = map_jobs(map_name, st, p)
        jobs += map_jobs_
    return jobs, spaces


def run(ctx, params: Params) -> dict[str, pa.Table]:
    states = pl.from_arrow(ctx.table("extract", "states")).sort(FRAME_KEY)
    prim = pl.from_arrow(ctx.table("extract", "actions", columns=[*FRAME_KEY, "primitive"]))
    if states["map"].null_count():
        ctx.warn(f"cluster: {states['map'].null_count()} frames without a map name clustered as map ''")
        states = states.with_columns(pl.col("map").fill_null(""))
    jobs, spaces = _jobs(states, params)
    results = list(ctx.map(fit_job, jobs))
    history = []
    for r in results:
        for msg in r.warnings:
            ctx.warn(msg)
        history += [{"map": r.map, "kind": r.kind, "epoch": h["epoch"], "lambda": h.get("lambda"),
                     "quantization_error": h["quantization_error"]} for h in r.history]
        if r.fit_rows:
            ctx.record(f"fit.{r.map}.{r.kind}", {
                "fit_rows": r.fit_rows, "train_rows": r.train_rows,
                "quantization_error_fit": r.quantization_error,
                "quantization_error_all": r.qe_all})
    ctx.write_file("history.json", json.dumps(history))
    labels = {(r.map, r.kind): r.labels for r in results}
    parts = []
    for m, info in spaces.items():
        parts.append(info.rows.select([*FRAME_KEY, "map", "time_s", "segment", "x", "y", "z",
                                       pl.col("alive").fill_null(True)]).with_columns(
            [pl.Series(k, labels[(m, k)], pl.Int64).replace(-1, None).cast(pl.Int32) for k in KINDS]))
    asg = (pl.concat(parts) if parts else pl.DataFrame(schema=pl.from_arrow(ASSIGNMENTS.empty_table()).schema))
    asg = asg.join(prim, on=FRAME_KEY, how="left").sort(FRAME_KEY)
    return {**prototype_tables(results, spaces),
            "assignments": asg.select(ASSIGNMENTS.names).to_arrow().cast(ASSIGNMENTS)}


STAGE = Stage(name="cluster", version="4",  # 4: positions assigned by k-d tree (3: living frames flagged)
              params=Params, outputs=TABLES, upstream=("extract",), run=run,
              files={"history": "history.json"}, view_reads=("world",),
              doc="Neural Gas waypoints, situations and 5-d states per map; frame assignments")
