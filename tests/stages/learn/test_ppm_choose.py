"""The order and discount choice of the variable-order Markov model: the analytic gradient
of one level's NLL, and the same choice as the numeric-gradient optimiser it replaced."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from scipy.optimize import minimize

from stages.learn.ppm import (BOUNDS, START, VariableOrderMarkov, _counts, _interpolate, _level_nll, _stats,
                               history)


def _problem(m: int = 400, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """P_{j-1} and consistent level stats: c(h, w) of 0, 1, 2 and 3+, c(h) >= c(h, w) (0 for
    a fifth of the rows: unseen histories), N1..N3+ at least the class of c(h, w) itself; one
    row with q = 0 and c(h, w) = 0 (p = 0: the _TINY floor)."""
    rng = np.random.default_rng(seed)
    c_hw = rng.choice([0.0, 1.0, 2.0, 3.0, 7.0], m)
    n = rng.integers(0, 4, (3, m)).astype(float)
    for c, row in ((1, 0), (2, 1), (3, 2)):
        n[row] += (np.minimum(c_hw, 3) == c)
    c_h = c_hw + n[0] + 2 * n[1] + 3 * n[2] + rng.integers(0, 5, m)
    unseen = rng.random(m) < 0.2
    c_hw[unseen], c_h[unseen], n[:, unseen] = 0.0, 0.0, 0.0
    q = rng.dirichlet(np.ones(5), m)[:, 0]
    q[0], c_hw[0] = 0.0, 0.0
    c_h[0] = max(c_h[0], 1.0)
    return q, np.vstack([c_hw, c_h, n])


def _full_bits(q: np.ndarray, stats: np.ndarray, d) -> float:
    """The old objective: every row through :func:`_interpolate`, floored, in bits."""
    return float(-np.log2(np.maximum(_interpolate(q, [stats], (tuple(d),)), 1e-300)).sum())


def _differences(f, x: np.ndarray, h: float, central: bool = True) -> np.ndarray:
    """Finite differences of ``f`` at ``x``: central, or forward (the right derivative)."""
    x = np.asarray(x, dtype=float)
    e = np.eye(len(x)) * h
    if central:
        return np.array([(f(x + e[i]) - f(x - e[i])) / (2 * h) for i in range(len(x))])
    return np.array([(f(x + e[i]) - f(x)) / h for i in range(len(x))])


def _split(q, stats, w):
    seen = stats[1] > 0
    rest = float((w[~seen] * -np.log2(np.maximum(q[~seen], 1e-300))).sum())
    return (q[seen], stats[:, seen], w[seen]), rest


def test_level_nll_matches_interpolate_and_its_gradient_central_differences():
    q, stats = _problem()
    w = np.ones(len(q))
    args, rest = _split(q, stats, w)
    for d in ((0.3, 0.9, 1.7, 2.5), (0.8, 1.2, 0.4, 40.0), (0.05, 0.1, 2.9, 0.3)):
        bits, grad = _level_nll(*args, d)
        assert rest + bits == pytest.approx(_full_bits(q, stats, d), rel=1e-12)
        numeric = _differences(lambda x: _full_bits(q, stats, x), d, 1e-5)
        np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-6 * np.abs(numeric).max())
        assert np.all(grad != 0)  # every parameter moves the objective here
    # the floored row (q = 0, c(h, w) = 0) costs its ~997 bits and pulls on nothing
    b0, g0 = _level_nll(q[:1], stats[:, :1], np.ones(1), (0.3, 0.9, 1.7, 2.5))
    assert b0 == pytest.approx(-np.log2(1e-300)) and np.all(g0 == 0)


def test_level_nll_weights_are_repeated_rows():
    q, stats = _problem(m=60, seed=2)
    args, _ = _split(q, stats, np.ones(len(q)))
    k = np.arange(len(args[0])) % 3 + 1  # row i stands for k_i identical moves
    rep = (np.repeat(args[0], k), np.repeat(args[1], k, axis=1), np.ones(k.sum()))
    d = (0.4, 1.1, 2.2, 3.0)
    b1, g1 = _level_nll(args[0], args[1], k.astype(float), d)
    b2, g2 = _level_nll(*rep, d)
    assert b1 == pytest.approx(b2, rel=1e-12)
    np.testing.assert_allclose(g1, g2, rtol=1e-12)


def test_level_nll_gradient_is_zero_where_the_discount_clips():
    # at D1 = 1 every value seen once keeps max(1 - D1, 0) = 0: its own term is flat
    # beyond (the right derivative), only N1 * P_{j-1} in gamma still moves p
    q, stats = _problem(seed=3)
    args, _ = _split(q, stats, np.ones(len(q)))
    d = np.array([1.0, 2.0, 3.0, 5.0])  # every discount at its upper bound
    _, grad = _level_nll(*args, d)
    right = _differences(lambda x: _full_bits(q, stats, x), d, 1e-7, central=False)
    np.testing.assert_allclose(grad, right, rtol=1e-4)


def _old_choose(ppm: VariableOrderMarkov):
    """The optimiser _choose replaced: the same inner folds, one row a move; each evaluation
    re-interpolates every order from the base per fold, L-BFGS-B on finite differences."""
    groups = sorted(ppm.moves_["group"].unique().to_list())
    perm = np.random.default_rng([ppm.seed, 33]).permutation(len(groups))
    k = min(ppm.n_inner, len(groups))
    fold_of = pl.DataFrame({"group": [groups[i] for i in perm], "_f": np.arange(len(groups)) % k})
    m = ppm.moves_.join(fold_of, on="group", how="left")  # one row a move, as before
    folds = []
    for f in range(k):
        train, held = m.filter(pl.col("_f") != f), m.filter(pl.col("_f") == f)
        held = held.join(ppm.base_, on=["h1", "dst"], how="inner")
        if held.height:
            folds.append((held["base"].to_numpy(), _stats(train, held, ppm.max_order)))
    n = sum(len(b) for b, _ in folds)

    def nll(ds):
        return float(sum(-np.log2(np.maximum(_interpolate(b, s[:len(ds)], ds), 1e-300)).sum()
                         for b, s in folds) / n)

    chosen, scores = (), [nll(())]
    for _ in range(ppm.max_order):
        res = minimize(lambda d: nll((*chosen, tuple(d))), np.asarray(START), method="L-BFGS-B",
                       bounds=BOUNDS)
        chosen = (*chosen, tuple(float(x) for x in res.x))
        scores.append(nll(chosen))
    best = min(scores[1:])
    order = next(j for j in range(1, len(scores)) if scores[j] <= best + 1e-4)
    return order, chosen[:order], scores[:order + 1]


def _walks(n_demos: int = 8, steps: int = 300, k: int = 8,
           seed: int = 0) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Moves of a noisy second-order walk over ``k`` places (next = a function of the last two,
    70 %, else a random other place), and a base over the other places falling with |src - dst|
    (not uniform: with a uniform base and every count >= 3, D3+ cancels out of P_1)."""
    rng = np.random.default_rng(seed)
    rule = rng.integers(0, k, (k, k))
    rows = []
    for g in range(n_demos):
        seq = [0, 1]
        while len(seq) < steps + 4:
            nxt = int(rule[seq[-1], seq[-2]]) if rng.random() < 0.7 else int(rng.integers(k))
            seq.append(nxt if nxt != seq[-1] else (nxt + 1) % k)
        for i in range(3, len(seq) - 1):
            rows.append({"group": f"d{g}", "h1": seq[i], "h2": seq[i - 1], "h3": seq[i - 2],
                         "h4": seq[i - 3], "dst": seq[i + 1]})
    src, dst = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    keep = src != dst
    near = 1.0 / np.abs(src - dst).clip(1)
    near = np.where(keep, near, 0.0) / np.where(keep, near, 0.0).sum(axis=1, keepdims=True)
    base = pl.DataFrame({"src": src[keep], "dst": dst[keep], "base": near[keep]})
    return pl.DataFrame(rows), base


def test_choice_matches_the_numeric_gradient_optimiser():
    moves, base = _walks()
    ppm = VariableOrderMarkov(max_order=3, seed=0).fit(moves, base)
    order, discounts, scores = _old_choose(ppm)
    assert ppm.order_ == order == 3
    assert scores[2] < scores[1] - 0.5  # the walk is second order: much to gain there
    # orders 1 and 2 are well determined: the same discounts (order 1 has no value seen once
    # or twice, so D1, D2 have no gradient and stay at START in both)
    np.testing.assert_allclose(np.array(ppm.discounts_[:2]), np.array(discounts[:2]), atol=1e-3)
    # order 3 is nearly flat in alpha (~194, the old optimiser stops 0.3 away): the same NLL,
    # never worse beyond the optimisers' tolerance (1.2e-7 bits worse at order 2, 1.1e-6 better at 3)
    np.testing.assert_allclose(ppm.inner_nll_, scores, atol=1e-5)
    assert all(new <= old + 1e-6 for new, old in zip(ppm.inner_nll_, scores))
    assert ppm.discounts_[2][3] == pytest.approx(discounts[2][3], rel=0.01)


def test_counts_of_deduplicated_moves_are_the_raw_counts():
    moves, _ = _walks(n_demos=2)
    cols = [*history(4), "dst"]
    dedup = moves.group_by(cols).agg(_n=pl.len())
    assert dedup.height < 0.7 * moves.height  # repeats: what the inner folds save
    for (hw, hh), (hw2, hh2) in zip(_counts(moves, 4), _counts(dedup, 4)):
        key = [c for c in hw.columns if c != "c_hw"]
        assert hw.sort(key).equals(hw2.sort(key))
        key = [c for c in hh.columns if c.startswith("h")]
        assert hh.sort(key).equals(hh2.sort(key))


def test_choice_is_reproducible():
    moves, base = _walks(seed=4)
    a, b = (VariableOrderMarkov(max_order=3, seed=0).fit(moves, base) for _ in range(2))
    assert a.order_ == b.order_ and a.discounts_ == b.discounts_  # bit for bit
    # shuffled rows only reorder the float sums
    c = VariableOrderMarkov(max_order=3, seed=0).fit(moves.sample(fraction=1.0, shuffle=True, seed=1), base)
    assert c.order_ == a.order_
    np.testing.assert_allclose(np.array(c.discounts_), np.array(a.discounts_), atol=1e-4)
