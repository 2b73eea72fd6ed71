"""The ``model`` stage: graph tables -> the two controllers, as loadable artifacts.

Per map it fits the 2004 potential field (``stages.learn.potential_field``) and the
2005 Bayesian policy (``stages.learn.bayes_policy``) and writes, in its version folder::

    <map>/model.json   format, map, parameters, training demos, figures
    <map>/arrays.npz   the fitted arrays of both controllers

Loading needs neither the warehouse nor polars tables::

    >>> from stages.model import load                          # doctest: +SKIP
    >>> m = load("warehouse/model/<version>/q2rdm2")            # doctest: +SKIP
    >>> m.policy.decide(state=12, prev_action=3)                # doctest: +SKIP
    Decision(state=12, next_state=40, primitive=17, fallback=False)
    >>> m.potential_field.step(node=100, situation=2)           # doctest: +SKIP
    Step(node=101, flag='')

In memory (e.g. ``evaluate`` refitting on a training split):
``fit_map(tables, states=None, situations=None, params=Params(), map_name="")``
with ``tables`` the graph tables of one map, and ``goal_reach(field, patterns)``.
Tables: ``models`` (one row per map), ``forces`` and ``goal_reach`` (schemas/model.py).

Maps are fitted in parallel through ``ctx.map``, each worker reading its own
map's rows (``ctx.ref``). Cost: linear in the graph tables (which do not grow
with frames) plus, per situation with m pattern nodes, O(m^3 + n_iter m^2) for
the field; ``goal_reach`` runs at most ``goal_max_patterns``; ``eq4_weights =
"fit"`` adds three policy-table builds, O(N log N) in frames.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline.stage import Stage
from schemas import model as schema

from .learn import eq4
from .learn.bayes_policy import BayesPolicy
from .learn.frames import frame
from .learn.graph_tables import build_tables, living, policy_from
from .learn.potential_field import FieldParams, PotentialField

FORMAT_VERSION = 1
MODEL_JSON, ARRAYS_NPZ = "model.json", "arrays.npz"
GRAPH_TABLES = ("nodes", "edges", "patterns", "transitions", "forward", "action_given_state",
                "action_given_prev", "action_prior")


@dataclass(frozen=True)
class Params:
    """Policy selection and seed, the field's eq. 1-4 parameters (``FieldParams``),
    the goal-reach budget: ``goal_steps_factor`` x pattern length moves, at
    least ``goal_min_steps``, on a seeded sample of at most ``goal_max_patterns``
    patterns (the figure's cost stays bounded on any corpus); ``eq4_weights``:
    ``paper`` (every factor of eq. 4 weighs 1) or ``fit`` (log-linear weights
    fitted on an inner split of the map's demos, ``stages/learn/eq4.py``)."""

    selection: Literal["map", "roulette"] = "map"
    seed: int = 0
    self_distance: float = FieldParams.self_distance
    n_iter: int = FieldParams.n_iter
    learning_rate: float = FieldParams.learning_rate
    final_rate: float = FieldParams.final_rate
    deposit: float = FieldParams.deposit
    deposit_interval: int = FieldParams.deposit_interval
    evaporation: float = FieldParams.evaporation
    diffusion: float = FieldParams.diffusion
    goal_steps_factor: float = 3.0
    goal_min_steps: int = 20
    goal_max_patterns: int = 500
    eq4_weights: Literal["paper", "fit"] = "paper"

    def field_params(self) -> FieldParams:
        names = {f.name for f in dataclasses.fields(FieldParams)}
        return FieldParams(**{k: v for k, v in dataclasses.asdict(self).items() if k in names})


@dataclass
class Model:
    """A fitted map model: ``policy`` (2005), ``potential_field`` (2004), ``meta``."""

    policy: BayesPolicy
    potential_field: PotentialField
    meta: dict = field(default_factory=dict)

    def to_files(self) -> dict[str, bytes]:
        """{file name: bytes} of the artifact folder."""
        buf = io.BytesIO()
        np.savez_compressed(buf, **self.policy.to_arrays(), **self.potential_field.to_arrays())
        meta = {**self.meta, "format_version": FORMAT_VERSION, "arrays": ARRAYS_NPZ,
                "policy": self.policy.to_meta(), "potential_field": self.potential_field.to_meta()}
        return {MODEL_JSON: json.dumps(meta, indent=2, sort_keys=True).encode(),
                ARRAYS_NPZ: buf.getvalue()}

    def save(self, folder: str | Path) -> Path:
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in self.to_files().items():
            (folder / name).write_bytes(data)
        return folder / MODEL_JSON


def load(path: str | Path) -> Model:
    """Load a model from its folder or its ``model.json`` (no warehouse needed)."""
    path = Path(path)
    if path.is_dir():
        path = path / MODEL_JSON
    meta = json.loads(path.read_text())
    if meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path}: model format {meta.get('format_version')}, "
                         f"this code reads {FORMAT_VERSION}")
    with np.load(path.parent / meta["arrays"]) as z:
        arrays = {k: z[k] for k in z.files}
    return Model(BayesPolicy.from_arrays(arrays, meta["policy"]),
                 PotentialField.from_arrays(arrays, meta["potential_field"]), meta)


def goal_reach(pf: PotentialField, patterns: pa.Table | pl.DataFrame,
               factor: float = 3.0, min_steps: int = 20, max_patterns: int = 0,
               seed: int = 0) -> pa.Table:
    """Start the field agent at each pattern's first node; does it reach the last?

    Only patterns whose start and goal differ are tried, at most ``max_patterns``
    of them (a seeded sample; 0 = all). The budget is
    ``max(min_steps, ceil(factor * length))`` moves: the observed player needed
    ``length - 1``, so a factor of 3 allows detours but not an aimless walk.
    ``control_reached`` repeats the run in another situation's field (the
    previous pattern's, when it differs): a field that carries the goal must
    beat it, a map where every walk ends at the goal anyway would not.
    """
    p = frame(patterns)
    per = (p.sort("pattern", "step").group_by("pattern", maintain_order=True)
            .agg(pl.col("map").first(), pl.col("situation").first(),
                 pl.col("waypoint").first().alias("start"), pl.col("waypoint").last().alias("goal"),
                 pl.len().alias("length"), pl.col("ends_in_change").first()))
    per = per.filter(pl.col("start") != pl.col("goal"))
    if max_patterns and per.height > max_patterns:
        per = per.sample(max_patterns, seed=seed).sort("pattern")
    # control: the same start and goal in the field of the previous pattern's situation
    other = np.roll(per["situation"].to_numpy(), 1)
    rows = []
    for r, o in zip(per.iter_rows(named=True), other):  # one run per pattern, not per frame
        budget = max(min_steps, math.ceil(factor * r["length"]))
        ok, path = pf.run_to_goal(r["start"], r["situation"], r["goal"], budget)
        ctrl = None if o == r["situation"] else pf.run_to_goal(r["start"], int(o), r["goal"],
                                                               budget)[0]
        rows.append({**r, "steps": len(path) - 1, "max_steps": budget, "reached": ok,
                     "control_reached": ctrl})
    cols = schema.GOAL_REACH.names
    if not rows:
        return schema.GOAL_REACH.empty_table()
    return pa.Table.from_pylist([{c: row[c] for c in cols} for row in rows])


def fit_map(tables: dict[str, pa.Table | pl.DataFrame], states=None, situations=None,
            params: Params = Params(), map_name: str = "",
            eq4_weights=eq4.PAPER, n_primitives: int | None = None) -> Model:
    """Fit both controllers from one map's graph tables (and optional prototypes)."""
    t = {k: frame(v) for k, v in tables.items()}
    pf = PotentialField(params.field_params()).fit(t["edges"], t["nodes"], t["patterns"],
                                                    situations)
    policy = policy_from(t, states, selection=params.selection, seed=params.seed,
                         n_primitives=n_primitives, eq4_weights=eq4_weights)
    meta = {"map": map_name, "params": dataclasses.asdict(params),
            "n_waypoints": int(len(pf.indptr_) - 1), "n_edges": int(len(pf.indices_)),
            "n_situations": int(len(pf.situations_)),
            "n_patterns": int(t["patterns"]["pattern"].n_unique()) if len(t["patterns"]) else 0,
            "n_states": int(policy.n_states_), "n_state_edges": int(len(policy.edge_src_)),
            "n_primitives": int(policy.n_primitives_),
            "eq4_weights": [float(w) for w in policy.eq4_weights_],
            "fit_error": float(pf.fit_error_.sum())}
    return Model(policy, pf, meta)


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


def fit_job(job: MapJob) -> dict:
    """Fit, score and serialise one map's controllers (module-level: picklable)."""
    m, params = job.map, job.params
    sub = {k: pl.from_arrow(job.refs[k].read(where={"map": m})) for k in GRAPH_TABLES}
    st = pl.from_arrow(job.refs["states"].read(where={"map": m}))
    si = pl.from_arrow(job.refs["situations"].read(where={"map": m}))
    weights, fit_info = fitted_weights(job, st)
    model = fit_map(sub, st, si, params, m, weights, job.n_primitives)
    model.meta["eq4_fit"] = fit_info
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
            "forces": _forces_table(m, model.potential_field)}


def _forces_table(m: str, pf: PotentialField) -> pa.Table:
    s, w = np.nonzero((pf.desired_ != 0) | (pf.forces_ != 0))
    return pa.table({"map": pa.array([m] * len(s), pa.string()),
                     "situation": pf.situations_[s].astype(np.int32), "waypoint": w.astype(np.int32),
                     "desired": pf.desired_[s, w], "force": pf.forces_[s, w],
                     "potential": pf.potentials_[s, w]})


def run(ctx, params: Params) -> dict[str, pa.Table]:
    maps = sorted(pl.from_arrow(ctx.table("graph", "edges", ["map"]))["map"].unique().to_list())
    fit = params.eq4_weights == "fit"  # the inner folds also read these
    refs = {k: ctx.ref("graph", k) for k in (*GRAPH_TABLES, *(("smoothing",) if fit else ()))}
    refs.update({k: ctx.ref("cluster", k) for k in ("states", "situations", "assignments",
                                                    *(("waypoints",) if fit else ()))})
    k = ctx.table("extract", "primitives", columns=["primitive"]).num_rows
    smoothing = ctx.params("graph").smoother() if fit else None
    summaries, forces, reach = [], [], []
    for r in ctx.map(fit_job, [MapJob(m, refs, params, smoothing, k) for m in maps]):
        m = r["map"]
        ctx.record(f"eq4_weights.{m}", r["fit_info"])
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


STAGE = Stage(name="model", version="5",  # 5: eq. 4 inner folds fall back to segments; 4: graph alphas reused
              params=Params, outputs=schema.TABLES,
              upstream=("cluster", "graph"), run=run,
              files={"models": "*/model.json", "arrays": "*/arrays.npz"}, view_reads=("world",),
              doc="potential-field controller (2004) and Bayesian policy (2005) per map")
