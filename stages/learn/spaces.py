"""The spaces prototypes live in: situations (2004) and states (2005).

Each space is fitted on training frames (which items exist, which scale) and
then turns any frames, training or held out, into the same coordinates, so
the cluster stage and the evaluate stage's refits can never drift apart.

* :class:`SituationSpace`: health and armor divided by ``scale`` (100 points
  weigh like one item) and one 0/1 column per item seen in training;
* :class:`StateSpace`: the 5-d state (x, y, z, has_weapon, armor), z-scored per
  dimension except that x, y, z share one scale, so distances stay isotropic.
"""

from __future__ import annotations

import math

import numpy as np
import polars as pl

XYZ = ("x", "y", "z")


class SituationSpace:
    """health / scale, armor / scale, one 0/1 dimension per item of the fitted inventories."""

    def __init__(self, scale: float = 100.0) -> None:
        self.scale = scale

    def fit(self, states: pl.DataFrame) -> SituationSpace:
        self.items_ = sorted(set(states["inventory"].explode().drop_nulls().to_list()))
        return self

    @property
    def features_(self) -> list[str]:
        return ["health", "armor", *self.items_]

    def transform(self, states: pl.DataFrame) -> np.ndarray:
        cols = [pl.col("health").cast(pl.Float64) / self.scale,
                pl.col("armor").cast(pl.Float64) / self.scale]
        cols += [pl.col("inventory").list.contains(it).cast(pl.Float64).alias(f"_i{i}")
                 for i, it in enumerate(self.items_)]
        return states.select(cols).to_numpy().astype(np.float64)

    def to_original(self, x: np.ndarray) -> np.ndarray:
        """Prototypes back in game units (health and armor points, item shares)."""
        out = np.array(x, dtype=np.float64, copy=True)
        out[:, :2] *= self.scale
        return out

    def from_original(self, x: np.ndarray) -> np.ndarray:
        out = np.array(x, dtype=np.float64, copy=True)
        out[:, :2] /= self.scale
        return out


class StateSpace:
    """(x, y, z, has_weapon, armor), centred and scaled on the fitted frames."""

    COLUMNS = (*XYZ, "has_weapon", "armor")

    def raw(self, states: pl.DataFrame) -> np.ndarray:
        return states.select(*XYZ, pl.col("has_weapon").cast(pl.Float64),
                             pl.col("armor").cast(pl.Float64)).to_numpy().astype(np.float64)

    def fit(self, states: pl.DataFrame) -> StateSpace:
        x = self.raw(states)
        ok = np.isfinite(x).all(axis=1)
        mu = x[ok].mean(0) if ok.any() else np.zeros(5)
        sd = x[ok].std(0) if ok.any() else np.ones(5)
        sd[:3] = math.sqrt(float((sd[:3] ** 2).mean()))
        sd[sd == 0] = 1.0
        self.mean_, self.scale_ = mu, sd
        return self

    def transform(self, states: pl.DataFrame) -> np.ndarray:
        return (self.raw(states) - self.mean_) / self.scale_

    def to_original(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(z, np.float64) * self.scale_ + self.mean_

    def from_original(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, np.float64) - self.mean_) / self.scale_
