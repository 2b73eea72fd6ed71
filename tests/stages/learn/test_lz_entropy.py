"""The Lempel-Ziv entropy-rate estimate against chains whose rate is known."""

from __future__ import annotations

import numpy as np
import pytest

from stages.learn.lz_entropy import lz_entropy_rate, max_predictability


def _chain(p: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, float]:
    """A simulated Markov chain and its entropy rate, -sum_i pi_i sum_j P_ij log2 P_ij."""
    rng = np.random.default_rng(seed)
    w, v = np.linalg.eig(p.T)
    pi = np.real(v[:, np.argmax(np.real(w))])
    pi /= pi.sum()
    rate = float(-(pi[:, None] * p * np.log2(np.where(p > 0, p, 1))).sum())
    cum = p.cumsum(1)
    s = np.zeros(n, np.int64)
    u = rng.random(n)
    for t in range(1, n):
        s[t] = min(np.searchsorted(cum[s[t - 1]], u[t]), len(p) - 1)
    return s, rate


@pytest.mark.parametrize("k, seed", [(4, 0), (8, 1)])
def test_lz_matches_a_markov_chains_entropy_rate_within_10_percent(k, seed):
    p = np.random.default_rng(seed).dirichlet(np.full(k, 0.5), size=k)
    s, rate = _chain(p, 5000, seed)
    assert abs(lz_entropy_rate(s) - rate) < 0.1 * rate


def test_lz_of_a_constant_repeat_is_near_zero_and_of_iid_near_log2_k():
    assert lz_entropy_rate(np.tile([3, 1, 4], 1000)) < 0.05
    s = np.random.default_rng(2).integers(0, 4, 5000)
    assert abs(lz_entropy_rate(s) - 2.0) < 0.2


def test_fano_predictability_by_hand():
    assert max_predictability(0.0, 10) == pytest.approx(1.0, abs=1e-9)
    assert max_predictability(np.log2(10), 10) == pytest.approx(0.1, abs=1e-6)
    # S = H(0.9) + 0.1 log2(1) over two symbols: Pi = 0.9
    h = -(0.9 * np.log2(0.9) + 0.1 * np.log2(0.1))
    assert max_predictability(h, 2) == pytest.approx(0.9, abs=1e-6)
    assert np.isnan(lz_entropy_rate([1]))
