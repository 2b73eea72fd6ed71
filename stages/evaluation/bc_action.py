"""``bc_action``: the next primitive per frame by a conditional logit, against eq. 4.

Behaviour cloning of the action, small: per frame (the steps of
:mod:`.action_scores`) a softmax over the fold's ``k`` primitives of a linear
score of :data:`FEATURES`:

* eq. 4's four log factors (``log P(s'|s,a)``, ``log P(a|s)``, ``log P(a|a_prev)``,
  ``-log P(a)``), so ``eq4_fit`` is the special case with the other weights 0;
* ``same``: a = a_prev; ``near_prev``: minus the distance from a's centroid to
  a_prev's (standardised yaw, pitch, forward, side, up): persistence that
  carries over to similar primitives;
* the primitive itself: its forward speed, sideways speed and turn rate;
* the situation: a's forward speed times holding the weapon of interest, a's
  sideways speed and turn rate times the need for health (``1 - health/100``).

The factors of the training frames are those ``eq4_fit``'s weights were fitted on
(:func:`eq4.fit_for_map`'s inner folds: each scored by tables counted on the other
training demos), so the logit never learns from factors that counted the frame it
predicts, and costs no policy of its own; the test frames get the fold's own tables.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from stages.learn import eq4
from stages.learn.bc import ConditionalLogit

from .action_scores import CHUNK, _add, _frame, _score
from .bootstrap import UNIT_FRAMES

FEATURES = ("log_forward", "log_given_state", "log_given_prev", "neg_log_prior", "same",
            "near_prev", "forward", "side", "yaw", "forward_x_weapon", "side_x_hurt", "yaw_x_hurt")
MAX_STEPS = 2_000  # training frames the logit is fitted on (a seeded sample of eq. 4's inner folds)
KEY = ["demo_id", "client", "frame"]


def _with_situation(steps: pl.DataFrame, states: pl.DataFrame) -> pl.DataFrame:
    s = states.select(*KEY, pl.col("health").cast(pl.Float64), pl.col("has_weapon").cast(pl.Float64))
    s = s.cast({"client": steps.schema["client"], "frame": steps.schema["frame"]})
    return steps.join(s, on=KEY, how="left", maintain_order="left").with_columns(
        pl.col("health").fill_null(100.0), pl.col("has_weapon").fill_null(0.0))


def features(logf: np.ndarray, steps: pl.DataFrame, centers: np.ndarray) -> np.ndarray:
    """(steps, k, len(FEATURES)) from eq. 4's log factors ``logf`` (:func:`eq4.factors`) of
    ``steps`` (as :func:`eq4.frame_steps` gives, with the frame's ``health`` and
    ``has_weapon``); ``centers`` the primitives, standardised."""
    n, k = logf.shape[:2]
    a = np.arange(k)
    prev = np.clip(steps["prev_action"].to_numpy().astype(np.int64), 0, k - 1)
    hurt = np.clip(1 - steps["health"].to_numpy() / 100.0, 0, 1)[:, None]
    weapon = steps["has_weapon"].to_numpy()[:, None]
    near = -np.linalg.norm(centers[None, :, :] - centers[prev][:, None, :], axis=2)
    ones = np.ones((n, 1))
    extra = np.stack([(a[None, :] == prev[:, None]).astype(np.float64), near,
                      centers[None, :, 2] * ones, np.abs(centers[None, :, 3]) * ones,
                      np.abs(centers[None, :, 0]) * ones, centers[None, :, 2] * weapon,
                      np.abs(centers[None, :, 3]) * hurt,
                      np.abs(centers[None, :, 0]) * hurt], axis=2)
    return np.concatenate([np.maximum(logf, -50.0), extra], axis=2)


def _standardised(centers: np.ndarray) -> np.ndarray:
    sd = centers.std(0)
    return (centers - centers.mean(0)) / np.where(sd > 0, sd, 1.0)


def fit(inner: list, states: pl.DataFrame, centers: np.ndarray, seed: int) -> ConditionalLogit | None:
    """The logit on eq. 4's inner folds (``(steps, log factors)`` each, as
    :func:`eq4.fit_for_map` leaves them), at most ``MAX_STEPS`` frames (a seeded sample)."""
    n_all = sum(s.height for s, _ in inner)
    if not n_all:
        return None
    rng = np.random.default_rng([seed, 36])
    xs, ys = [], []
    for steps, logf in inner:
        take = np.arange(steps.height)
        if n_all > MAX_STEPS:
            take = np.sort(rng.choice(take, max(1, MAX_STEPS * steps.height // n_all), replace=False))
        part = steps[take]
        xs.append(features(logf[take], _with_situation(part, states), centers))
        ys.append(part["action"].to_numpy().astype(np.int64))
    x, y = np.concatenate(xs), np.concatenate(ys)
    n, k, nf = x.shape
    chosen = np.zeros((n, k), bool)
    chosen[np.arange(n), y] = True
    return ConditionalLogit(l2=1e-3, max_iter=100).fit(x.reshape(-1, nf), np.repeat(np.arange(n), k),
                                                       chosen.reshape(-1))


def action_sums(model: ConditionalLogit, policy, test: pl.DataFrame, states: pl.DataFrame,
                centers: np.ndarray, eps: float) -> dict[str, pl.DataFrame]:
    """``{"action": sums, "action_change": sums}`` of ``bc_action`` on the fold's test frames,
    on the steps and units of :func:`.action_scores.action_sums`."""
    live = test.filter(pl.col("alive").fill_null(True))
    steps = eq4.frame_steps(live).filter(pl.col("action") < policy.n_primitives_)
    starts = live.group_by("segment").agg(pl.col("frame").min().alias("_f0"))
    steps = steps.join(starts, on="segment").with_columns(
        unit=pl.col("segment") * 100_000 + (pl.col("frame") - pl.col("_f0")) // UNIT_FRAMES
    ).sort("demo_id", "client", "segment", "frame")
    steps = _with_situation(steps, states)
    units, code = np.unique(steps["unit"].to_numpy(), return_inverse=True)
    acc = {m: np.zeros((3, len(units))) for m in ("action", "action_change")}
    for start in range(0, steps.height, CHUNK):
        part = steps.slice(start, CHUNK)
        x = features(eq4.factors(policy, part), part, centers)
        n, k, nf = x.shape
        z = np.einsum("ij,j->i", x.reshape(-1, nf), model.coef_).reshape(n, k)  # (see bc.fit)
        p = np.exp(z - z.max(1, keepdims=True))
        p /= p.sum(1, keepdims=True)
        observed = part["action"].to_numpy().astype(np.int64)
        prev = part["prev_action"].to_numpy().astype(np.int64)
        seg = code[start:start + part.height]
        _add(acc["action"], seg, *_score(p, observed, eps))
        changed = observed != prev
        if changed.any():
            _add(acc["action_change"], seg[changed], *_score(p[changed], observed[changed], eps,
                                                             prev[changed]))
    return {m: _frame(units, a) for m, a in acc.items()}


def bc_action_sums(fold, states: pl.DataFrame, eps: float, seed: int) -> dict[str, pl.DataFrame]:
    """The fold's ``bc_action`` sums (none when eq. 4's weights had no inner folds)."""
    centers = _standardised(np.asarray(fold.primitives, np.float64))
    model = fit(fold.eq4_inner, states, centers, seed)
    if model is None:
        return {}
    return action_sums(model, fold.policy, fold.test, states, centers, eps)
