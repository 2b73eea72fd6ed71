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


def scores(logf: np.ndarray, steps: pl.DataFrame, centers: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """(steps, k) linear scores ``features(...) @ coef``, summed feature by feature over
    (steps, k) arrays instead of through the (steps, k, features) array ``features`` builds
    (a twelfth of its memory traffic: the held-out frames are most of ``bc_action``'s cost)."""
    k = logf.shape[1]
    c = np.asarray(coef, np.float64)
    prev = np.clip(steps["prev_action"].to_numpy().astype(np.int64), 0, k - 1)
    hurt = np.clip(1 - steps["health"].to_numpy() / 100.0, 0, 1)[:, None]
    weapon = steps["has_weapon"].to_numpy()[:, None]
    near = np.linalg.norm(centers[None, :, :] - centers[:, None, :], axis=2)  # (k, k): prev -> a
    fwd, side, yaw = centers[:, 2], np.abs(centers[:, 3]), np.abs(centers[:, 0])
    z = np.maximum(logf, -50.0) @ c[:4]
    z -= c[5] * near[prev]
    z[np.arange(len(prev)), prev] += c[4]
    z += (c[6] * fwd + c[7] * side + c[8] * yaw)[None, :]
    z += weapon * (c[9] * fwd)[None, :] + hurt * (c[10] * side + c[11] * yaw)[None, :]
    return z


def scorer(model: ConditionalLogit, states: pl.DataFrame, centers: np.ndarray):
    """``bc_action`` as an extra model of :func:`.action_scores.action_sums`: ``(part, log
    factors) -> (steps, k)`` softmax of :func:`scores`, on its steps and units."""
    def score(part: pl.DataFrame, logf: np.ndarray) -> np.ndarray:
        z = scores(logf, _with_situation(part, states), centers, model.coef_)
        p = np.exp(z - z.max(1, keepdims=True))
        return p / p.sum(1, keepdims=True)
    return score


def fold_scorer(fold, states: pl.DataFrame, seed: int):
    """The fold's ``bc_action`` scorer (None when eq. 4's weights had no inner folds)."""
    centers = _standardised(np.asarray(fold.primitives, np.float64))
    model = fit(fold.eq4_inner, states, centers, seed)
    return None if model is None else scorer(model, states, centers)
