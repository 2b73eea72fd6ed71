"""The 2005 paper's probability tables from clustered trajectories.

Every builder takes Arrow/polars tables and returns an Arrow table, so the
evaluate stage can rebuild them on a training split without the warehouse:

* ``build_transitions(assignments)`` -> P(s' | s) over prototype changes (2005, eq. 2);
* ``build_forward(assignments, transitions, alpha, mode)`` -> P(s' | s, a);
* ``build_action_given_state / build_action_given_prev / build_action_prior``
  -> P(a | s), P(a | a_prev), P(a) with additive smoothing ``alpha``.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa

from .trajectories import TRAJECTORY, changes, ordered

FORWARD_MODES = ("change", "frame")


def conditional(counts: pl.DataFrame, given: list[str], count: str = "count",
                 alpha: float = 0.0) -> pl.DataFrame:
    """Add ``prob`` = (count + alpha) / (sum + alpha * K) within ``given`` groups.

    K is the number of rows of the group: callers that smooth pass the full
    support (zero counts included), so each group's probabilities sum to 1.
    """
    total = pl.col(count).sum().over(given)
    k = pl.len().over(given)
    return counts.with_columns(prob=(pl.col(count) + alpha) / (total + alpha * k))


def build_transitions(assignments: pa.Table | pl.DataFrame) -> pa.Table:
    """State transition graph, eq. 2 of 2005: P(s' | s) = w(s -> s') / sum w(s -> .)."""
    df = ordered(assignments)
    t = (changes(df, "state").group_by("map", "a", "b").agg(pl.len().alias("count"))
         .rename({"a": "state", "b": "next_state"})
         .with_columns(pl.col("count").cast(pl.Int64)))
    return (conditional(t, ["map", "state"])
            .select("map", "state", "next_state", "count", "prob")
            .sort("map", "state", "next_state").to_arrow())


def _next_distinct(df: pl.DataFrame, col: str) -> pl.DataFrame:
    """Per row, the next different value of ``col`` in its segment (null if none)."""
    start = (~pl.col("cont")) | (pl.col(col) != pl.col(col).shift(1)).fill_null(True)
    df = df.with_columns(_run=start.cum_sum())
    runs = (df.group_by("_run", maintain_order=True)
              .agg(pl.col(c).first() for c in (*TRAJECTORY, col)))
    same_seg = pl.lit(True)
    for k in TRAJECTORY:
        same_seg = same_seg & (pl.col(k) == pl.col(k).shift(-1))
    runs = runs.with_columns(
        _next=pl.when(same_seg.fill_null(False)).then(pl.col(col).shift(-1)).otherwise(None))
    return df.join(runs.select("_run", "_next"), on="_run", how="left").drop("_run")


def build_forward(assignments: pa.Table | pl.DataFrame, transitions: pa.Table | pl.DataFrame,
                  alpha: float = 0.0, mode: str = "change") -> pa.Table:
    """Forward model P(s' | s, a) from observed (state, primitive, next state).

    ``mode="change"``: s' is the next *different* state reached in the segment,
    the subgoal the primitive was executed towards (the policy only asks for
    s' != s). ``mode="frame"``: s' is the next frame's state, self included.
    Smoothing spreads ``alpha`` over the observed successors of s (the state
    graph's out-neighbours, plus s itself in ``frame`` mode), never over
    unreachable states; rows exist for every (s, a) observed at least once.
    """
    if mode not in FORWARD_MODES:
        raise ValueError(f"forward mode must be one of {FORWARD_MODES}, not {mode!r}")
    df = ordered(assignments)
    if mode == "change":
        df = _next_distinct(df, "state")
    else:
        same = pl.col("cont").shift(-1).fill_null(False)
        df = df.with_columns(_next=pl.when(same).then(pl.col("state").shift(-1)))
    obs = (df.filter(pl.col("state").is_not_null() & pl.col("primitive").is_not_null()
                     & pl.col("_next").is_not_null())
             .group_by("map", "state", "primitive", pl.col("_next").alias("next_state"))
             .agg(pl.len().cast(pl.Int64).alias("count")))
    tr = transitions if isinstance(transitions, pl.DataFrame) else pl.from_arrow(transitions)
    support = tr.select("map", "state", "next_state")
    if mode == "frame":
        selfs = obs.select("map", "state", pl.col("state").alias("next_state"))
        support = pl.concat([support, selfs.cast(support.schema)]).unique()
    support = support.cast({"state": obs.schema["state"], "next_state": obs.schema["next_state"]})
    if alpha > 0:
        pairs = obs.select("map", "state", "primitive").unique()
        full = pairs.join(support, on=["map", "state"], how="inner")
        obs = (full.join(obs, on=["map", "state", "primitive", "next_state"], how="left")
                   .with_columns(pl.col("count").fill_null(0)))
    out = conditional(obs, ["map", "state", "primitive"], alpha=alpha)
    return (out.select("map", "state", "primitive", "next_state", "count", "prob")
               .sort("map", "state", "primitive", "next_state").to_arrow())


def _dense_counts(obs: pl.DataFrame, given: list[str], n_primitives: int,
                  alpha: float) -> pl.DataFrame:
    """Fill every primitive 0..n-1 for each observed ``given`` key when smoothing."""
    if alpha > 0:
        keys = obs.select(given).unique()
        prims = pl.DataFrame({"primitive": np.arange(n_primitives, dtype=np.int64)})
        full = keys.join(prims.cast({"primitive": obs.schema["primitive"]}), how="cross")
        obs = (full.join(obs, on=[*given, "primitive"], how="left")
                   .with_columns(pl.col("count").fill_null(0)))
    return conditional(obs, given, alpha=alpha)


def _n_primitives(df: pl.DataFrame, n_primitives: int | None) -> int:
    seen = df["primitive"].max()
    return max(int(n_primitives or 0), 0 if seen is None else int(seen) + 1)


def build_action_given_state(assignments: pa.Table | pl.DataFrame, alpha: float = 0.0,
                             n_primitives: int | None = None) -> pa.Table:
    """P(a | s): how often each primitive was executed in each state prototype."""
    df = ordered(assignments).filter(pl.col("state").is_not_null()
                                     & pl.col("primitive").is_not_null())
    obs = df.group_by("map", "state", "primitive").agg(pl.len().cast(pl.Int64).alias("count"))
    out = _dense_counts(obs, ["map", "state"], _n_primitives(df, n_primitives), alpha)
    return out.select("map", "state", "primitive", "count", "prob").sort(
        "map", "state", "primitive").to_arrow()


def build_action_given_prev(assignments: pa.Table | pl.DataFrame, alpha: float = 0.0,
                            n_primitives: int | None = None) -> pa.Table:
    """P(a_t | a_t-1) over consecutive frames of a segment (repeats included)."""
    df = ordered(assignments)
    pairs = (df.with_columns(prev_primitive=pl.col("primitive").shift(1))
               .filter(pl.col("cont") & pl.col("prev_primitive").is_not_null()
                       & pl.col("primitive").is_not_null()))
    obs = (pairs.group_by("map", "prev_primitive", "primitive")
                .agg(pl.len().cast(pl.Int64).alias("count")))
    out = _dense_counts(obs, ["map", "prev_primitive"], _n_primitives(df, n_primitives), alpha)
    return out.select("map", "prev_primitive", "primitive", "count", "prob").sort(
        "map", "prev_primitive", "primitive").to_arrow()


def build_action_prior(assignments: pa.Table | pl.DataFrame, alpha: float = 0.0,
                       n_primitives: int | None = None) -> pa.Table:
    """P(a): the primitives' marginal frequency per map."""
    df = ordered(assignments).filter(pl.col("primitive").is_not_null())
    obs = df.group_by("map", "primitive").agg(pl.len().cast(pl.Int64).alias("count"))
    out = _dense_counts(obs, ["map"], _n_primitives(df, n_primitives), alpha)
    return out.select("map", "primitive", "count", "prob").sort("map", "primitive").to_arrow()


