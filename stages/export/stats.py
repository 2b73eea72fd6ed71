"""``meta/stats.json``: each feature's min, max, mean, std and count, one data file at a time.

Files are merged with Chan et al.'s pairwise update of (count, mean, M2), which stays
exact in float64 where a running sum of squares would cancel (positions are thousands of
units with spreads of hundreds). NaN components (a frame without a waypoint) are left
out of their component's figures, as polars' ``mean`` leaves nulls out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Moments:
    """Running figures of one feature, per component."""

    count: np.ndarray | None = None
    mean: np.ndarray | None = None
    m2: np.ndarray | None = None
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    rows: int = 0

    def add(self, values: np.ndarray) -> None:
        """Merge a file's rows (shape ``(rows,)`` or ``(rows, components)``)."""
        x = np.asarray(values, np.float64).reshape(len(values), -1)
        if not np.isnan(x).any():  # (the common case: no masks)
            n = np.full(x.shape[1], float(len(x)))
            mean = x.mean(axis=0) if len(x) else np.zeros(x.shape[1])
            m2 = ((x - mean) ** 2).sum(axis=0)
            lo, hi = x.min(axis=0, initial=np.inf), x.max(axis=0, initial=-np.inf)
        else:
            ok = ~np.isnan(x)
            n = ok.sum(axis=0).astype(np.float64)
            mean = np.divide(np.where(ok, x, 0.0).sum(axis=0), n, out=np.zeros_like(n),
                             where=n > 0)
            m2 = (np.where(ok, x - mean, 0.0) ** 2).sum(axis=0)
            lo = np.where(ok, x, np.inf).min(axis=0, initial=np.inf)
            hi = np.where(ok, x, -np.inf).max(axis=0, initial=-np.inf)
        self.rows += len(x)
        if self.count is None:
            self.count, self.mean, self.m2, self.lo, self.hi = n, mean, m2, lo, hi
            return
        total = self.count + n
        delta = mean - self.mean
        w = np.divide(n, total, out=np.zeros_like(n), where=total > 0)
        self.mean = self.mean + delta * w
        self.m2 = self.m2 + m2 + delta ** 2 * self.count * w
        self.count = total
        self.lo, self.hi = np.minimum(self.lo, lo), np.maximum(self.hi, hi)

    def to_dict(self) -> dict[str, list[float] | list[int]]:
        """LeRobot's entry: lists per component (``count``: the rows, as LeRobot's ``[N]``)."""
        if self.count is None:
            return {"min": [], "max": [], "mean": [], "std": [], "count": [0]}
        have = self.count > 0
        std = np.sqrt(np.divide(self.m2, self.count, out=np.zeros_like(self.m2), where=have))
        nan = np.full_like(self.mean, np.nan)
        return {"min": _floats(np.where(have, self.lo, nan)),
                "max": _floats(np.where(have, self.hi, nan)),
                "mean": _floats(np.where(have, self.mean, nan)),
                "std": _floats(np.where(have, std, nan)), "count": [self.rows]}


def _floats(a: np.ndarray) -> list[float | None]:
    """JSON has no NaN: a component with no value at all is ``null``."""
    return [None if np.isnan(v) else float(v) for v in a]


@dataclass
class Stats:
    """The moments of every feature of the export, by feature key."""

    features: dict[str, Moments] = field(default_factory=dict)

    def add(self, columns: dict[str, np.ndarray]) -> None:
        for key, values in columns.items():
            self.features.setdefault(key, Moments()).add(values)

    def to_dict(self) -> dict[str, dict]:
        return {key: m.to_dict() for key, m in self.features.items()}
