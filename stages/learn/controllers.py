"""Fitting a map's two controllers in memory, and scoring the field on its patterns.

``fit_map(tables, states=None, situations=None, params=FitParams(), map_name="")``
with ``tables`` the graph tables of one map returns a :class:`~.artifact.Model`;
``goal_reach(field, patterns)`` asks whether the field walks each pattern's start
to its goal. The ``model`` stage runs both per map; ``evaluate`` and the benches
call them on their own tables. :class:`FitParams` is the stage's parameter set
(the stage re-uses it, so its keys are these fields).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import polars as pl
import pyarrow as pa

from schemas import model as schema

from . import eq4
from .artifact import Model
from .frames import frame
from .graph_tables import policy_from
from .potential_field import FieldParams, PotentialField


@dataclass(frozen=True)
class FitParams:
    """Policy selection and seed, the field's eq. 1-4 parameters (``FieldParams``),
    the goal-reach budget: ``goal_steps_factor`` x pattern length moves, at
    least ``goal_min_steps``, on a seeded sample of at most ``goal_max_patterns``
    patterns (the figure's cost stays bounded on any corpus); ``eq4_weights``:
    ``paper`` (every factor of eq. 4 weighs 1) or ``fit`` (log-linear weights
    fitted on an inner split of the map's demos, ``stages/learn/eq4.py``)."""

    selection: Literal["map", "roulette"] = "map"
    seed: int = 0
    self_distance: float = FieldParams.self_distance
    min_distance: float = FieldParams.min_distance
    n_iter: int = FieldParams.n_iter
    learning_rate: float = FieldParams.learning_rate
    final_rate: float = FieldParams.final_rate
    deposit: float = FieldParams.deposit
    deposit_interval: int = FieldParams.deposit_interval
    evaporation: float = FieldParams.evaporation
    diffusion: float = FieldParams.diffusion
    # "max", not eq. 2's sum: a situation's patterns part at forks (see desired_potentials)
    desired: Literal["sum", "max"] = "max"
    trail_scale: Literal["local", "global", "slope"] = FieldParams.trail_scale
    goal_steps_factor: float = 3.0
    goal_min_steps: int = 20
    goal_max_patterns: int = 500
    eq4_weights: Literal["paper", "fit"] = "paper"

    def field_params(self) -> FieldParams:
        names = {f.name for f in dataclasses.fields(FieldParams)}
        return FieldParams(**{k: v for k, v in dataclasses.asdict(self).items() if k in names})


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
            params: FitParams = FitParams(), map_name: str = "",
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
