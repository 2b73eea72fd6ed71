"""Learning curves: the same held-out demos, models trained on more and more demos.

On one fold per map (the first with at least two training demos), the
representation stays the fold's (prototypes, spaces, primitives, all fitted
on its full training set) and only what the models *count* grows: the graph
tables and eq. 4's factors (and its fitted weights, on the subset's own inner
folds) are rebuilt from the first 1, 2, 4, ... and finally all training demos,
in a seeded order. So a curve shows the estimators
learning, not the waypoint count changing. Each point has a 95% bootstrap
interval over the fold's held-out segments.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from stages.learn import eq4
from stages.learn.graph_tables import living, policy_from

from . import action_scores, bootstrap, sequences

CURVE_MODELS = {"next_waypoint": ("graph", "graph2", "kernel", "frequency", "uniform"),
                "next_state": ("graph", "kernel"),
                "action": ("eq4", "eq4_fit", "state_only", "prev_only", "prior")}


def sizes(n: int) -> list[int]:
    """1, 2, 4, ... below ``n``, then ``n``."""
    out, k = [], 1
    while k < n:
        out.append(k)
        k *= 2
    return out + [n]


def learning_curve(fold, up, p) -> list[dict]:
    from .fold import tables_for

    demos = sorted(fold.train["demo_id"].unique().to_list())
    if len(demos) < 2:
        return []
    order = [demos[i] for i in np.random.default_rng([p.seed, 7]).permutation(len(demos))]
    wp_moves = sequences.test_moves(fold.test, "waypoint")
    st_moves = sequences.test_moves(fold.test, "state")
    n_wp, n_st = fold.protos["waypoints"].height, fold.protos["states"].height
    rows = []
    for n in sizes(len(demos)):
        train = fold.train.filter(pl.col("demo_id").is_in(order[:n]))
        t = tables_for(train, fold.protos, up, fold.k)
        wp_visits = t["nodes"].select(pl.col("waypoint").alias("id"), "visits")
        st_visits = living(train).group_by(pl.col("state").alias("id")).agg(pl.len().alias("visits"))
        sums = {"next_waypoint": sequences.sequence_sums(t["waypoint_transitions"],
                                                         t["waypoint_transitions2"], wp_visits,
                                                         wp_moves, n_wp, p.eps),
                "next_state": sequences.sequence_sums(
                    t["transitions"].rename({"state": "src", "next_state": "dst"}), None, st_visits,
                    st_moves, n_st, p.eps)}
        policy = policy_from(t, fold.protos["states"], n_primitives=fold.k)

        def build(rows: pl.DataFrame):
            return policy_from(tables_for(rows, fold.protos, up, fold.k), fold.protos["states"],
                               n_primitives=fold.k)

        weights, _ = eq4.fit_for_map(living(train), build, p.seed)  # on this subset only
        sums["action"] = action_scores.action_sums(policy, weights, fold.test, p.eps)["action"]
        for metric, wanted in CURVE_MODELS.items():
            models = [m for m in wanted if m in sums[metric]]
            if not models:
                continue
            units = sorted(set().union(*(set(sums[metric][m]["segment"].to_list()) for m in models)))
            w = bootstrap.weights(len(units), p.bootstrap, p.seed, fold.split.map, "curve", metric, str(n))
            for model in models:
                df = pl.DataFrame({"segment": units}, schema={"segment": pl.Int64}).join(
                    sums[metric][model].cast({"segment": pl.Int64}), on="segment", how="left")
                bits, steps = df["bits"].fill_null(0.0).to_numpy(), df["steps"].fill_null(0).to_numpy()
                lo, hi = bootstrap.interval(bootstrap.ratio_replicates(w, bits, steps))
                rows.append({"map": fold.split.map, "train_demos": n, "model": model,
                             "metric": f"{metric}_nll", "value": float(bits.sum() / max(steps.sum(), 1)),
                             "ci_low": lo, "ci_high": hi, "steps": int(steps.sum())})
    return rows
