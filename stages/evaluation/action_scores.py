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


def _distributions(logf: np.ndarray, weights: np.ndarray, policy, steps: pl.DataFrame
                   ) -> dict[str, np.ndarray]:
    """Each model's (steps, k) distribution. The one-factor models are rows of their
    (already normalised) tables, gathered rather than recomputed from logs."""
    n, k = logf.shape[:2]
    s, ap = eq4.lookup_keys(policy, steps)
    prior = policy.prior_ / policy.prior_.sum()
    return {"eq4": eq4.probabilities(logf, eq4.PAPER), "eq4_fit": eq4.probabilities(logf, weights),
            "state_only": _normalised(policy.given_state_[s]),
            "prev_only": _normalised(policy.given_prev_[ap]),
            "prior": np.broadcast_to(prior, (n, k)), "uniform": np.broadcast_to(1.0 / k, (n, k))}


def _normalised(p: np.ndarray) -> np.ndarray:
    return p / p.sum(axis=1, keepdims=True)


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
    top = p.max(axis=1)
    is_max = p >= top[:, None] * (1 - 1e-12)
    if exclude is not None:
        is_max[rows, exclude] = False
    ties = is_max.sum(axis=1)
    hits = np.where(p_obs >= top * (1 - 1e-12), 1.0 / ties, 0.0)
    return -np.log2((1 - eps) * p_obs + eps / max(k, 1)), hits


def action_sums(policy, weights: np.ndarray, test: pl.DataFrame, eps: float, changes: bool = True,
                extra: dict | None = None) -> dict[str, dict[str, pl.DataFrame]]:
    """``{"action": {model: per-segment sums}, "action_change": {...}}`` for one fold
    (``changes=False``: the first only). ``extra``: more models scored on the same steps,
    ``{name: scorer(part, log factors) -> (steps, k) distribution}`` (``bc_action``), so
    the factors are worked out once for all of them."""
    live = test.filter(pl.col("alive").fill_null(True))
    steps = eq4.frame_steps(live).filter(pl.col("action") < policy.n_primitives_)
    starts = live.group_by("segment").agg(pl.col("frame").min().alias("_f0"))
    steps = steps.join(starts, on="segment").with_columns(  # bootstrap units: segment minutes
        segment=pl.col("segment") * 100_000 + (pl.col("frame") - pl.col("_f0")) // UNIT_FRAMES
    ).sort("demo_id", "client", "segment", "frame")
    units, code = np.unique(steps["segment"].to_numpy(), return_inverse=True)
    metrics = ("action", "action_change") if changes else ("action",)
    names = [*MODELS, *(extra or {})]
    acc = {m: {model: np.zeros((3, len(units))) for model in names} for m in metrics}
    logs = eq4.log_tables(policy)
    for start in range(0, steps.height, CHUNK):
        part = steps.slice(start, CHUNK)
        observed = part["action"].to_numpy().astype(np.int64)
        prev = part["prev_action"].to_numpy().astype(np.int64)
        changed = observed != prev
        seg = code[start:start + part.height]
        logf = eq4.factors(policy, part, logs)
        dists = _distributions(logf, weights, policy, part)
        dists.update({name: scorer(part, logf) for name, scorer in (extra or {}).items()})
        for model, p in dists.items():
            _add(acc["action"][model], seg, *_score(p, observed, eps))
            if changes and changed.any():
                _add(acc["action_change"][model], seg[changed],
                     *_score(p[changed], observed[changed], eps, prev[changed]))
    return {m: {model: _frame(units, a) for model, a in by_model.items()} for m, by_model in acc.items()}


def _add(acc: np.ndarray, seg: np.ndarray, bits: np.ndarray, hits: np.ndarray) -> None:
    n = acc.shape[1]
    acc[0] += np.bincount(seg, minlength=n)
    acc[1] += np.bincount(seg, bits, minlength=n)
    acc[2] += np.bincount(seg, hits, minlength=n)


def _frame(units: np.ndarray, acc: np.ndarray) -> pl.DataFrame:
    """Per-unit sums of the units any step of this metric reached."""
    keep = acc[0] > 0
    steps = acc[0][keep].astype(np.int64)
    return pl.DataFrame({"segment": units[keep].astype(np.int64), "steps": steps,
                         "bits": acc[1][keep], "hits": acc[2][keep], "covered": steps,
                         "unseen": np.zeros(len(steps), np.int64), "seen_bits": acc[1][keep]})
