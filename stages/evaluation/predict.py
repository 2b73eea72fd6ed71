"""A fold's count models and their held-out scores, shared by the fold and its learning curve.

:func:`tables_for` builds the graph stage's tables on some training rows,
:func:`inner_builder` the policies of eq. 4's inner folds, and
:func:`prediction_sums` scores tables and a policy on the held-out frames.
A fold calls them once on its training set; the learning curve on each subset.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import polars as pl

from stages.learn.graph_tables import build_tables, living, policy_from
from stages.learn.tables_prob import Smoothing

from . import action_scores, sequences


@dataclass(frozen=True)
class Upstream:
    """What a fold borrows from upstream stages: their parameters (any objects with
    their fields) and, where the map file is known, the world tables of the map."""

    cluster: Any
    graph: Any
    model: Any
    extract: Any


def tables_for(rows: pl.DataFrame, protos: dict[str, pl.DataFrame], up: Upstream, k: int,
               smoothing: Smoothing | None = None, policy_only: bool = False
               ) -> dict[str, pl.DataFrame]:
    """The graph stage's tables on ``rows`` with the graph stage's smoothing
    (or ``smoothing``, e.g. alphas already fitted on a superset of ``rows``)."""
    out = build_tables(rows, protos["waypoints"], protos["states"],
                       smoothing=smoothing or up.graph.smoother(), distances=False, n_primitives=k,
                       policy_only=policy_only)
    return {n: pl.from_arrow(v) for n, v in out.items()}


def inner_builder(tables: dict[str, pl.DataFrame], protos: dict[str, pl.DataFrame], up: Upstream,
                  k: int):
    """``build(rows) -> BayesPolicy`` for eq. 4's inner folds: counts from ``rows``,
    smoothing as fitted on the whole training set (``tables``), so the inner
    folds do not repeat the leave-one-out search."""
    smoothing = up.graph.smoother().frozen(tables["smoothing"])

    def build(rows: pl.DataFrame):
        return policy_from(tables_for(rows, protos, up, k, smoothing, policy_only=True),
                           protos["states"], n_primitives=k)

    return build


def prediction_sums(tables: dict[str, pl.DataFrame], train: pl.DataFrame, test: pl.DataFrame,
                    protos: dict[str, pl.DataFrame], policy, weights: np.ndarray, eps: float,
                    changes: bool = True, extra: dict | None = None) -> dict[str, dict[str, pl.DataFrame]]:
    """Per-segment sums of every prediction metric on ``test``: ``{metric: {model: sums}}``,
    for models counted on ``train`` (``changes=False``: without ``action_change``; ``extra``:
    more action models, :func:`.action_scores.action_sums`)."""
    wp_visits = tables["nodes"].select(pl.col("waypoint").alias("id"), "visits")
    st_visits = living(train).group_by(pl.col("state").alias("id")).agg(pl.len().alias("visits"))
    n_wp, n_st = protos["waypoints"].height, protos["states"].height
    sums = {"next_waypoint": sequences.sequence_sums(
                tables["waypoint_transitions"], tables["waypoint_transitions2"], wp_visits,
                sequences.test_moves(test, "waypoint"), n_wp, eps),
            "next_state": sequences.sequence_sums(
                tables["transitions"].rename({"state": "src", "next_state": "dst"}), None, st_visits,
                sequences.test_moves(test, "state"), n_st, eps)}
    sums.update(action_scores.action_sums(policy, weights, test, eps, changes=changes, extra=extra))
    return sums
