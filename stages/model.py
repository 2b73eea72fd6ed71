"""The ``model`` stage: graph tables -> the two controllers, as loadable artifacts.

Per map it fits the 2004 potential field (``stages.learn.potential_field``) and the
2005 Bayesian policy (``stages.learn.bayes_policy``) with ``stages.learn.controllers``
and writes each map's artifact (``stages.learn.artifact``: ``<map>/model.json``,
``<map>/arrays.npz``) in its version folder; readers load it from there.
Tables: ``models`` (one row per map), ``forces`` and ``goal_reach`` (schemas/model.py).

Beside them each artifact carries the map's next-waypoint models, ``ppm`` and ``bc``
(``stages.learn.next_waypoint``), fitted on all the map's demos by the evaluate
stage's own fit path (``stages.evaluation.next_move.fit_next_waypoint``: the
same steps, kernel, item spots and seed as a fold's, on every demo). The model
stage runs before evaluate, so it exports both; evaluate's ``report.md`` names
the one it recommends per map (the lowest held-out bits) and why. ``bc``'s
features read the situation (extract ``states``), the pickups (ingest
``events``) and the item spots (world ``items`` where the map file was read,
else the demos' pickups): hence ``world`` upstream.

Maps are fitted in parallel through ``ctx.map``, each worker reading its own
map's rows (``ctx.ref``). Cost: linear in the graph tables (which do not grow
with frames) plus, per situation with m pattern nodes, O(m^3 + n_iter m^2) for
the field; ``goal_reach`` runs at most ``goal_max_patterns``; ``eq4_weights =
"fit"`` adds three policy-table builds, O(N log N) in frames. The next-waypoint
models are not bounded so: their steps are every waypoint change of the map's N
assignments (a sort, O(N log N)), ppm counts all of them on 5 inner folds x 4
orders (group-bys linear in the changes), and bc fits on a seeded sample of
``MAX_BC_STEPS`` choices; the stage also reads all of ingest ``events`` (for the
pickups) and the world tables once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline.stage import Stage
from schemas import model as schema

from .evaluation import fold as F
from .evaluation import move_features as MF
from .evaluation.next_move import fit_next_waypoint
from .evaluation.sources import map_sources
from .learn import eq4
from .learn.artifact import MODEL_JSON
from .learn.controllers import FitParams, fit_map, goal_reach
from .learn.graph_tables import build_tables, coordinates, living, policy_from
from .learn.next_waypoint import NextWaypoint
from .learn.potential_field import PotentialField

GRAPH_TABLES = ("nodes", "edges", "patterns", "transitions", "forward", "action_given_state",
                "action_given_prev", "action_prior")

Params = FitParams  # the stage's parameters are the fit's (same fields, same keys)


def fitted_weights(job: MapJob, states: pl.DataFrame) -> tuple[tuple, dict]:
    """Eq. 4 weights of one map: the paper's, or fitted on an inner split of its demos."""
    if job.params.eq4_weights == "paper":
        return eq4.PAPER, {"weights": list(eq4.PAPER), "fitted": False, "reason": "paper"}
    m, k = job.map, job.n_primitives
    rows = living(pl.from_arrow(job.refs["assignments"].read(where={"map": m})))
    wp = pl.from_arrow(job.refs["waypoints"].read(where={"map": m}))
    fitted = pl.from_arrow(job.refs["smoothing"].read(where={"map": m}))
    smoother = job.smoothing.frozen(fitted)  # the graph stage's alphas

    def build(train: pl.DataFrame):
        tables = build_tables(train, wp, states, smoothing=smoother, distances=False, n_primitives=k,
                              policy_only=True)
        return policy_from({n: pl.from_arrow(v) for n, v in tables.items()}, states,
                           n_primitives=k)

    w, info = eq4.fit_for_map(rows, build, job.params.seed)
    return tuple(w), info


@dataclass(frozen=True)
class MapJob:
    """One map's fit, as sent through ``ctx.map``: handles on the upstream tables
    (each worker reads its own map's rows), the stage's and graph's parameters."""

    map: str
    refs: dict
    params: Params
    smoothing: object
    n_primitives: int
    source: F.MapSource | None = None  # the map's rows for the next-waypoint models


def next_waypoint_of(job: MapJob) -> NextWaypoint | None:
    """The map's ``ppm`` and ``bc``, fitted as an evaluate fold fits them, on all its demos."""
    if job.source is None:
        return None
    m = job.map
    data = job.source.load(actions=False)
    wp = pl.from_arrow(job.refs["waypoints"].read(where={"map": m})).sort("waypoint")
    xyz = coordinates(wp, "waypoint")
    edges = pl.from_arrow(job.refs["edges"].read(where={"map": m}))
    ctx = MF.context(F.item_spots(data.assignments, data, xyz), edges, xyz, data.states, data.pickups)
    base = pl.from_arrow(job.refs["waypoint_transitions"].read(["src", "dst", "base"], where={"map": m}))
    fit = fit_next_waypoint(data.assignments, base, ctx, job.params.seed, ablation=False)
    return None if fit is None else fit[0]


def fit_job(job: MapJob) -> dict:
    """Fit, score and serialise one map's controllers (module-level: picklable)."""
    m, params = job.map, job.params
    sub = {k: pl.from_arrow(job.refs[k].read(where={"map": m})) for k in GRAPH_TABLES}
    st = pl.from_arrow(job.refs["states"].read(where={"map": m}))
    si = pl.from_arrow(job.refs["situations"].read(where={"map": m}))
    weights, fit_info = fitted_weights(job, st)
    model = fit_map(sub, st, si, params, m, weights, job.n_primitives)
    model.meta["eq4_fit"] = fit_info
    model.next_waypoint = nw = next_waypoint_of(job)
    nw_fact = (list(nw.models) if nw is not None else
               "skipped: no extract states / ingest events" if job.source is None else
               "skipped: no change of waypoint to learn from")
    gr = goal_reach(model.potential_field, sub["patterns"], params.goal_steps_factor,
                    params.goal_min_steps, params.goal_max_patterns, params.seed)
    share = float(np.mean(gr.column("reached").to_numpy())) if gr.num_rows else float("nan")
    ctrl = pl.from_arrow(gr.select(["control_reached"]))["control_reached"].drop_nulls()
    control = float(ctrl.mean()) if len(ctrl) else float("nan")
    demos = job.refs["assignments"].read(["demo_id"], where={"map": m})
    train = sorted(pl.from_arrow(demos)["demo_id"].unique().to_list())
    model.meta.update(goal_reach=share, goal_reach_patterns=gr.num_rows,
                      goal_reach_control=control, training_demos=train)
    summary = {k: model.meta[k] for k in schema.MODELS.names if k in model.meta}
    return {"map": m, "files": model.to_files(), "fit_info": fit_info, "goal_reach": gr,
            "summary": summary | {"artifact": f"{m}/{MODEL_JSON}"},
            "forces": _forces_table(m, model.potential_field), "next_waypoint": nw_fact}


def _forces_table(m: str, pf: PotentialField) -> pa.Table:
    s, w = np.nonzero((pf.desired_ != 0) | (pf.forces_ != 0))
    return pa.table({"map": pa.array([m] * len(s), pa.string()),
                     "situation": pf.situations_[s].astype(np.int32), "waypoint": w.astype(np.int32),
                     "desired": pf.desired_[s, w], "force": pf.forces_[s, w],
                     "potential": pf.potentials_[s, w]})


def _sources(ctx, maps: list[str]) -> dict[str, F.MapSource]:
    """Each map's rows, pickups and world tables, as the evaluate stage builds them (none
    without extract's states and ingest's events: no next-waypoint models then)."""
    if not all(ctx.has(s, t) for s, t in (("ingest", "events"), ("extract", "states"),
                                          ("extract", "actions"))):
        return {}

    a = pl.from_arrow(ctx.table("cluster", "assignments", ["map", "demo_id"])).drop_nulls()
    demos = {m: set(d) for m, d in a.group_by("map").agg(pl.col("demo_id").unique()).iter_rows()
             if m in maps}
    return map_sources(ctx, demos, {m: 1 for m in demos})


def run(ctx, params: Params) -> dict[str, pa.Table]:
    maps = sorted(pl.from_arrow(ctx.table("graph", "edges", ["map"]))["map"].unique().to_list())
    fit = params.eq4_weights == "fit"  # the inner folds also read these
    sources = _sources(ctx, maps)  # the next-waypoint models' rows (none: not fitted)
    refs = {k: ctx.ref("graph", k) for k in (*GRAPH_TABLES,
                                            *(("waypoint_transitions",) if sources else ()),
                                            *(("smoothing",) if fit else ()))}
    refs.update({k: ctx.ref("cluster", k) for k in ("states", "situations", "assignments",
                                                    *(("waypoints",) if fit or sources else ()))})
    k = ctx.table("extract", "primitives", columns=["primitive"]).num_rows
    smoothing = ctx.params("graph").smoother() if fit else None
    summaries, forces, reach = [], [], []
    for r in ctx.map(fit_job, [MapJob(m, refs, params, smoothing, k, sources.get(m)) for m in maps]):
        m = r["map"]
        ctx.record(f"eq4_weights.{m}", r["fit_info"])
        ctx.record(f"next_waypoint.{m}", r["next_waypoint"])  # its models, or why none
        for name, data in r["files"].items():
            ctx.write_file(f"{m}/{name}", data)
        if r["goal_reach"].num_rows == 0:
            ctx.warn(f"model: map {m} has no movement pattern with start != goal")
        summaries.append(r["summary"])
        forces.append(r["forces"])
        reach.append(r["goal_reach"])
    if not summaries:
        ctx.warn("model: no map has waypoint edges; nothing to fit")
        return {k: s.empty_table() for k, s in schema.TABLES.items()}
    return {"models": pa.Table.from_pylist(summaries),
            "forces": pa.concat_tables(forces),
            "goal_reach": pa.concat_tables([schema.GOAL_REACH.empty_table().cast(schema.GOAL_REACH)]
                                           + [r.cast(schema.GOAL_REACH) for r in reach])}


STAGE = Stage(name="model", version="9",  # 9: bc's item walks skip the spots the player emptied itself (availability), artifact format 3, ppm's discounts by the analytic gradient; 8: next_waypoint saves ppm's count tables, not every move; 7: next_waypoint (ppm, bc) in the artifact, world upstream; 6: the trail weighs as the field around the agent, nodes one edge apart at least; 5: eq. 4 inner folds fall back to segments; 4: graph alphas reused
              params=Params, outputs=schema.TABLES,
              upstream=("cluster", "graph", "world"), run=run,
              files={"models": "*/model.json", "arrays": "*/arrays.npz"}, view_reads=("world",),
              doc="potential-field controller (2004) and Bayesian policy (2005) per map")
