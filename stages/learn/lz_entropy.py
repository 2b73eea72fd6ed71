"""The Lempel-Ziv estimate of a sequence's entropy rate, and the predictability it allows.

How predictable is a trajectory at best? Song et al. (Science 2010) answer with
the entropy rate estimated as Kontoyiannis et al. (1998) do:

    S = n log2(n) / sum_i L_i

where ``L_i`` is the length of the shortest substring starting at ``i`` that
does not occur anywhere in ``s[:i]`` (``n - i + 1`` when the rest of the
sequence did occur). It converges to the entropy rate of a stationary ergodic
source, slowly and from above on short sequences, so it is an *estimate* of
the floor, not a bound a model must respect. Fano's inequality turns it into
the largest top-1 accuracy any predictor could reach over ``N`` symbols,
``Pi_max`` with ``S = H(Pi_max) + (1 - Pi_max) log2(N - 1)``.

Cost: O(n^2) comparisons in the worst case (a long repeat), compiled; the
evaluate stage estimates one held-out trajectory at a time.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _match_lengths(s: np.ndarray) -> np.ndarray:
    """``L_i`` for every ``i``: 1 + the longest prefix of ``s[i:]`` found inside ``s[:i]``."""
    n = len(s)
    out = np.empty(n, np.int64)
    for i in range(n):
        best = 0
        for j in range(i):
            k = 0
            while i + k < n and j + k < i and s[j + k] == s[i + k]:
                k += 1
            if k > best:
                best = k
        out[i] = best + 1
    return out


def lz_entropy_rate(seq) -> float:
    """Entropy rate in bits per symbol (NaN for fewer than 2 symbols)."""
    s = np.ascontiguousarray(seq, dtype=np.int64)
    n = len(s)
    if n < 2:
        return float("nan")
    return float(n * np.log2(n) / _match_lengths(s).sum())


def max_predictability(rate: float, n_symbols: int) -> float:
    """Fano's ``Pi_max`` for an entropy rate over ``n_symbols`` (1 when the rate is 0; NaN
    for a rate above log2 of the symbols, which no source of them has)."""
    if not np.isfinite(rate) or n_symbols < 2:
        return float("nan") if not np.isfinite(rate) else 1.0
    if rate > np.log2(n_symbols) + 1e-9:
        return float("nan")
    lo, hi = 1.0 / n_symbols, 1.0
    for _ in range(60):  # Fano's right side falls from log2 N at 1/N to 0 at 1
        pi = 0.5 * (lo + hi)
        h = -pi * np.log2(pi) - (1 - pi) * np.log2(1 - pi) if pi < 1 else 0.0
        if h + (1 - pi) * np.log2(n_symbols - 1) > rate:
            lo = pi
        else:
            hi = pi
    return float(0.5 * (lo + hi))
