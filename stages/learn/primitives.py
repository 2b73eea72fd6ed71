"""Movement primitives: k-means over the 2005 paper's action vectors.

The vectors (yaw and pitch change, forward/side/up velocity) are z-scored per
dimension, so a degree of turn and a unit of speed weigh by their spread in
the data. MiniBatchKMeans above ``minibatch_above`` rows, else KMeans with
three restarts; at most ``max_fit_rows`` rows (a seeded sample) are fitted,
every row is then labelled with its nearest centroid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl


@dataclass
class Primitives:
    """Fitted centroids (original units) and the scaling they were fitted in."""

    centers: np.ndarray
    mean: np.ndarray
    scale: np.ndarray

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Nearest centroid per row; -1 for rows with NaN/inf or without centroids."""
        labels = np.full(len(x), -1, np.int64)
        finite = np.isfinite(x).all(axis=1)
        if len(self.centers) and finite.any():
            from sklearn.metrics import pairwise_distances_argmin  # loaded only when used

            labels[finite] = pairwise_distances_argmin((x[finite] - self.mean) / self.scale,
                                                       (self.centers - self.mean) / self.scale)
        return labels


def fit_primitives(x: np.ndarray, fit_mask: np.ndarray, *, k: int, minibatch_above: int = 50_000,
                   seed: int = 0, max_fit_rows: int = 0, warn=lambda msg: None
                   ) -> tuple[Primitives, np.ndarray]:
    """k-means on z-scored actions; returns the primitives and a label per row (or -1)."""
    finite = np.isfinite(x).all(axis=1)
    if (~finite).any():
        warn(f"{int((~finite).sum())} action rows with NaN/inf left without a primitive")
    train = x[fit_mask & finite]
    if max_fit_rows and len(train) > max_fit_rows:
        rows = np.sort(np.random.default_rng(seed).choice(len(train), max_fit_rows, replace=False))
        train = train[rows]
    n_distinct = pl.DataFrame(train).n_unique() if len(train) else 0
    want = k
    k = min(k, n_distinct)
    if k < want:
        warn(f"{n_distinct} distinct action vectors, fewer than n_primitives={want}; fitting {k} primitives")
    if k == 0:
        return Primitives(np.empty((0, x.shape[1])), np.zeros(x.shape[1]), np.ones(x.shape[1])), \
            np.full(x.shape[0], -1, np.int64)
    mu, sd = train.mean(0), train.std(0)
    sd[sd == 0] = 1.0
    z = (train - mu) / sd
    km = _kmeans(z, k, minibatch_above, seed)
    centers = np.clip(km.cluster_centers_ * sd + mu, train.min(0), train.max(0))  # clip = float rounding
    prims = Primitives(centers, mu, sd)
    labels = np.full(x.shape[0], -1, np.int64)
    labels[finite] = km.predict((x[finite] - mu) / sd)
    return prims, labels


def _kmeans(z: np.ndarray, k: int, minibatch_above: int, seed: int):
    """scikit-learn's k-means on one OpenMP thread.

    Its Lloyd step adds the threads' partial centroid sums together, so the
    centroids' last bits follow the thread count: a fold fitted in this process
    (every core) and in a pool worker (one thread each) parted by 1e-13, which
    ``bc_action`` reads straight from the centroids. One thread gives the same
    bits in any process and on any machine. sklearn is imported first: a limit
    reaches only the OpenMP runtime already loaded.
    """
    from sklearn.cluster import KMeans, MiniBatchKMeans  # loaded only when fitting
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1, user_api="openmp"):
        if len(z) > minibatch_above:
            return MiniBatchKMeans(k, batch_size=4096, n_init=1, random_state=seed).fit(z)
        return KMeans(k, n_init=3, random_state=seed).fit(z)
