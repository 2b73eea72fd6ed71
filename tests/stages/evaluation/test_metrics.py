"""Prediction metrics and their intervals on planted data whose answers follow by hand."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest

from stages.evaluation import bootstrap as B
from stages.evaluation import metrics as M
from stages.evaluation import sequences as S
from tests.helpers.planted import walk

EPS = 1e-3


def steps(src, dst, segment=None, prev=None):
    n = len(src)
    return pl.DataFrame({"segment": segment or [0] * n, "prev": prev or [None] * n, "src": src,
                         "dst": dst}, schema={"segment": pl.Int64, "prev": pl.Int64,
                                              "src": pl.Int64, "dst": pl.Int64})


def model(rows):
    return pl.DataFrame(rows, schema=["src", "dst", "p"], orient="row")


F = lambda p, n: -math.log2((1 - EPS) * p + EPS / (n - 1))  # noqa: E731


def test_test_moves_skip_dwell_dead_frames_and_trajectory_breaks():
    a = pl.concat([walk("d", [0, 1, 2], segment=0), walk("d", [5, 6, 7], segment=1, start_frame=9)])
    a = a.with_columns(alive=pl.col("waypoint") != 7)      # the player died on entering 7
    m = S.test_moves(a, "waypoint")
    assert m.select("src", "dst").rows() == [(0, 1), (1, 2), (5, 6)]   # no 2 -> 5, no 6 -> 7
    assert m["prev"].to_list() == [None, 0, None]


def test_branching_node_known_answers():
    # from 0: P(1) = 3/4, P(2) = 1/4 over its support {1, 2}; tested once each way
    g = model([(0, 1, 3.0), (0, 2, 1.0)])
    out = S.score(g, ["src"], steps([0, 0], [1, 2]), n_values=5, eps=EPS)
    assert out["bits"].to_list() == pytest.approx([F(0.75, 5), F(0.25, 5)])
    assert out["hits"].to_list() == [1.0, 0.0]
    u = S.score(model([(0, 1, 1.0), (0, 2, 1.0)]), ["src"], steps([0, 0], [1, 2]), 5, EPS)
    assert u["bits"].to_list() == pytest.approx([F(0.5, 5)] * 2)
    assert u["hits"].to_list() == [0.5, 0.5]            # a tie of two: 1/2 credit


def test_moves_outside_the_support_cost_the_floor_and_uncovered_sources_are_uniform():
    g = model([(0, 1, 1.0)])
    out = S.score(g, ["src"], steps([0, 3], [4, 0]), n_values=10, eps=EPS)
    assert out["bits"][0] == pytest.approx(-math.log2(EPS / 9))     # 0 -> 4: outside
    assert (out["covered"][0], out["unseen"][0]) == (1, 1)
    assert out["bits"][1] == pytest.approx(math.log2(9))            # 3: no support at all
    assert (out["covered"][1], out["hits"][1]) == (0, pytest.approx(1 / 9))


def test_second_order_uses_its_row_only_where_the_history_was_seen():
    first = model([(1, 0, 0.5), (1, 2, 0.5)])
    table2 = pl.DataFrame({"prev": [0, 0], "src": [1, 1], "dst": [0, 2], "prob": [0.1, 0.9]})
    st = steps([1, 1], [2, 2], prev=[0, 5])                          # (5, 1) was never seen
    out = S.second_order(table2, first, st, n_values=3, eps=EPS)
    assert out["bits"].to_list() == pytest.approx([F(0.9, 3), F(0.5, 3)])


def test_baselines_share_the_support_and_frequency_weighs_visits():
    table = pl.DataFrame({"src": [0, 0, 1], "dst": [1, 2, 0], "prob": [0.7, 0.3, 1.0],
                          "base": [0.4, 0.6, 1.0]})
    visits = pl.DataFrame({"id": [0, 1, 2], "visits": [10, 30, 10]})
    models = S.baseline_models(table, visits)
    assert set(models) == {"graph", "kernel", "frequency", "uniform"}
    freq = models["frequency"].filter(pl.col("src") == 0).sort("dst")["p"].to_list()
    assert freq == [30.0, 10.0]                                      # 3 : 1 over the support
    out = S.score(models["frequency"], ["src"], steps([0], [1]), 3, EPS)
    assert out["bits"][0] == pytest.approx(F(0.75, 3))


def simulated_segments(rng, n_segments, true_mean, spread):
    """Per-segment bits with a segment effect (steps within a segment are correlated)."""
    n = rng.integers(20, 80, n_segments)
    effect = rng.normal(0.0, spread, n_segments)
    bits = np.array([rng.normal(true_mean + e, 1.0, k).sum() for e, k in zip(effect, n)])
    return bits, n.astype(float)


def test_the_segment_bootstrap_covers_the_true_value_at_its_nominal_rate():
    rng = np.random.default_rng(11)
    hits, trials = 0, 300
    for t in range(trials):
        bits, n = simulated_segments(rng, 40, 3.0, 0.8)
        w = B.weights(len(n), 400, t, "coverage")
        lo, hi = B.interval(B.ratio_replicates(w, bits, n))
        hits += lo <= 3.0 <= hi
    assert 0.90 <= hits / trials <= 0.99        # nominal 95%; 300 trials: +-2.5% sd


def test_a_paired_interval_sees_a_small_consistent_gain_the_marginal_ones_do_not():
    rng = np.random.default_rng(2)
    base, n = simulated_segments(rng, 30, 3.0, 1.0)
    better = base - 0.05 * n                    # 0.05 bits/step better on every segment
    w = B.weights(len(n), 1000, 0, "paired")
    r_base, r_better = B.ratio_replicates(w, base, n), B.ratio_replicates(w, better, n)
    lo_b, hi_b = B.interval(r_base)
    lo_m, hi_m = B.interval(r_better)
    assert lo_b < hi_m                            # the marginal intervals overlap ...
    assert B.verdict(*B.interval(r_better - r_base)) == "better"   # ... the paired one does not


def sums(rows):
    return pl.DataFrame(rows, schema=["map", "test_demo", "metric", "model", "segment", "steps",
                                      "bits", "hits", "covered", "unseen", "seen_bits"], orient="row")


# two folds of one segment each: "a" with segment 1, "b" with segment 2
TWO_FOLDS = [("m", "a", "next_waypoint", "graph", 1, 10, 20.0, 5.0, 10, 0, 20.0),
             ("m", "a", "next_waypoint", "kernel", 1, 10, 30.0, 4.0, 10, 0, 30.0),
             ("m", "b", "next_waypoint", "graph", 2, 30, 30.0, 15.0, 30, 3, 24.0),
             ("m", "b", "next_waypoint", "kernel", 2, 30, 60.0, 12.0, 30, 0, 60.0)]


def test_metric_rows_are_ratios_of_segment_sums_pooled_over_folds():
    s = sums(TWO_FOLDS)
    rows, comparisons = M.prediction_rows(s, {"m": "demo_folds"}, 200, 0)
    r = {(x["test_demo"], x["metric"], x["model"]): x for x in rows}
    assert r[("a", "next_waypoint_nll", "graph")]["value"] == pytest.approx(2.0)
    assert r[("all", "next_waypoint_nll", "graph")]["value"] == pytest.approx(50 / 40)
    assert r[("all", "next_waypoint_top1", "graph")]["value"] == pytest.approx(20 / 40)
    assert r[("all", "next_waypoint_nll", "graph")]["nll_seen"] == pytest.approx(44 / 37)
    c = {(x["model"], x["baseline"]): x for x in comparisons}
    assert c[("graph", "kernel")]["diff"] == pytest.approx(50 / 40 - 90 / 40)
    assert c[("graph", "kernel")]["verdict"] == "better"   # better on both segments


def test_one_held_out_segment_has_no_interval_and_no_verdict():
    # fold "a" holds one segment: a bootstrap of one unit repeats it, a zero-width "interval"
    # that would turn any difference into a finding; pooled, two segments resample
    s = sums(TWO_FOLDS)
    rows, _ = M.prediction_rows(s, {"m": "demo_folds"}, 200, 0)
    r = {(x["test_demo"], x["metric"], x["model"]): x for x in rows}
    one = r[("a", "next_waypoint_nll", "graph")]
    assert one["value"] == pytest.approx(2.0) and math.isnan(one["ci_low"]) and math.isnan(one["ci_high"])
    pooled = r[("all", "next_waypoint_nll", "graph")]
    assert pooled["ci_low"] < pooled["ci_high"]
    _, comparisons = M.prediction_rows(s.filter(pl.col("test_demo") == "a"), {"m": "tail"}, 200, 0)
    assert [c["verdict"] for c in comparisons] == ["no interval"]
    assert comparisons[0]["diff"] == pytest.approx(-1.0)


def test_js_divergence_bounds():
    assert M.js_divergence([1, 0], [0, 1]) == pytest.approx(1.0)
    assert M.js_divergence([1, 2, 3], [2, 4, 6]) == pytest.approx(0.0)
    assert M.js_divergence([0.5, 0.5], [1.0, 0.0]) == pytest.approx(0.311278, abs=1e-6)
