"""Eq. 4 of the 2005 paper as a distribution over primitives, and its log-linear weights.

    P(a | s, s', a_prev) ∝ P(s' | s, a)^w1 P(a | s)^w2 P(a | a_prev)^w3 / P(a)^w4

The paper's weights are all 1. Fitting them (``fit_for_map``) asks how much
each smoothed factor should count: the training demos are split into inner
folds (segments, then minutes of segments, where the demos cannot make them),
each fold's frames are scored by factors counted on the others, and the
weights maximise the likelihood of the primitives over all of them, so the fit
never scores a frame its factors were counted on. Weights are bounded to [0, 4];
(0, 0, 1, 0) is P(a | a_prev) alone, so on data like its training data the fit
can only match or beat that baseline.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import polars as pl


PAPER = (1.0, 1.0, 1.0, 1.0)
TRAJ = ("demo_id", "client", "segment")
MAX_FIT_STEPS = 12_000
MIN_FIT_STEPS = 500     # fewer validation steps than this: the paper's weights
MIN_TRAIN_SHARE = 0.1   # an inner fold whose factors count < 10% of the frames says nothing
INNER_FOLDS = 3
BLOCK_FRAMES = 600      # a minute at 10 Hz: the last resort of inner-fold groups
_LOG_ZERO = -1e3        # log 0 (:func:`_log`)


def frame_steps(frames: pl.DataFrame, state: str = "state", action: str = "primitive") -> pl.DataFrame:
    """Per frame ``t`` with a predecessor and a later different state: ``state`` s_t,
    ``next_state`` s' (the next *different* state of the trajectory, the subgoal the
    primitive heads for), ``action`` a_t and ``prev_action`` a_{t-1}; with ``segment``."""
    over = list(TRAJ)
    nxt = pl.col(state).shift(-1).over(over)
    nxt = pl.when(nxt != pl.col(state)).then(nxt).otherwise(None).backward_fill().over(over)
    return (frames.sort(over + ["frame"])
            .select(*TRAJ, "frame", pl.col(state).alias("state"), nxt.alias("next_state"),
                    pl.col(action).alias("action"),
                    pl.col(action).shift(1).over(over).alias("prev_action"))
            .drop_nulls(["next_state", "prev_action", "action", "state"]))


def _forward_rows(policy, s: np.ndarray, s_next: np.ndarray, table: np.ndarray | None = None,
                  missing: float = 0.0) -> np.ndarray:
    """``F[i, a] = P(s_next[i] | s[i], a)`` (``missing`` for a pair off the state graph);
    rows of ``table`` (one per edge, as ``policy.forward_``) instead when given."""
    n = policy.n_states_
    keys = policy.edge_src_.astype(np.int64) * n + policy.edge_dst_
    q = s * n + s_next
    e = np.searchsorted(keys, q)
    ok = (e < len(keys)) & (keys[np.minimum(e, max(len(keys) - 1, 0))] == q) if len(keys) \
        else np.zeros(len(q), bool)
    out = np.full((len(q), policy.n_primitives_), missing)
    out[ok] = (policy.forward_ if table is None else table)[e[ok]]
    return out


def lookup_keys(policy, steps: pl.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Row indices of ``state`` (a trapped or unknown state replaced by its fallback)
    and ``prev_action`` into the policy's tables."""
    ns, k = policy.n_states_, policy.n_primitives_
    s = steps["state"].to_numpy().astype(np.int64)
    inside = (s >= 0) & (s < ns)
    s = np.where(inside, policy.fallback_[np.clip(s, 0, max(ns - 1, 0))], 0)
    ap = np.clip(steps["prev_action"].to_numpy().astype(np.int64), 0, k - 1)
    return s, ap


def _log(p: np.ndarray) -> np.ndarray:
    """log p with log 0 = -1000: a zero factor vetoes without NaNs in the products."""
    out = np.full(p.shape, _LOG_ZERO)
    np.log(p, out=out, where=p > 0)
    return out


class LogTables(NamedTuple):
    """The policy's tables as eq. 4's log factors (``_log``), for a caller that scores many
    steps with one policy: a gather of logs, not a log per step and primitive."""

    forward: np.ndarray
    given_state: np.ndarray
    given_prev: np.ndarray
    neg_prior: np.ndarray


def log_tables(policy) -> LogTables:
    return LogTables(_log(policy.forward_), _log(policy.given_state_), _log(policy.given_prev_),
                     -_log(np.asarray(policy.prior_, np.float64)))


def factors(policy, steps: pl.DataFrame, logs: LogTables | None = None) -> np.ndarray:
    """Log factors of eq. 4 per step and primitive, shape (steps, k, 4):
    log P(s'|s,a), log P(a|s), log P(a|a_prev), -log P(a). A state the policy
    replaces by its fallback (a trapped or unknown one) is looked up as that one.
    ``logs`` (:func:`log_tables` of ``policy``): the same values, gathered."""
    ns, k = policy.n_states_, policy.n_primitives_
    s, ap = lookup_keys(policy, steps)
    s_next = np.clip(steps["next_state"].to_numpy().astype(np.int64), 0, max(ns - 1, 0))
    out = np.empty((len(s), k, 4))
    if logs is not None:
        out[..., 0] = _forward_rows(policy, s, s_next, logs.forward, _LOG_ZERO)
        out[..., 1] = logs.given_state[s]
        out[..., 2] = logs.given_prev[ap]
        out[..., 3] = logs.neg_prior
        return out
    out[..., 0] = _log(_forward_rows(policy, s, s_next))
    out[..., 1] = _log(policy.given_state_[s])
    out[..., 2] = _log(policy.given_prev_[ap])
    out[..., 3] = -_log(np.broadcast_to(policy.prior_, (len(s), k)))
    return out


def probabilities(logf: np.ndarray, weights=PAPER) -> np.ndarray:
    """Row-normalised eq. 4 from log factors and weights (steps, k)."""
    z = logf @ np.asarray(weights, np.float64)
    z -= z.max(axis=1, keepdims=True)
    p = np.exp(z)
    return p / p.sum(axis=1, keepdims=True)


def fit_weights(logf: np.ndarray, observed: np.ndarray, sample_weight: np.ndarray | None = None
                ) -> tuple[np.ndarray, float]:
    """Weights maximising the (weighted) log-likelihood of ``observed`` primitives;
    returns (w, weighted NLL in bits per step)."""
    from scipy.optimize import minimize  # loaded only when fitting

    rows = np.arange(len(observed))
    sw = np.ones(len(observed)) if sample_weight is None else np.asarray(sample_weight, np.float64)
    sw = sw / sw.sum()

    def nll(w: np.ndarray) -> tuple[float, np.ndarray]:
        z = logf @ w
        zmax = z.max(axis=1, keepdims=True)
        ez = np.exp(z - zmax)
        norm = ez.sum(axis=1)
        p = ez / norm[:, None]
        value = -(sw * (z[rows, observed] - zmax[:, 0] - np.log(norm))).sum()
        grad = -(sw[:, None] * (logf[rows, observed] - np.einsum("nk,nkf->nf", p, logf))).sum(axis=0)
        return float(value), grad

    res = minimize(nll, np.asarray(PAPER), jac=True, method="L-BFGS-B", bounds=[(0.0, 4.0)] * 4)
    return np.asarray(res.x), float(res.fun / np.log(2))


def _inner_folds(train: pl.DataFrame, key: str, build, seed: int
                 ) -> tuple[list[np.ndarray], list[np.ndarray], int, list[pl.DataFrame]]:
    """Log factors and observed primitives of each inner fold's held-out steps
    (groups of ``key`` dealt into ``INNER_FOLDS``), scored by a policy built
    from the other groups; how many folds trained on too little; and the steps."""
    groups = np.sort(train[key].unique().to_numpy())
    order = np.random.default_rng(seed).permutation(groups)
    k = min(INNER_FOLDS, len(groups))
    logs, observed, skipped, kept = [], [], 0, []
    for f in range(k):
        held = order[f::k].tolist()
        is_val = train[key].is_in(held)
        steps = frame_steps(train.filter(is_val))
        if not steps.height:
            continue
        if (~is_val).sum() < MIN_TRAIN_SHARE * train.height:  # factors from almost nothing
            skipped += 1
            continue
        policy = build(train.filter(~is_val))
        steps = steps.filter(pl.col("action") < policy.n_primitives_)
        if steps.height > MAX_FIT_STEPS // k:
            steps = steps.sample(MAX_FIT_STEPS // k, seed=seed).sort(*TRAJ, "frame")
        if steps.height:
            logs.append(factors(policy, steps))
            observed.append(steps["action"].to_numpy().astype(np.int64))
            kept.append(steps)
    return logs, observed, skipped, kept


def fit_for_map(train: pl.DataFrame, build, seed: int = 0, inner: list | None = None
                ) -> tuple[np.ndarray, dict]:
    """Fitted eq. 4 weights of one map from its training rows.

    ``build(rows) -> BayesPolicy`` makes the policy from training rows (the
    caller's tables and smoothing). The training demos are dealt into
    ``INNER_FOLDS`` seeded groups; each group's steps are scored by the policy
    built from the others, and the weights are fitted on all of them at once:
    every training demo is validation once, never for a policy that counted
    it. When the demos cannot make such folds (one demo, or one demo holding
    nearly every frame beside a few short ones), the groups are the training
    segments instead, then minutes of them (``BLOCK_FRAMES``), still never a
    held-out frame of the caller. Returns the weights and what the fit saw;
    ``inner``, when given, receives each inner fold's ``(steps, log factors)``, so a
    model stacked on the factors (``bc_action``) needs no policy of its own.
    """
    tried = []
    minute = (pl.col("frame") - pl.col("frame").min().over(TRAJ)) // BLOCK_FRAMES
    train = train.with_columns(_block=pl.col("segment").cast(pl.String) + ":" + minute.cast(pl.String))
    for key in ("demo_id", "segment", "_block"):
        if train[key].n_unique() < 2:
            tried.append(f"one {key}")
            continue
        logs, observed, skipped, kept = _inner_folds(train, key, build, seed)
        n = sum(len(o) for o in observed)
        if n >= MIN_FIT_STEPS:
            break
        tried.append(f"{key} folds: {n} validation steps, {skipped} trained on too little")
    else:
        return np.asarray(PAPER), {"weights": list(PAPER), "fitted": False,
                                   "reason": f"fewer than {MIN_FIT_STEPS} validation steps "
                                             f"({'; '.join(tried)})"}
    # every inner fold counts alike, however many frames it holds: with demos of very
    # different sizes, the largest one (scored by factors from the smallest) must not decide
    if inner is not None:
        inner.extend(zip(kept, logs))
    sw = np.concatenate([np.full(len(o), 1.0 / len(o)) for o in observed])
    w, nll = fit_weights(np.concatenate(logs), np.concatenate(observed), sw)
    return w, {"weights": [float(x) for x in w], "fitted": True, "groups": key.lstrip("_"),
               "inner_folds": len(observed), "validation_steps": int(n), "validation_nll": nll}
