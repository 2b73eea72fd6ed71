"""Every table of the graph stage from in-memory cluster tables, in one call.

The graph stage writes these; the evaluate stage rebuilds them on each fold's
training frames with the graph stage's own parameters. Only frames of living
players count (``alive``, when the assignments carry it).
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa

from schemas import graph as schema

from .tables_prob import (
    Smoothing,
    action_tables,
    changes,
    second_order_table,
    transition_table,
    with_groups,
)
from .frames import frame
from .trajectories import ordered, with_xyz
from .waypoint_graph import build_distances, build_edges, build_nodes, build_patterns


def living(assignments: pa.Table | pl.DataFrame) -> pl.DataFrame:
    """The rows a model learns from: living players' frames (all rows without ``alive``)."""
    df = frame(assignments)
    return df.filter(pl.col("alive").fill_null(True)) if "alive" in df.columns else df


def coordinates(protos: pl.DataFrame, id_col: str) -> np.ndarray:
    """(n, 3) positions indexed by prototype id (NaN where an id has no row)."""
    p = with_xyz(protos)
    n = int(p[id_col].max()) + 1 if p.height else 0
    out = np.full((n, 3), np.nan)
    if n:
        out[p[id_col].to_numpy()] = p.select("x", "y", "z").to_numpy().astype(np.float64)
    return out


#: the tables eq. 4's policy is made of (``policy_from``)
POLICY_TABLES = ("transitions", "forward", "action_given_state", "action_given_prev", "action_prior")


def _map_tables(df: pl.DataFrame, wp: np.ndarray, st: np.ndarray, k: int, sm: Smoothing,
                policy_only: bool = False) -> tuple[dict[str, pl.DataFrame], dict[str, dict]]:
    out, info = {}, {}
    if not policy_only:
        wmoves = changes(df.filter(pl.col("waypoint").is_not_null()), "waypoint")
        out["waypoint_transitions"], info["waypoint_transitions"] = transition_table(
            wmoves, wp, sm.for_table("waypoint_transitions"))
        out["waypoint_transitions2"], info["waypoint_transitions2"] = second_order_table(
            wmoves, out["waypoint_transitions"], sm.for_table("waypoint_transitions2"))
    with_state = df.filter(pl.col("state").is_not_null())
    smoves = changes(with_state, "state")
    st_table, info["transitions"] = transition_table(smoves, st, sm.for_table("transitions"))
    out["transitions"] = st_table.rename({"src": "state", "dst": "next_state"})
    acts, act_info = action_tables(with_state, len(st), k, st_table, sm)
    out.update(acts)
    info.update(act_info)
    return out, info


def build_tables(assignments: pa.Table | pl.DataFrame, waypoints: pa.Table | pl.DataFrame,
                 states: pa.Table | pl.DataFrame, *, smoothing: Smoothing = Smoothing(),
                 distances: bool = True, n_primitives: int | None = None,
                 policy_only: bool = False) -> dict[str, pa.Table]:
    """Waypoint graph, patterns and the smoothed conditional tables of every map.

    ``n_primitives`` is the k of the primitives' k-means, so every primitive
    has a row on every map, seen there or not. ``policy_only``: just
    :data:`POLICY_TABLES` and ``smoothing`` (what eq. 4's inner folds refit).

    Cost: a few sorts and group-bys of the frames, O(N log N); the tables
    themselves grow with the kernels' supports, not with N.
    """
    a = living(assignments)
    wps, sts = frame(waypoints), frame(states)
    seen = a["primitive"].max() if a.height else None
    k = max(int(n_primitives or 0), 0 if seen is None else int(seen) + 1)
    if not policy_only:
        edges = build_edges(a, wps)
        nodes = build_nodes(a, wps, edges)
    parts: dict[str, list[pl.DataFrame]] = {}
    facts = []
    grouped = with_groups(ordered(a)) if a.height else a
    for (m,), df in grouped.group_by(["map"], maintain_order=True):
        tables, info = _map_tables(df, coordinates(wps.filter(pl.col("map") == m), "waypoint"),
                                   coordinates(sts.filter(pl.col("map") == m), "state"), k, smoothing,
                                   policy_only)
        for name, t in tables.items():
            parts.setdefault(name, []).append(t.with_columns(map=pl.lit(m)))
        facts += [{"map": m, "table": name, **{c: i.get(c) for c in
                                               ("method", "alpha", "loo_nll", "reach", "tau")}}
                  for name, i in info.items()]
    if policy_only:
        out = {}
    else:
        out = {"nodes": nodes, "edges": edges,
               "distances": build_distances(edges, nodes) if distances else schema.DISTANCES.empty_table(),
               "patterns": build_patterns(a)}
    for name in ("waypoint_transitions", "waypoint_transitions2") * (not policy_only) + POLICY_TABLES:
        sch = schema.TABLES[name]
        out[name] = (pl.concat(parts[name]).select(sch.names).to_arrow().cast(sch)
                     if name in parts else sch.empty_table())
    out["smoothing"] = (pl.DataFrame(facts).to_arrow().cast(schema.SMOOTHING) if facts
                        else schema.SMOOTHING.empty_table())
    return out


def policy_from(tables: dict, states: pa.Table | pl.DataFrame | None = None, *,
                selection: str = "map", seed: int = 0, n_primitives: int | None = None,
                eq4_weights=(1.0, 1.0, 1.0, 1.0)):
    """The 2005 policy of one map from its graph tables (as :func:`build_tables` gives)."""
    from .bayes_policy import BayesPolicy

    st = None if states is None else frame(states)
    return BayesPolicy.from_tables(tables["transitions"], tables["forward"],
                                   tables["action_given_state"], tables["action_given_prev"],
                                   tables["action_prior"], st, selection=selection, seed=seed,
                                   n_states=None if st is None or not st.height
                                   else int(st["state"].max()) + 1,
                                   n_primitives=n_primitives, eq4_weights=eq4_weights)
