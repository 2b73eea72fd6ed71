"""Held-out action prediction: eq. 4 against the factors it is made of.

Per living held-out frame with a predecessor and a later different state
(``stages.learn.eq4.frame_steps``), every model gives a distribution over the
``k`` primitives of the fold's own vocabulary:

* ``eq4``: P(s'|s,a) P(a|s) P(a|a_prev) / P(a), the paper's weights (all 1);
* ``eq4_fit``: the same factors with log-linear weights fitted on the training
  demos (an inner split, never the fold's test frames);
* ``state_only`` P(a|s), ``prev_only`` P(a|a_prev), ``prior`` P(a), ``uniform`` 1/k.

``action_*`` scores every such frame; ``action_change_*`` only frames whose
primitive differs from the previous one, each model renormalised over the
other ``k - 1`` (as the prototype metrics are over changes). Steps are taken
in chunks, so memory stays bounded on any number of test frames.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from stages.learn import eq4

from .bootstrap import UNIT_FRAMES

MODELS = ("eq4", "eq4_fit", "state_only", "prev_only", "prior", "uniform")
CHUNK = 4096


def _distributions(logf: np.ndarray, weights: np.ndarray) -> dict[str, np.ndarray]:
    k = logf.shape[1]
    single = {name: eq4.probabilities(logf[..., i:i + 1], (1.0,))
              for name, i in (("state_only", 1), ("prev_only", 2))}
    prior = eq4.probabilities(-logf[..., 3:4], (1.0,))
    return {"eq4": eq4.probabilities(logf, eq4.PAPER), "eq4_fit": eq4.probabilities(logf, weights),
            **single, "prior": prior, "uniform": np.full((len(logf), k), 1.0 / k)}


def _score(p: np.ndarray, observed: np.ndarray, eps: float, exclude: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray]:
    n, k = p.shape
    rows = np.arange(n)
    if exclude is not None:  # renormalise over the primitives other than the previous one
        p = p.copy()
        p[rows, exclude] = 0.0
        p /= np.maximum(p.sum(axis=1, keepdims=True), 1e-300)
        k = k - 1
    p_obs = p[rows, observed]
    is_max = p >= p.max(axis=1, keepdims=True) * (1 - 1e-12)
    if exclude is not None:
        is_max[rows, exclude] = False
    hits = np.where(is_max[rows, observed], 1.0 / is_max.sum(axis=1), 0.0)
    return -np.log2((1 - eps) * p_obs + eps / max(k, 1)), hits


def action_sums(policy, weights: np.ndarray, test: pl.DataFrame, eps: float
                ) -> dict[str, dict[str, pl.DataFrame]]:
    """``{"action": {model: per-segment sums}, "action_change": {...}}`` for one fold."""
    live = test.filter(pl.col("alive").fill_null(True))
    steps = eq4.frame_steps(live).filter(pl.col("action") < policy.n_primitives_)
    starts = live.group_by("segment").agg(pl.col("frame").min().alias("_f0"))
    steps = steps.join(starts, on="segment").with_columns(  # bootstrap units: segment minutes
        segment=pl.col("segment") * 100_000 + (pl.col("frame") - pl.col("_f0")) // UNIT_FRAMES
    ).sort("demo_id", "client", "segment", "frame")
    out: dict[str, dict[str, list[pl.DataFrame]]] = {"action": {}, "action_change": {}}
    for start in range(0, steps.height, CHUNK):
        part = steps.slice(start, CHUNK)
        observed = part["action"].to_numpy().astype(np.int64)
        prev = part["prev_action"].to_numpy().astype(np.int64)
        changed = observed != prev
        seg = part["segment"].to_numpy()
        for model, p in _distributions(eq4.factors(policy, part), weights).items():
            bits, hits = _score(p, observed, eps)
            out["action"].setdefault(model, []).append(_sums(seg, bits, hits))
            if changed.any():
                b, h = _score(p[changed], observed[changed], eps, prev[changed])
                out["action_change"].setdefault(model, []).append(_sums(seg[changed], b, h))
    return {metric: {m: _merge(parts) for m, parts in by_model.items()}
            for metric, by_model in out.items()}


def _sums(seg: np.ndarray, bits: np.ndarray, hits: np.ndarray) -> pl.DataFrame:
    return (pl.DataFrame({"segment": seg, "bits": bits, "hits": hits})
            .group_by("segment").agg(pl.len().alias("steps"), pl.col("bits").sum(),
                                     pl.col("hits").sum()))


def _merge(parts: list[pl.DataFrame]) -> pl.DataFrame:
    df = pl.concat(parts).group_by("segment").agg(pl.col("steps").sum(), pl.col("bits").sum(),
                                                  pl.col("hits").sum())
    return df.with_columns(covered=pl.col("steps"), unseen=pl.lit(0, pl.Int64),
                           seen_bits=pl.col("bits"))
