"""Confidence intervals by resampling held-out trajectories (segments), seeded.

Steps of one trajectory are not independent (a player who takes a rare route
takes it for many steps), so the unit of resampling is the held-out segment
(a minute of it, for long segments), never the step. A metric that is a mean over steps is a ratio of per-segment
sums, sum(bits) / sum(steps); each replicate draws the segments with
replacement (multinomial weights) and recomputes that ratio. Intervals are the
2.5 and 97.5 percentiles of ``B`` replicates. Every model of one (map, metric)
is resampled with the *same* weights, so the difference between two models
gets a paired interval: the verdict "better" or "worse" needs the paired
interval to exclude 0, else "within noise".
"""

from __future__ import annotations

import zlib

import numpy as np

DEFAULT_B = 1000
LEVEL = 0.95
UNIT_FRAMES = 600  # a minute at 10 Hz: long segments are resampled by the minute
MIN_UNITS = 2


def weights(n_units: int, b: int, seed: int, *key: str) -> np.ndarray:
    """(b, n_units) multinomial resampling counts, seeded by ``seed`` and ``key``."""
    rng = np.random.default_rng([seed, *(zlib.crc32(k.encode()) for k in key)])
    if n_units == 0:
        return np.zeros((b, 0))
    return rng.multinomial(n_units, np.full(n_units, 1.0 / n_units), size=b).astype(np.float64)


def segment_weights(n_units: int, b: int, seed: int, *key: str) -> np.ndarray:
    """:func:`weights` for held-out segments; no replicates below two segments: one segment
    has no spread to resample, its "interval" would be a point and every verdict a finding.
    The interval is then NaN and the verdict ``no interval``."""
    return weights(n_units, b if n_units >= MIN_UNITS else 0, seed, *key)


def ratio_replicates(w: np.ndarray, num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """sum(w * num) / sum(w * den) per replicate (NaN where a replicate has no steps)."""
    d = w @ np.asarray(den, np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(d > 0, (w @ np.asarray(num, np.float64)) / d, np.nan)


def interval(replicates: np.ndarray, level: float = LEVEL) -> tuple[float, float]:
    """Percentile interval of the finite replicates (NaN, NaN without any)."""
    r = replicates[np.isfinite(replicates)]
    if not len(r):
        return float("nan"), float("nan")
    lo, hi = np.quantile(r, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)


def basic_interval(value: float, replicates: np.ndarray, level: float = LEVEL) -> tuple[float, float]:
    """The basic (reverse-percentile) interval, for a statistic the resampling biases
    (a divergence grows on any resample: its percentile interval misses the estimate)."""
    lo, hi = interval(replicates, level)
    if not np.isfinite(lo):
        return lo, hi
    return max(2 * value - hi, 0.0), max(2 * value - lo, 0.0)


def verdict(diff_lo: float, diff_hi: float, lower_is_better: bool = True) -> str:
    """``better`` / ``worse`` when the paired interval of (model - baseline) excludes 0."""
    if not (np.isfinite(diff_lo) and np.isfinite(diff_hi)):
        return "no interval"
    if diff_hi < 0:
        return "better" if lower_is_better else "worse"
    if diff_lo > 0:
        return "worse" if lower_is_better else "better"
    return "within noise"
