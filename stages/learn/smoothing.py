"""Hierarchical smoothing: a conditional table that backs off to a base measure.

Counts ``c(h, w)`` of value ``w`` after history ``h`` become a distribution
over the *support* of ``h`` (every ``w`` the base gives weight), mixed with the
base distribution ``b(w | h)`` of the level below:

* Dirichlet: ``P(w | h) = (c(h, w) + alpha b(w | h)) / (c(h) + alpha)``;
* Witten-Bell: the same with ``alpha = T(h)``, the number of distinct values
  seen after ``h``: a history that kept producing new values trusts its counts
  less. No parameter.

A history never seen (``c(h) = 0``) gets exactly its base, so each level is
used exactly when the levels above have no data; a history with data mixes.
``alpha`` of the Dirichlet is chosen by :func:`fit_alpha`: the value on a grid
(0.1 ... 1000) that maximises the leave-one-group-out likelihood of the
training counts (groups are demos; a map with a single demo uses minutes of
its segments), so no held-out frame ever tunes it. With fewer than three
groups there is nothing to fit on and the table uses Witten-Bell instead.

Tables are long polars frames: ``support`` has the history columns, the value
column and ``base`` (summing to 1 per history); ``counts`` has the history
columns, the value column and ``count``. The result adds ``count`` (0 where
unseen) and ``prob``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import polars as pl

METHODS = ("dirichlet", "witten_bell")
ALPHA_GRID = tuple(float(a) for a in np.logspace(-1, 3, 21))
MIN_GROUPS = 3  # leave-one-out over two groups is one guess each way: too noisy to fit on


def _with_counts(support: pl.DataFrame, counts: pl.DataFrame, keys: Sequence[str]) -> pl.DataFrame:
    keys = list(keys)
    c = counts.select(*keys, pl.col("count").cast(pl.Float64)).group_by(keys).agg(pl.col("count").sum())
    c = c.cast({k: support.schema[k] for k in keys})
    out = support.join(c, on=keys, how="left").with_columns(pl.col("count").fill_null(0.0))
    missing = c.join(support.select(keys), on=keys, how="anti")
    if missing.height:  # counts outside the support would be lost: a caller's bug
        raise ValueError(f"{missing.height} counted (history, value) pairs lie outside the support")
    return out


def smooth(support: pl.DataFrame, counts: pl.DataFrame, given: Sequence[str], value: str,
           method: str = "dirichlet", alpha: float = 1.0) -> pl.DataFrame:
    """``support`` with ``count`` and the smoothed ``prob`` of ``value`` given ``given``."""
    if method not in METHODS:
        raise ValueError(f"smoothing method must be one of {METHODS}, not {method!r}")
    given = list(given)
    df = _with_counts(support, counts, [*given, value])
    total = pl.col("count").sum().over(given) if given else pl.col("count").sum()
    if method == "witten_bell":
        strength = (pl.col("count") > 0).sum().over(given) if given else (pl.col("count") > 0).sum()
    else:
        strength = pl.lit(float(alpha))
    strength = strength.cast(pl.Float64)
    prob = (pl.when(total > 0)
            .then((pl.col("count") + strength * pl.col("base")) / (total + strength))
            .otherwise(pl.col("base")))
    return df.with_columns(prob=prob)


def loo_nll(support: pl.DataFrame, grouped: pl.DataFrame, given: Sequence[str], value: str,
            alphas: Sequence[float]) -> np.ndarray:
    """Leave-one-group-out mean NLL (nats per count) of Dirichlet smoothing, per alpha.

    ``grouped`` holds counts per ``group``: each group's counts are scored
    against the table built from all other groups (same support and base).
    """
    given, keys = list(given), [*list(given), value]
    g = grouped.select("group", *keys, pl.col("count").cast(pl.Float64))
    g = g.cast({k: support.schema[k] for k in keys}).group_by("group", *keys).agg(pl.col("count").sum())
    hw = g.group_by(keys).agg(pl.col("count").sum().alias("c_hw"))
    h = (g.group_by(given).agg(pl.col("count").sum().alias("c_h")) if given
         else g.select(pl.col("count").sum().alias("c_h")))
    gh = (g.group_by("group", *given).agg(pl.col("count").sum().alias("c_gh")) if given
          else g.group_by("group").agg(pl.col("count").sum().alias("c_gh")))
    rows = g.join(hw, on=keys).join(support.select(*keys, "base"), on=keys, how="left")
    rows = rows.join(h, on=given) if given else rows.join(h, how="cross")
    rows = rows.join(gh, on=["group", *given]).sort("group", *keys)  # a fixed order of summing
    c = rows["count"].to_numpy()
    rest_hw = rows["c_hw"].to_numpy() - c
    rest_h = rows["c_h"].to_numpy() - rows["c_gh"].to_numpy()
    base = rows["base"].fill_null(0.0).to_numpy()
    out = np.empty(len(alphas))
    total = c.sum()
    for i, a in enumerate(alphas):
        p = np.where(rest_h > 0, (rest_hw + a * base) / np.maximum(rest_h + a, 1e-300), base)
        out[i] = -(c * np.log(np.maximum(p, 1e-300))).sum() / total if total else np.nan
    return out


def fit_alpha(support: pl.DataFrame, grouped: pl.DataFrame, given: Sequence[str], value: str,
              alphas: Sequence[float] = ALPHA_GRID) -> tuple[float | None, float]:
    """The grid alpha with the lowest leave-one-group-out NLL, and that NLL (nats/count).

    With fewer than ``MIN_GROUPS`` groups there is nothing to fit on: None is
    returned (the caller falls back to Witten-Bell) with a NaN score.
    """
    if grouped.select("group").n_unique() < MIN_GROUPS:
        return None, float("nan")
    nll = loo_nll(support, grouped, given, value, alphas)
    i = int(np.nanargmin(nll))
    return float(alphas[i]), float(nll[i])
