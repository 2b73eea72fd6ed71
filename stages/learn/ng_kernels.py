"""Compiled cores of Neural Gas (see :mod:`stages.learn.neural_gas` for the rules).

One sample at a time against all prototypes, updating only the nearest
``R`` ranks: memory O(n_prototypes), never an N x K matrix.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, fastmath=True)
def _sq_dists(x, wt, buf):
    """Squared distances of one sample to all prototypes (``wt`` is (n_features, K))."""
    k = wt.shape[1]
    for j in range(k):
        buf[j] = 0.0
    for c in range(wt.shape[0]):
        xc = x[c]
        for j in range(k):
            t = xc - wt[c, j]
            buf[j] += t * t


@njit(cache=True, nogil=True)
def _top(buf, dist, idx):
    """Sorted ``len(dist)`` smallest entries of ``buf`` (ties: lower index first).

    One pass with a bounded insertion list: a candidate costs one comparison
    unless it beats the current r-th best (measured faster here than a heap or
    quickselect for the r <= 70 the annealing schedule asks for).
    """
    r = dist.shape[0]
    if r == 1:
        best = 0
        for j in range(1, buf.shape[0]):
            if buf[j] < buf[best]:
                best = j
        dist[0] = buf[best]
        idx[0] = best
        return
    m = 0
    for j in range(buf.shape[0]):
        s = buf[j]
        if m < r:
            p = m
            m += 1
        elif s < dist[r - 1]:
            p = r - 1
        else:
            continue
        while p > 0 and dist[p - 1] > s:
            dist[p] = dist[p - 1]
            idx[p] = idx[p - 1]
            p -= 1
        dist[p] = s
        idx[p] = j


@njit(cache=True, nogil=True)
def _batch_epoch(x, sw, wt, h, num, den):
    """Accumulate one batch-NG epoch into ``num``/``den``; returns the weighted squared error."""
    r = h.shape[0]
    buf = np.empty(wt.shape[1])
    dist = np.empty(r)
    idx = np.empty(r, np.int64)
    err = 0.0
    for i in range(x.shape[0]):
        _sq_dists(x[i], wt, buf)
        _top(buf, dist, idx)
        err += sw[i] * dist[0]
        for q in range(r):
            j = idx[q]
            hw = h[q] * sw[i]
            den[j] += hw
            for c in range(x.shape[1]):
                num[j, c] += hw * x[i, c]
    return err


@njit(cache=True, nogil=True)
def _online_epoch(x, order, w, t0, t_max, lam_i, lam_f, eps_i, eps_f, log_inv_tol):
    """One sweep of the online NG rule over ``x[order]``, steps ``t0 .. t0+len(order)``."""
    k = w.shape[0]
    wt = np.ascontiguousarray(w.T)
    buf = np.empty(k)
    dist = np.empty(k)
    idx = np.empty(k, np.int64)
    for s in range(order.shape[0]):
        frac = (t0 + s) / t_max
        lam = lam_i * (lam_f / lam_i) ** frac
        eps = eps_i * (eps_f / eps_i) ** frac
        r = min(k, int(math.ceil(lam * log_inv_tol)))
        xi = x[order[s]]
        _sq_dists(xi, wt, buf)
        _top(buf, dist[:r], idx[:r])
        for q in range(r):
            step = eps * math.exp(-q / lam)
            j = idx[q]
            for c in range(x.shape[1]):
                wt[c, j] += step * (xi[c] - wt[c, j])
    w[:, :] = wt.T


@njit(cache=True, nogil=True)
def _nearest(x, wt, labels, d2):
    """Winner index and squared distance of every sample."""
    buf = np.empty(wt.shape[1])
    dist = np.empty(1)
    idx = np.empty(1, np.int64)
    for i in range(x.shape[0]):
        _sq_dists(x[i], wt, buf)
        _top(buf, dist, idx)
        labels[i] = idx[0]
        d2[i] = dist[0]


@njit(cache=True, nogil=True)
def _potential(x, sw, c, d2, out):
    """``out = min(d2, |x - x[c]|^2)`` row-wise; returns its ``sw``-weighted sum."""
    total = 0.0
    for i in range(x.shape[0]):
        t = 0.0
        for f in range(x.shape[1]):
            e = x[i, f] - x[c, f]
            t += e * e
        out[i] = min(d2[i], t)
        total += sw[i] * out[i]
    return total


@njit(cache=True, nogil=True)
def _kmeanspp(x, sw, k, u):
    """Greedy k-means++ seeding (Arthur and Vassilvitskii 2007, as in scikit-learn).

    Each step draws ``L = u.shape[1]`` candidates with probability proportional
    to (weight x) the squared distance to the nearest seed and keeps the one that lowers
    the potential most; ``u`` holds the (k, L) uniforms. O(n k L) time, O(n) memory.
    """
    n = x.shape[0]
    chosen = np.empty(k, np.int64)
    cum = np.cumsum(sw)
    chosen[0] = min(np.searchsorted(cum, u[0, 0] * cum[-1], side="right"), n - 1)
    d2 = np.full(n, np.inf)
    total = _potential(x, sw, chosen[0], d2, d2)
    tmp = np.empty(n)
    for s in range(1, k):
        acc = 0.0
        for i in range(n):
            acc += sw[i] * d2[i]
            cum[i] = acc
        best, best_pot = -1, np.inf
        for trial in range(u.shape[1]):
            if total <= 0.0:  # fewer distinct rows than seeds
                cand = (chosen[s - 1] + 1) % n
            else:
                cand = min(np.searchsorted(cum, u[s, trial] * total, side="right"), n - 1)
            pot = _potential(x, sw, cand, d2, tmp)
            if pot < best_pot:
                best, best_pot = cand, pot
        chosen[s] = best
        total = _potential(x, sw, best, d2, d2)
    return chosen


def _assign(x, w):
    labels = np.empty(x.shape[0], np.int64)
    d2 = np.empty(x.shape[0])
    _nearest(x, np.ascontiguousarray(w.T), labels, d2)
    return labels, d2


def _relocate_dead(x, w, labels, d2, rounds=10):
    """Move prototypes that win nothing onto the farthest distinct samples (in place).

    A moved prototype can take the last sample of another one, so this repeats
    (a few rounds at most) until every prototype wins or no sample is left over.
    """
    for _ in range(rounds):
        dead = np.flatnonzero(np.bincount(labels, minlength=w.shape[0]) == 0)
        if dead.size == 0:
            break
        chosen: list[int] = []
        for i in np.argsort(-d2, kind="stable"):
            if d2[i] == 0.0 or len(chosen) == dead.size:
                break
            if not any(np.array_equal(x[i], x[c]) for c in chosen):
                chosen.append(int(i))
        if not chosen:
            break
        w[dead[: len(chosen)]] = x[chosen]
        labels, d2 = _assign(x, w)
    return labels, d2
