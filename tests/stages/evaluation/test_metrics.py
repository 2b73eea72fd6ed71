"""Metrics on planted sequences whose NLL / top-1 follow by hand."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest

from stages.evaluation import metrics as M
from tests.stages.test_evaluate_planted import corridor, walk

EPS = M.DEFAULT_EPS


def pairs(src, dst):
    return pl.DataFrame({"src": src, "dst": dst})


def test_change_pairs_skip_dwell_and_trajectory_breaks():
    a = pl.concat([walk("d", [0, 1, 2], segment=0), walk("d", [5, 6], segment=1, start_frame=9)])
    p = M.change_pairs(a, "waypoint")
    assert list(zip(p["src"], p["dst"])) == [(0, 1), (1, 2), (5, 6)]  # no 2 -> 5


def test_corridor_graph_is_certain():
    train, test = corridor(n_demos=2), corridor(n_demos=1)
    tr, te = M.change_pairs(train, "waypoint"), M.change_pairs(test, "waypoint")
    s = M.score_conditional(M.count_model(tr), te, n_values=10)
    assert s.top1 == 1.0 and s.steps == te.height == 18 and s.covered == 18
    # the only deviation from 0 bits is the floor eps/(n-1)
    assert s.nll == pytest.approx(-math.log2(1 - EPS + EPS / 9))
    assert s.nll < 0.002


def test_branching_node_known_answers():
    # from 0: three times to 1, once to 2; 1 and 2 go back to 0
    tr = pairs([0, 0, 0, 0, 1, 2], [1, 1, 1, 2, 0, 0])
    te = pairs([0, 0], [1, 2])
    n = 5
    g = M.score_conditional(M.count_model(tr), te, n)
    f = lambda p: -math.log2((1 - EPS) * p + EPS / (n - 1))  # noqa: E731
    assert g.nll == pytest.approx((f(0.75) + f(0.25)) / 2)
    assert g.top1 == pytest.approx(0.5)       # right on 0->1, wrong on 0->2
    u = M.score_conditional(M.uniform_model(tr), te, n)
    assert u.nll == pytest.approx(f(0.5))     # log2(out-degree 2), up to the floor
    assert u.top1 == pytest.approx(0.5)       # tie of two: 1/2 credit each step
    # frequency: dst counts 1:3, 2:1, 0:2; from src 0 renormalise over {1, 2}
    fr = M.score_conditional(M.frequency_model(tr, te["src"].to_numpy()), te, n)
    assert fr.nll == pytest.approx((f(0.75) + f(0.25)) / 2)


def test_uniform_baseline_is_log2_out_degree():
    # star: 0 -> 1..4 equally often, so graph == uniform == 2 bits
    tr = pairs([0] * 8, [1, 2, 3, 4] * 2)
    te = pairs([0, 0, 0, 0], [1, 2, 3, 4])
    for model in (M.uniform_model(tr), M.count_model(tr)):
        s = M.score_conditional(model, te, n_values=5, eps=0.0)
        assert s.nll == pytest.approx(2.0) and s.top1 == pytest.approx(0.25)


def test_unseen_source_backs_off_to_uniform_and_is_counted():
    tr = pairs([0], [1])
    s = M.score_conditional(M.count_model(tr), pairs([3, 0], [4, 1]), n_values=5, eps=0.0)
    assert s.covered == 1 and s.steps == 2
    assert s.nll == pytest.approx((math.log2(4) + 0.0) / 2)
    assert s.top1 == pytest.approx((0.25 + 1.0) / 2)


def test_unseen_transition_costs_the_floor():
    s = M.score_conditional(M.count_model(pairs([0], [1])), pairs([0], [2]), n_values=3)
    assert s.nll == pytest.approx(-math.log2(EPS / 2)) and s.top1 == 0.0


def test_eq4_and_ablations_on_planted_tables():
    # two states, two primitives. In state 0 primitive 1 moves to state 1, primitive 0 stays.
    given_state = np.array([[0.8, 0.2], [0.5, 0.5]])
    given_prev = np.array([[0.9, 0.1], [0.1, 0.9]])
    prior = np.array([0.7, 0.3])
    forward = pl.DataFrame({"state": [0, 0], "action": [0, 1], "next_state": [0, 1],
                            "p": [1.0, 1.0]})
    t = M.ActionTables.from_long(given_state, given_prev, prior, forward)
    steps = pl.DataFrame({"state": [0, 0], "next_state": [1, 0], "action": [1, 0],
                          "prev_action": [0, 0]})
    sc = M.action_scores(t, steps)
    # eq. 4: only primitive 1 leads 0 -> 1, only primitive 0 leads 0 -> 0: certain
    e = M.score_rows(sc["eq4"], steps["action"].to_numpy(), eps=0.0)
    assert e.top1 == 1.0 and e.nll == pytest.approx(0.0)
    so = M.score_rows(sc["state_only"], steps["action"].to_numpy(), eps=0.0)
    assert so.nll == pytest.approx((-math.log2(0.2) - math.log2(0.8)) / 2)
    assert so.top1 == pytest.approx(0.5)
    pr = M.score_rows(sc["prior"], steps["action"].to_numpy(), eps=0.0)
    assert pr.nll == pytest.approx((-math.log2(0.3) - math.log2(0.7)) / 2)
    pp = M.score_rows(sc["prev_only"], steps["action"].to_numpy(), eps=0.0)
    assert pp.nll == pytest.approx((-math.log2(0.1) - math.log2(0.9)) / 2)


def test_eq4_backs_off_when_the_state_change_was_never_seen():
    t = M.ActionTables.from_long(np.array([[0.25, 0.75]]), np.array([[0.5, 0.5], [0.5, 0.5]]),
                       np.array([0.5, 0.5]), pl.DataFrame({"state": [0], "action": [0],
                                                           "next_state": [0], "p": [1.0]}))
    steps = pl.DataFrame({"state": [0], "next_state": [7], "action": [1], "prev_action": [0]})
    sc = M.action_scores(t, steps)["eq4"]
    np.testing.assert_allclose(sc[0] / sc[0].sum(), [0.25, 0.75])


def test_frame_steps_need_a_predecessor_and_successor():
    w = walk("d", [0, 1], dwell=2)  # frames: state 0 0 1 1, primitive 0 1 0 1
    st = M.frame_steps(w, mode="frame")
    assert st["state"].to_list() == [0, 1]
    assert st["next_state"].to_list() == [1, 1]
    assert st["action"].to_list() == [1, 0]
    assert st["prev_action"].to_list() == [0, 1]


def test_frame_steps_change_mode_looks_ahead_to_the_next_different_state():
    st = M.frame_steps(walk("d", [0, 1, 2], dwell=3), mode="change")
    # frames 1..5 have a predecessor and a later different state; frames 6..8 are the last run
    assert st["state"].to_list() == [0, 0, 1, 1, 1]
    assert st["next_state"].to_list() == [1, 1, 2, 2, 2]


def test_pooled_is_step_weighted():
    p = M.pooled([M.Score(1.0, 1.0, 1, 1), M.Score(4.0, 0.0, 3, 3), M.Score(9.0, 9.0, 0, 0)])
    assert p.nll == pytest.approx(13 / 4) and p.top1 == pytest.approx(0.25) and p.steps == 4


def test_js_divergence_bounds():
    assert M.js_divergence([1, 1], [1, 1]) == pytest.approx(0.0)
    assert M.js_divergence([1, 0], [0, 1]) == pytest.approx(1.0)
    assert 0 < M.js_divergence([3, 1], [1, 3]) < 1


def test_vectorised_eq4_matches_the_policy_one_step_at_a_time():
    """Gold reference: BayesPolicy.action_probs, called per step, on random tables."""
    from stages.learn.bayes_policy import BayesPolicy

    rng = np.random.default_rng(7)
    ns, k = 6, 4
    tr = pl.DataFrame({"map": "m", "state": [0, 0, 1, 2, 3, 4, 5], "next_state": [1, 2, 2, 3, 4, 5, 0]})
    tr = tr.with_columns(count=pl.lit(1, pl.Int64), prob=1.0 / pl.len().over("state"))
    fw = (tr.select("map", "state", "next_state").join(
        pl.DataFrame({"primitive": np.arange(k)}), how="cross")
        .with_columns(count=pl.lit(1, pl.Int64), prob=pl.Series(rng.random(tr.height * k)))
        .with_columns(pl.col("prob") / pl.col("prob").sum().over("state", "primitive")))
    def cond(keys, n):
        p = rng.random((n, k))
        p /= p.sum(1, keepdims=True)
        i, a = np.meshgrid(np.arange(n), np.arange(k), indexing="ij")
        return pl.DataFrame({"map": "m", keys: i.ravel(), "primitive": a.ravel(),
                             "count": 1, "prob": p.ravel()})
    gs, gp = cond("state", ns), cond("prev_primitive", k)
    prior = pl.DataFrame({"map": "m", "primitive": np.arange(k), "count": 1,
                          "prob": np.full(k, 1 / k)})
    pol = BayesPolicy.from_tables(tr, fw, gs, gp, prior, smoothed=False)
    steps = pl.DataFrame({"state": rng.integers(0, ns, 40), "action": rng.integers(0, k, 40),
                          "prev_action": rng.integers(0, k, 40)})
    succ = dict(zip(tr["state"], tr["next_state"]))
    # half the steps follow a state-graph edge, half jump off it (the back-off path)
    nxt = [succ[s] if i % 2 else (s + 3) % ns for i, s in enumerate(steps["state"])]
    steps = steps.with_columns(next_state=pl.Series(nxt))
    sc = M.action_scores(M.ActionTables.from_policy(pol), steps, pol.fallback_)["eq4"]
    mine = sc / sc.sum(1, keepdims=True)
    gold = np.array([pol.action_probs(s, n, a)[0] for s, n, a in
                     steps.select("state", "next_state", "prev_action").iter_rows()])
    np.testing.assert_allclose(mine, gold, rtol=1e-9)


def test_pooled_rows_weight_folds_by_steps_and_seen_steps():
    base = {"map": "m", "metric": "next_waypoint_nll", "model": "graph", "split": "tail"}
    rows = [{**base, "test_demo": "a", "value": 1.0, "steps": 1, "covered": 1, "unseen": 0,
             "nll_seen": 1.0},
            {**base, "test_demo": "b", "value": 5.0, "steps": 3, "covered": 3, "unseen": 2,
             "nll_seen": 3.0},
            {**base, "test_demo": "c", "value": float("nan"), "steps": 0, "covered": 0,
             "unseen": 0, "nll_seen": None}]
    (p,) = M.pooled_rows(rows)
    assert p["test_demo"] == "all" and p["steps"] == 4 and p["unseen"] == 2
    assert p["value"] == pytest.approx((1 + 15) / 4)
    assert p["nll_seen"] == pytest.approx((1 * 1 + 3 * 1) / 2)   # seen steps: 1 and 1
