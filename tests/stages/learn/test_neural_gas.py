"""Neural Gas: estimator contract, gold-reference updates, and properties we can state."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest
from sklearn.cluster import KMeans
from sklearn.metrics import adjusted_rand_score
from sklearn.utils.estimator_checks import parametrize_with_checks

from stages.learn.neural_gas import BatchNeuralGas, NeuralGas, _assign, _online_epoch


def _expected_failures(estimator):
    if isinstance(estimator, BatchNeuralGas):
        # seeding draws from n rows vs sum(weights) rows, so the random streams differ; the
        # weighted update itself is checked against repeated rows below
        return {"check_sample_weight_equivalence_on_dense_data": "random seeding differs"}
    return {}


@parametrize_with_checks([BatchNeuralGas(), NeuralGas()], expected_failed_checks=_expected_failures)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def _gold_batch_epoch(x, w, lam):
    """Exact batch-NG update: full ranks by sorting the whole distance matrix."""
    d2 = ((x[:, None, :] - w[None, :, :]) ** 2).sum(-1)
    ranks = np.argsort(np.argsort(d2, axis=1, kind="stable"), axis=1, kind="stable")
    h = np.exp(-ranks / lam)
    return (h.T @ x) / h.sum(0)[:, None]


def test_batch_epoch_matches_gold_without_truncation():
    rng = np.random.default_rng(1)
    x, w = rng.normal(size=(300, 3)), rng.normal(size=(12, 3))
    ng = BatchNeuralGas(12, rank_tol=1e-300)          # R >= K: nothing truncated
    got = w.copy()
    ng._epoch(x, np.ones(len(x)), got, 4.0)
    np.testing.assert_allclose(got, _gold_batch_epoch(x, w, 4.0), rtol=1e-10, atol=1e-12)


def test_weighted_epoch_equals_repeated_rows():
    """A row of weight 3 pulls like three copies of it: the stage fits unique rows with counts."""
    rng = np.random.default_rng(5)
    x, w = rng.normal(size=(50, 2)), rng.normal(size=(6, 2))
    counts = rng.integers(1, 4, size=50)
    ng = BatchNeuralGas(6, rank_tol=1e-300)
    weighted, repeated = w.copy(), w.copy()
    _, e1 = ng._epoch(x, counts.astype(float), weighted, 2.0)
    _, e2 = ng._epoch(np.repeat(x, counts, axis=0), np.ones(counts.sum()), repeated, 2.0)
    np.testing.assert_allclose(weighted, repeated, rtol=1e-12)
    assert e1 == pytest.approx(e2)


def test_truncation_error_is_bounded_by_rank_tol():
    """Dropping ranks with weight share < rank_tol moves prototypes by a small fraction."""
    rng = np.random.default_rng(2)
    x, w = rng.normal(size=(2000, 2)), rng.normal(size=(200, 2))
    gold = _gold_batch_epoch(x, w, 10.0)
    got = w.copy()
    r, _ = BatchNeuralGas(200, rank_tol=1e-3)._epoch(x, np.ones(len(x)), got, 10.0)
    assert r == math.ceil(10.0 * math.log(1e3)) == 70
    spread = np.abs(x).max()
    assert np.abs(got - gold).max() < 1e-2 * spread


def test_online_step_matches_the_rule():
    """One online step: w_k += eps * exp(-rank_k / lambda) * (x - w_k) for every ranked k."""
    w = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    x = np.array([[0.9, 0.0]])
    got = w.copy()
    # t0 = 0, t_max = 1: lambda = lambda_i = 2, eps = eps_i = 0.5 at the single step
    _online_epoch(x, np.array([0]), got, 0.0, 1.0, 2.0, 0.01, 0.5, 0.005, math.log(1e300))
    ranks = np.array([1, 0, 2])  # distances 0.9, 0.1, 2.1
    want = w + 0.5 * np.exp(-ranks / 2.0)[:, None] * (x - w)
    np.testing.assert_allclose(got, want, rtol=1e-12)


def _blobs(seed=0):
    rng = np.random.default_rng(seed)
    centers = np.array([[0, 0], [10, 0], [0, 10], [10, 10], [5, 5]], float)
    x = np.concatenate([c + 0.3 * rng.normal(size=(400, 2)) for c in centers])
    return x, centers, np.repeat(np.arange(5), 400)


@pytest.mark.parametrize("cls", [BatchNeuralGas, NeuralGas])
def test_recovers_known_mixture(cls):
    """Each true component mean is matched by one prototype within 4 standard errors + bias."""
    x, centers, truth = _blobs()
    ng = cls(5, random_state=0).fit(x)
    d = np.sqrt(((centers[:, None] - ng.cluster_centers_[None]) ** 2).sum(-1))
    assert sorted(d.argmin(1)) == list(range(5))       # one prototype per component
    assert d.min(1).max() < 0.1                         # sd/sqrt(400) = 0.015
    assert adjusted_rand_score(truth, ng.labels_) == 1.0
    np.testing.assert_array_equal(ng.predict(x), ng.labels_)


def test_same_seed_same_prototypes_other_seed_differs():
    rng = np.random.default_rng(3)
    x = rng.uniform(size=(3000, 3))
    a = BatchNeuralGas(40, random_state=7).fit(x).cluster_centers_
    b = BatchNeuralGas(40, random_state=7).fit(x).cluster_centers_
    c = BatchNeuralGas(40, random_state=8).fit(x).cluster_centers_
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_no_dead_prototypes_with_duplicates_and_tight_count():
    """Many repeated rows and as many prototypes as distinct rows: all of them win."""
    rng = np.random.default_rng(4)
    distinct = rng.normal(size=(30, 2))
    x = distinct[rng.integers(0, 30, size=600)]
    x[:30] = distinct                                   # every distinct row present
    for cls, qe in ((BatchNeuralGas, 1e-12), (NeuralGas, 1e-3)):
        ng = cls(30, random_state=0).fit(x)
        assert ng.wins_.min() >= 1
        # batch ends with k-means steps: exactly one prototype per distinct row; the
        # online rule stops with step size 0.005, a small residual pull remains
        assert ng.quantization_error_ < qe


def test_history_and_quantization_error():
    x, _, _ = _blobs(1)
    ng = BatchNeuralGas(5, random_state=0).fit(x)
    lams = [h["lambda"] for h in ng.history_[: ng.max_iter]]
    assert lams[0] == pytest.approx(1.0) and lams[-1] == pytest.approx(0.01)
    assert all(a > b for a, b in zip(lams, lams[1:]))  # annealed
    assert ng.n_iter_ == len(ng.history_) - 1
    _, d2 = _assign(x, ng.cluster_centers_)
    assert ng.quantization_error_ == pytest.approx(d2.mean())
    assert ng.history_[-1]["quantization_error"] == ng.quantization_error_
    assert ng.transform(x[:4]).shape == (4, 5)


@pytest.mark.slow
@pytest.mark.corpus
def test_q2dm1_positions_close_to_kmeans(corpus_dir):
    """On the real q2dm1 positions batch NG is within 5% of KMeans(n_init=10)."""
    from stages.demo.reader import read_demo

    fr = pl.from_arrow(read_demo(corpus_dir / "qase-q2dm1.dm2")["frames"]).filter("valid")
    x = fr.select("origin_x", "origin_y", "origin_z").to_numpy().astype(np.float64)
    assert len(x) > 4000
    k = 240  # the cluster stage's auto count for this demo (ceil(4065 / 17))
    km = KMeans(k, n_init=10, random_state=0).fit(x).inertia_ / len(x)
    ng = BatchNeuralGas(k, random_state=0).fit(x)
    assert ng.quantization_error_ <= 1.05 * km
    assert ng.wins_.min() >= 1
