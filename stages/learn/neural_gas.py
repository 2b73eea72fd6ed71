"""Neural Gas vector quantisation (Martinetz et al. 1993) as scikit-learn estimators.

Neural Gas moves *every* prototype towards each sample, weighted by the
prototype's distance rank ``k`` (0 = nearest): ``h_lambda(k) = exp(-k / lambda)``.
The neighbourhood range ``lambda`` and the step size ``epsilon`` are annealed
geometrically, ``p(t) = p_i * (p_f / p_i) ** (t / t_max)``; as ``lambda -> 0`` the
update becomes k-means, while the early soft, rank-based competition lets
prototypes spread over the data instead of sticking in the poor local minima of
k-means. Thurau et al. (2004, 2005) use it to learn waypoints (player positions)
and state prototypes.

Two estimators share one compiled core:

* :class:`NeuralGas` is the original online rule: one sample at a time,
  ``w_k += epsilon(t) * h_lambda(t)(rank_k) * (x - w_k)``.
* :class:`BatchNeuralGas` (Cottrell et al. 2006) replaces the sweep by one
  weighted-mean update per epoch, ``w_k = sum_i h(rank_ik) x_i / sum_i h(rank_ik)``:
  no step size, a handful of epochs, and the cost of a k-means iteration.

Parameters and defaults
-----------------------
``n_prototypes`` (8); ``max_iter`` annealing epochs (10); ``lambda_final`` 0.01;
``rank_tol`` 1e-3 (neighbourhood truncation, below); ``random_state``.

* Online :class:`NeuralGas` keeps the values of Martinetz et al.:
  ``lambda_initial`` 10, ``epsilon_initial`` 0.5, ``epsilon_final`` 0.005,
  prototypes initialised on distinct random samples (``init="random"``).
* :class:`BatchNeuralGas` (used by the cluster stage) starts from k-means++
  seeds (``init="k-means++"``, drawn from a random subsample of ``init_size`` =
  50 x n_prototypes rows so that seeding stays cheap for 10^6 rows), anneals
  from ``lambda_initial`` 1.0, then runs up to ``max_refine`` (10) epochs at
  ``lambda_final`` (k-means steps) until the quantization error improves by
  less than ``tol`` (1e-4, relative). Why 1.0 and not 10: on the q2dm1
  positions (4,065 frames, 400 prototypes) seeded batch NG ends 5-7% above
  ``KMeans(n_init=10)`` with lambda_initial 10, 2-3% with 3 and 0.4-1.1% with 1.
  A wide range pulls the prototypes of thin corridors and ledges inwards (the
  finite-lambda fixed point of NG is not the k-means one) and the refinement
  then settles in a worse minimum; seeding already spreads the prototypes.

A prototype that wins no sample after the last epoch is moved onto the sample
farthest from its prototype (as scikit-learn's k-means relocates empty
clusters), so every prototype wins data when there are enough distinct rows.

Neighbourhood truncation
------------------------
Only the ``R = ceil(lambda * ln(1 / rank_tol))`` nearest ranks are updated.
The weights are geometric, so the neglected share of a sample's total weight is
``sum_{k>=R} e^{-k/lambda} / sum_{k>=0} e^{-k/lambda} = e^{-R/lambda} <= rank_tol``:
each update is perturbed by at most ``rank_tol`` (1e-3) relative to the exact
rule. With the annealing schedule ``R`` shrinks from 70 ranks to 1, so the cost
per sample soon is one pass over the prototypes. Samples are processed one at a
time in compiled code: memory is O(n_prototypes), never an N x K matrix.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, ClusterMixin, TransformerMixin, _fit_context
from sklearn.utils import check_random_state
from sklearn.utils._param_validation import Interval, StrOptions
from sklearn.utils.validation import _check_sample_weight, check_is_fitted, validate_data

from .ng_kernels import _assign, _batch_epoch, _kmeanspp, _online_epoch, _relocate_dead


class _BaseNeuralGas(ClusterMixin, TransformerMixin, BaseEstimator):
    """Shared validation, initialisation, prediction; subclasses implement ``_anneal``."""

    _parameter_constraints: dict = {
        "n_prototypes": [Interval(Integral, 1, None, closed="left")],
        "max_iter": [Interval(Integral, 1, None, closed="left")],
        "lambda_initial": [Interval(Real, 0, None, closed="neither")],
        "lambda_final": [Interval(Real, 0, None, closed="neither")],
        "rank_tol": [Interval(Real, 0, 1, closed="neither")],
        "init": [StrOptions({"k-means++", "random"})],
        "init_size": [Interval(Integral, 1, None, closed="left"), None],
        "random_state": ["random_state"],
    }

    def _init(self, x, sw, rng):
        """Initial prototypes: distinct random samples, or k-means++ on a subsample."""
        n, k = x.shape[0], self.n_prototypes
        if self.init == "random":
            return x[np.sort(rng.choice(n, size=k, replace=False))].copy()
        m = min(n, max(k, self.init_size or 50 * k))
        rows = np.arange(n) if m == n else np.sort(rng.choice(n, size=m, replace=False))
        trials = 2 + int(np.log(k))
        sub = np.ascontiguousarray(x[rows])
        return sub[_kmeanspp(sub, sw[rows], k, rng.random_sample((k, trials)))].copy()

    def _schedule(self, frac):
        return self.lambda_initial * (self.lambda_final / self.lambda_initial) ** frac

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None):
        """Learn ``n_prototypes`` prototypes from ``X`` (n_samples, n_features); returns self."""
        return self._fit(X, None)

    def _fit(self, X, sample_weight):
        X = validate_data(self, X, dtype=[np.float64, np.float32])
        x = np.ascontiguousarray(X, dtype=np.float64)
        sw = _check_sample_weight(sample_weight, x, dtype=np.float64)
        n, k = x.shape[0], self.n_prototypes
        if n < k:
            raise ValueError(f"n_samples={n} should be >= n_prototypes={k}")
        rng = check_random_state(self.random_state)
        w = self._init(x, sw, rng)
        self.history_ = self._anneal(x, sw, w, rng)
        labels, d2 = _relocate_dead(x, w, *_assign(x, w))
        self.cluster_centers_ = w.astype(X.dtype, copy=False)
        self.labels_ = labels
        self.wins_ = np.bincount(labels, minlength=k)
        self.inertia_ = float(sw @ d2)
        self.quantization_error_ = self.inertia_ / float(sw.sum())
        self.n_iter_ = len(self.history_)
        self.history_.append({"epoch": self.n_iter_, "quantization_error": self.quantization_error_})
        return self

    def _centers(self, X):
        check_is_fitted(self)
        X = validate_data(self, X, dtype=[np.float64, np.float32], reset=False)
        return np.ascontiguousarray(X, dtype=np.float64), np.ascontiguousarray(
            self.cluster_centers_, dtype=np.float64)

    def predict(self, X):
        """Index of the nearest prototype of every row of ``X``."""
        return _assign(*self._centers(X))[0]

    def transform(self, X):
        """Euclidean distance of every row to every prototype, (n_samples, n_prototypes)."""
        x, w = self._centers(X)
        d2 = (x * x).sum(1)[:, None] - 2.0 * x @ w.T + (w * w).sum(1)[None, :]
        return np.sqrt(np.maximum(d2, 0.0))

    def score(self, X, y=None):
        """Negative summed squared distance to the nearest prototype (higher is better)."""
        return -float(_assign(*self._centers(X))[1].sum())


class NeuralGas(_BaseNeuralGas):
    """Online Neural Gas (Martinetz, Berkovich and Schulten 1993).

    Parameters
    ----------
    n_prototypes : int, default=8
        Number of prototypes (reference vectors).
    max_iter : int, default=10
        Sweeps over the data; ``t_max = max_iter * n_samples`` update steps.
    lambda_initial, lambda_final : float, default=10.0, 0.01
        Neighbourhood range at the first and the last step.
    epsilon_initial, epsilon_final : float, default=0.5, 0.005
        Step size at the first and the last step.
    rank_tol : float, default=1e-3
        Neighbourhood truncation: ranks whose share of the weight is below it are skipped.
    init : {"random", "k-means++"}, default="random"
    init_size : int or None, default=None
        Rows sampled for k-means++ seeding; None means 50 * n_prototypes.
    random_state : int, RandomState instance or None, default=None
        Seeds the initial prototypes and the sample order.

    Attributes
    ----------
    cluster_centers_ : ndarray (n_prototypes, n_features)
    labels_ : ndarray (n_samples,), winner of every training sample
    wins_ : ndarray (n_prototypes,), training samples won
    inertia_, quantization_error_ : float, summed and mean squared distance to the winner
    n_iter_ : int, epochs run
    history_ : list of dict, per epoch ``lambda``, ``epsilon`` and ``quantization_error``

    Examples
    --------
    >>> import numpy as np
    >>> X = np.r_[np.zeros((50, 2)), np.full((50, 2), 10.0)]
    >>> ng = NeuralGas(n_prototypes=2, random_state=0).fit(X)
    >>> np.sort(ng.cluster_centers_[:, 0]).round(1).tolist()
    [0.0, 10.0]
    """

    _parameter_constraints = {
        **_BaseNeuralGas._parameter_constraints,
        "epsilon_initial": [Interval(Real, 0, 1, closed="right")],
        "epsilon_final": [Interval(Real, 0, 1, closed="right")],
    }

    def __init__(self, n_prototypes=8, *, max_iter=10, lambda_initial=10.0, lambda_final=0.01,
                 epsilon_initial=0.5, epsilon_final=0.005, rank_tol=1e-3, init="random",
                 init_size=None, random_state=None):
        self.n_prototypes = n_prototypes
        self.init = init
        self.init_size = init_size
        self.max_iter = max_iter
        self.lambda_initial = lambda_initial
        self.lambda_final = lambda_final
        self.epsilon_initial = epsilon_initial
        self.epsilon_final = epsilon_final
        self.rank_tol = rank_tol
        self.random_state = random_state

    def _anneal(self, x, sw, w, rng):
        n = x.shape[0]
        t_max = float(self.max_iter * n)
        history = []
        for epoch in range(self.max_iter):
            frac = epoch / self.max_iter
            history.append({"epoch": epoch, "lambda": self._schedule(frac),
                            "epsilon": self.epsilon_initial * (self.epsilon_final / self.epsilon_initial) ** frac,
                            "quantization_error": float(_assign(x, w)[1].mean())})
            _online_epoch(x, rng.permutation(n), w, float(epoch * n), t_max, self.lambda_initial,
                          self.lambda_final, self.epsilon_initial, self.epsilon_final,
                          math.log(1.0 / self.rank_tol))
        return history


class BatchNeuralGas(_BaseNeuralGas):
    """Batch Neural Gas (Cottrell, Hammer, Hasenfuss and Villmann 2006).

    Each epoch sets every prototype to the ``h_lambda(rank)``-weighted mean of
    all samples, with ``lambda`` annealed geometrically from ``lambda_initial``
    (first epoch) to ``lambda_final`` (last epoch, where the update is a k-means
    step). Use it for large data: 10^6 3-d samples x 1,100 prototypes take
    seconds per epoch on one core.

    Parameters
    ----------
    n_prototypes : int, default=8
    max_iter : int, default=10
        Annealing epochs (each one pass over the data).
    max_refine : int, default=10
        Further epochs at ``lambda_final`` (k-means steps) until converged.
    tol : float, default=1e-4
        Refinement stops when the quantization error improves by less than this share.
    lambda_initial, lambda_final : float, default=1.0, 0.01
        Neighbourhood range of the first and the last annealing epoch.
    rank_tol : float, default=1e-3
        Neighbourhood truncation, see the module docstring.
    init : {"k-means++", "random"}, default="k-means++"
    init_size : int or None, default=None
        Rows sampled for k-means++ seeding; None means 50 * n_prototypes.
    random_state : int, RandomState instance or None, default=None

    Attributes
    ----------
    Same as :class:`NeuralGas`; ``history_`` holds per epoch ``lambda``, the
    number of ranks updated and the quantization error before the update.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.r_[np.zeros((50, 2)), np.full((50, 2), 10.0)]
    >>> ng = BatchNeuralGas(n_prototypes=2, random_state=0).fit(X)
    >>> ng.quantization_error_
    0.0
    """

    _parameter_constraints = {
        **_BaseNeuralGas._parameter_constraints,
        "max_refine": [Interval(Integral, 0, None, closed="left")],
        "tol": [Interval(Real, 0, None, closed="left")],
    }

    def __init__(self, n_prototypes=8, *, max_iter=10, max_refine=10, tol=1e-4, lambda_initial=1.0,
                 lambda_final=0.01, rank_tol=1e-3, init="k-means++", init_size=None,
                 random_state=None):
        self.n_prototypes = n_prototypes
        self.init = init
        self.init_size = init_size
        self.max_iter = max_iter
        self.max_refine = max_refine
        self.tol = tol
        self.lambda_initial = lambda_initial
        self.lambda_final = lambda_final
        self.rank_tol = rank_tol
        self.random_state = random_state

    def _epoch(self, x, sw, w, lam):
        """One batch update at range ``lam`` (in place); returns (ranks, error before)."""
        k = w.shape[0]
        r = min(k, math.ceil(lam * math.log(1.0 / self.rank_tol)))
        h = np.exp(-np.arange(r) / lam)
        num = np.zeros_like(w)
        den = np.zeros(k)
        err = _batch_epoch(x, sw, np.ascontiguousarray(w.T), h, num, den) / sw.sum()
        moved = den > 0.0
        w[moved] = num[moved] / den[moved, None]
        return r, err

    @_fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None, sample_weight=None):
        """Learn the prototypes; ``sample_weight`` (e.g. counts of repeated rows) weighs each row."""
        return self._fit(X, sample_weight)

    def _anneal(self, x, sw, w, rng):
        history = []
        for epoch in range(self.max_iter):
            lam = self._schedule(epoch / max(self.max_iter - 1, 1))
            r, err = self._epoch(x, sw, w, lam)
            history.append({"epoch": epoch, "lambda": lam, "ranks": r, "quantization_error": err})
        for epoch in range(self.max_iter, self.max_iter + self.max_refine):
            r, err = self._epoch(x, sw, w, self.lambda_final)
            prev = history[-1]["quantization_error"]
            history.append({"epoch": epoch, "lambda": self.lambda_final, "ranks": r,
                            "quantization_error": err})
            if prev - err <= self.tol * prev:
                break
        return history
