"""bc_action learns a primitive that depends on the situation, which eq. 4's factors miss."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import polars as pl

from stages.evaluation import bc_action as BA
from stages.learn import eq4
from stages.learn.bc import ConditionalLogit

K = 3
CENTERS = BA._standardised(np.array([[0, 0, 300, 0, 0], [0, 0, 0, 200, 0], [30, 0, 0, 0, 0]], float))
# one state, every factor flat: eq. 4 can only say 1/3 each
POLICY = SimpleNamespace(n_states_=1, n_primitives_=K, fallback_=np.array([0]),
                         edge_src_=np.array([0]), edge_dst_=np.array([0]),
                         forward_=np.full((1, K), 1 / K), given_state_=np.full((1, K), 1 / K),
                         given_prev_=np.full((K, K), 1 / K), prior_=np.full(K, 1 / K))


def _steps(n: int, seed: int) -> pl.DataFrame:
    """A hurt player (health 20) strafes (primitive 1) 80% of frames, a healthy one runs
    (primitive 0) 80%; the rest split evenly: H = H(0.8, 0.1, 0.1) = 0.922 bits a frame."""
    rng = np.random.default_rng(seed)
    hurt = rng.random(n) < 0.5
    u = rng.random(n)
    top = np.where(hurt, 1, 0)
    other = np.where(hurt, np.where(u < 0.9, 0, 2), np.where(u < 0.9, 1, 2))
    action = np.where(u < 0.8, top, other)
    return pl.DataFrame({"state": 0, "next_state": 0, "action": action,
                         "prev_action": rng.integers(0, K, n), "health": np.where(hurt, 20.0, 100.0),
                         "has_weapon": 0.0})


def test_bc_action_learns_a_situation_dependent_primitive():
    train, test = _steps(4000, 0), _steps(4000, 1)
    x = BA.features(eq4.factors(POLICY, train), train, CENTERS)
    n, k, nf = x.shape
    assert (k, nf) == (K, len(BA.FEATURES))
    chosen = np.zeros((n, k), bool)
    chosen[np.arange(n), train["action"].to_numpy()] = True
    m = ConditionalLogit(l2=1e-4).fit(x.reshape(-1, nf), np.repeat(np.arange(n), k), chosen.reshape(-1))
    xt = BA.features(eq4.factors(POLICY, test), test, CENTERS)
    p = m.predict_proba(xt.reshape(-1, nf), np.repeat(np.arange(len(test)), k)).reshape(-1, k)
    nll = -np.log2(p[np.arange(len(test)), test["action"].to_numpy()]).mean()
    h = -(0.8 * np.log2(0.8) + 2 * 0.1 * np.log2(0.1))
    assert abs(nll - h) < 0.05 and nll < np.log2(K) - 0.5


def test_scores_equal_the_features_times_the_coefficients():
    """The held-out path (:func:`BA.scores`, no (steps, k, features) array) is the fitted
    model's linear score: the same number as ``features @ coef`` for every step and primitive."""
    rng = np.random.default_rng(3)
    k, n = 6, 500
    centers = BA._standardised(rng.normal(size=(k, 5)))
    logf = np.log(rng.dirichlet(np.ones(k), size=(n, 4)).transpose(0, 2, 1))
    logf[rng.random((n, k, 4)) < 0.05] = -1e3  # vetoed factors, clipped at -50 by both
    steps = pl.DataFrame({"prev_action": rng.integers(0, k, n), "health": rng.uniform(0, 100, n),
                          "has_weapon": (rng.random(n) < 0.5).astype(float)})
    coef = rng.normal(size=len(BA.FEATURES))
    x = BA.features(logf, steps, centers)
    assert np.allclose(BA.scores(logf, steps, centers, coef), x @ coef, rtol=0, atol=1e-12)
