"""The variable-order Markov model on a planted third-order process."""

from __future__ import annotations

import numpy as np
import polars as pl

from stages.learn.ppm import VariableOrderMarkov, _interpolate
from stages.learn.tables_prob import Smoothing, second_order_table, transition_table

# period 6: A B C A B D. After (A, B) the next is C or D by what came before A: one bit
# the second order cannot know, at 2 of every 6 steps, so H(next | last 2) = 1/3 bit per
# step, and H(next | last 3) = 0.
PERIOD = [0, 1, 2, 0, 1, 3]
XYZ = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [100.0, 100.0, 0.0]])


def _moves(n_demos: int = 6, steps: int = 300) -> pl.DataFrame:
    rows = []
    for d in range(n_demos):
        seq = [PERIOD[(i + d) % 6] for i in range(steps + 4)]
        for i in range(3, steps + 3):
            rows.append({"group": f"d{d}", "segment": d, "frame": i, "h1": seq[i], "h2": seq[i - 1],
                         "h3": seq[i - 2], "h4": seq[i - 3], "dst": seq[i + 1]})
    return pl.DataFrame(rows)


def _base() -> pl.DataFrame:
    src, dst = np.meshgrid(np.arange(4), np.arange(4), indexing="ij")
    keep = src != dst
    return pl.DataFrame({"src": src[keep], "dst": dst[keep], "base": np.full(keep.sum(), 1 / 3)})


def _nll(probs: pl.DataFrame, moves: pl.DataFrame) -> float:
    obs = moves.with_row_index("row").select(pl.col("row").cast(pl.Int64), "dst")
    p = obs.join(probs, on=["row", "dst"], how="left")["p"].fill_null(0.0).to_numpy()
    return float(-np.log2(np.maximum(p, 1e-300)).mean())


def test_ppm_recovers_a_third_order_process_the_second_order_cannot():
    train, test = _moves(), _moves(n_demos=2)
    ppm = VariableOrderMarkov(max_order=4).fit(train, _base())
    assert ppm.order_ >= 3
    assert _nll(ppm.predict_proba(test), test) < 0.05  # H(next | last 3) = 0
    # graph2 as the graph stage builds it, on the same moves
    sm = Smoothing("witten_bell")
    moves = train.select("group", "segment", "frame", pl.col("h2").alias("prev"),
                         pl.col("h1").alias("src"), "dst")
    first, _ = transition_table(moves, XYZ, sm)
    second, _ = second_order_table(moves, first, sm)
    t = test.select(pl.col("h2").alias("prev"), pl.col("h1").alias("src"), "dst")
    p2 = t.join(second.select("prev", "src", "dst", "prob"), on=["prev", "src", "dst"], how="left")
    nll2 = float(-np.log2(p2["prob"].to_numpy()).mean())
    assert nll2 > 1 / 3 - 0.01  # cannot beat H(next | last 2) = 1/3


def test_ppm_rows_sum_to_one_over_the_support():
    train = _moves()
    ppm = VariableOrderMarkov(max_order=3).fit(train, _base())
    p = ppm.predict_proba(train.head(50))
    totals = p.group_by("row").agg(pl.col("p").sum())["p"].to_numpy()
    assert np.allclose(totals, 1.0)
    assert p["row"].n_unique() == 50


def test_interpolation_by_hand():
    # c(h, w) = 3 of c(h) = 4: w seen 3 times, another once (N1 = 1, N3+ = 1); D = (0.5, 1, 1.5),
    # base 0.25: (3 - 1.5 + (0.5 * 1 + 1.5 * 1) * 0.25) / 4
    stats = [np.array([[3.0], [4.0], [1.0], [0.0], [1.0]])]
    d = ((0.5, 1.0, 1.5, 0.0),)
    assert np.isclose(_interpolate(np.array([0.25]), stats, d)[0], 2.0 / 4)
    # the value seen once: (1 - 0.5 + 2 * 0.25) / 4
    once = [np.array([[1.0], [4.0], [1.0], [0.0], [1.0]])]
    assert np.isclose(_interpolate(np.array([0.25]), once, d)[0], 1.0 / 4)
    # an unseen history keeps the base
    assert _interpolate(np.array([0.25]), [np.zeros((5, 1))], d)[0] == 0.25
    # no discount and a strength: the Dirichlet of the graph tables, (3 + 2 * 0.25) / (4 + 2)
    assert np.isclose(_interpolate(np.array([0.25]), stats, ((0.0, 0.0, 0.0, 2.0),))[0], 3.5 / 6)


def test_ppm_falls_back_to_first_order_on_a_first_order_process():
    rng = np.random.default_rng(0)
    p = np.array([[0, 0.8, 0.1, 0.1], [0.1, 0, 0.8, 0.1], [0.1, 0.1, 0, 0.8], [0.8, 0.1, 0.1, 0]])
    rows = []
    for d in range(6):
        seq = [0]
        for _ in range(400):
            seq.append(int(rng.choice(4, p=p[seq[-1]])))
        for i in range(3, len(seq) - 1):
            rows.append({"group": f"d{d}", "h1": seq[i], "h2": seq[i - 1], "h3": seq[i - 2],
                         "h4": seq[i - 3], "dst": seq[i + 1]})
    ppm = VariableOrderMarkov(max_order=4).fit(pl.DataFrame(rows), _base())
    assert ppm.order_ <= 2  # more history only adds variance
