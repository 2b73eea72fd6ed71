"""Learning curves: the same held-out demos, models trained on more and more demos.

On one fold per map (the one with the most held-out frames among those with
at least two training demos), the representation stays the fold's
(prototypes, spaces, primitives, all fitted on its full training set) and
only what the models *count* grows: the graph tables, with their smoothing
fitted on the subset, and eq. 4's factors and fitted weights (on the subset's
own inner folds) are rebuilt from the first 1, 2, 4, ... training demos in a
seeded order; the last point, all of them, is the fold's own models. So a
curve shows the estimators learning, not the waypoint count changing, and
costs about one more fold (the subsets sum to the training set). Each point
has a 95% bootstrap interval over the fold's held-out segments.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from stages.learn import eq4
from stages.learn.graph_tables import living, policy_from

from . import bootstrap
from .predict import inner_builder, prediction_sums, tables_for

CURVE_MODELS = {"next_waypoint": ("graph", "graph2", "kernel", "frequency", "uniform"),
                "next_state": ("graph", "kernel"),
                "action": ("eq4", "eq4_fit", "state_only", "prev_only", "prior")}


MAX_POINTS = 7


def sizes(n: int, max_points: int = MAX_POINTS) -> list[int]:
    """1, 2, 4, ... below ``n``, then ``n``; past ``max_points`` points, ``max_points``
    sizes evenly spaced in log from 1 to ``n`` (800 demos: 1, 3, 9, 28, 86, 263, 800),
    so a point costs about the same on any corpus and a curve is about one more fold."""
    out, k = [], 1
    while k < n:
        out.append(k)
        k *= 2
    if len(out) + 1 <= max_points:
        return out + [n]
    return sorted({int(round(x)) for x in np.geomspace(1, n, max_points)})


def learning_curve(fold, up, p, full: dict[str, dict[str, pl.DataFrame]]) -> list[dict]:
    """The curve's rows; ``full`` is the fold's own per-segment sums (the last point)."""
    demos = sorted(fold.train["demo_id"].unique().to_list())
    if len(demos) < 2:
        return []
    order = [demos[i] for i in np.random.default_rng([p.seed, 7]).permutation(len(demos))]
    rows = []
    for n in sizes(len(demos)):
        if n == len(demos):  # all training demos: the fold's own models, already scored
            rows += _points(fold, p, n, full)
            continue
        train = fold.train.filter(pl.col("demo_id").is_in(order[:n]))
        t = tables_for(train, fold.protos, up, fold.k)
        weights, _ = eq4.fit_for_map(living(train), inner_builder(t, fold.protos, up, fold.k),
                                     p.seed)  # on this subset only
        policy = policy_from(t, fold.protos["states"], n_primitives=fold.k)
        sums = prediction_sums(t, train, fold.test, fold.protos, policy, weights, p.eps, changes=False)
        rows += _points(fold, p, n, sums)
    return rows


def _points(fold, p, n: int, sums: dict[str, dict[str, pl.DataFrame]]) -> list[dict]:
    """One curve point per (metric, model), with its bootstrap interval."""
    rows = []
    for metric, wanted in CURVE_MODELS.items():
        models = [m for m in wanted if m in sums[metric]]
        if not models:
            continue
        units = sorted(set().union(*(set(sums[metric][m]["segment"].to_list()) for m in models)))
        w = bootstrap.segment_weights(len(units), p.bootstrap, p.seed, fold.split.map, "curve", metric,
                                      str(n))
        for model in models:
            df = pl.DataFrame({"segment": units}, schema={"segment": pl.Int64}).join(
                sums[metric][model].cast({"segment": pl.Int64}), on="segment", how="left")
            bits, steps = df["bits"].fill_null(0.0).to_numpy(), df["steps"].fill_null(0).to_numpy()
            lo, hi = bootstrap.interval(bootstrap.ratio_replicates(w, bits, steps))
            rows.append({"map": fold.split.map, "train_demos": n, "model": model,
                         "metric": f"{metric}_nll", "value": float(bits.sum() / max(steps.sum(), 1)),
                         "ci_low": lo, "ci_high": hi, "steps": int(steps.sum())})
    return rows
