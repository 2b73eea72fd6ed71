"""Held-out prediction metrics: bits per step and top-1 accuracy.

Everything here is a pure function of tables and arrays, so it can be tested
on planted trajectories whose answer is known.

Conventions (they are the definitions the report states):

* **steps** of a prototype sequence are its *changes*: consecutive frames of
  one trajectory whose prototype differs (the papers' graphs are over changes
  of prototype). A model predicts the next prototype given the current one
  and that it changes, so every conditional model is renormalised over
  ``dst != src``.
* **NLL** is ``-log2 p`` of the observed next value, averaged over steps
  (bits per step). To keep it finite for a transition never seen in training,
  every model's probability is mixed with a floor:
  ``p' = (1 - eps) p + eps / (n - 1)`` over the ``n - 1`` other values.
* **top-1** is the share of steps whose observed value is the model's most
  probable one; a tie among ``k`` maxima that contains the observed value
  earns ``1 / k`` (the expected accuracy of random tie-breaking), so a uniform
  guess over ``k`` neighbours scores ``1 / k``, not 1 or 0.
* a step whose current value has no outgoing row in the model (never seen as
  a source in training) is **uncovered**: the model backs off to uniform over
  the other ``n - 1`` values. The count of covered steps is reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from stages.evaluation.splits import TRAJ_KEY

DEFAULT_EPS = 1e-3


@dataclass(frozen=True)
class Score:
    """Mean NLL (bits/step), top-1 accuracy, and the steps they rest on.

    ``unseen``: covered steps whose observed value had probability 0 before
    the floor (a move never made in training), each costing ~log2(n / eps);
    ``nll_seen``: the mean NLL over the other covered steps, where the models
    differ by what they learned rather than by the shared floor.
    """

    nll: float
    top1: float
    steps: int
    covered: int
    unseen: int = 0
    nll_seen: float = float("nan")


def change_pairs(frames: pl.DataFrame, col: str) -> pl.DataFrame:
    """``src``/``dst`` of every change of ``col`` between consecutive frames.

    ``frames`` must hold :data:`stages.evaluation.splits.TRAJ_KEY`, ``frame`` and ``col``;
    nothing is paired across trajectories (segments).
    """
    nxt = pl.col(col).shift(-1).over(list(TRAJ_KEY))
    return (frames.sort(list(TRAJ_KEY) + ["frame"])
            .select(*TRAJ_KEY, pl.col(col).alias("src"), nxt.alias("dst"))
            .filter(pl.col("dst").is_not_null() & (pl.col("src") != pl.col("dst"))))


def frame_steps(frames: pl.DataFrame, state: str = "state", action: str = "primitive",
                mode: str = "change") -> pl.DataFrame:
    """Per frame ``t`` with a predecessor and a successor: ``state`` s_t,
    ``next_state`` s', ``action`` a_t and ``prev_action`` a_{t-1}.

    ``mode`` follows the graph stage's forward model: ``change`` makes s' the
    next *different* state of the trajectory (the subgoal the primitive heads
    for), ``frame`` the next frame's state.
    """
    over = list(TRAJ_KEY)
    nxt = pl.col(state).shift(-1).over(over)
    if mode == "change":
        nxt = (pl.when(nxt != pl.col(state)).then(nxt).otherwise(None)
               .backward_fill().over(over))
    elif mode != "frame":
        raise ValueError(f"mode must be change or frame, not {mode!r}")
    return (frames.sort(over + ["frame"])
            .select(*TRAJ_KEY,
                    pl.col(state).alias("state"),
                    nxt.alias("next_state"),
                    pl.col(action).alias("action"),
                    pl.col(action).shift(1).over(over).alias("prev_action"))
            .drop_nulls(["next_state", "prev_action", "action", "state"]))


def normalise_off_diagonal(model: pl.DataFrame) -> pl.DataFrame:
    """Drop ``src == dst`` rows and renormalise ``p`` per ``src``."""
    m = model.filter((pl.col("src") != pl.col("dst")) & (pl.col("p") > 0))
    return m.with_columns(pl.col("p") / pl.col("p").sum().over("src"))


def frequency_model(train_pairs: pl.DataFrame, sources: np.ndarray) -> pl.DataFrame:
    """Global-frequency baseline as a conditional table for ``sources``.

    P(dst | src) is proportional to how often ``dst`` was entered in training,
    ignoring ``src`` (renormalised over ``dst != src`` downstream).
    """
    freq = train_pairs.group_by("dst").agg(pl.len().alias("c"))
    src = pl.DataFrame({"src": np.unique(sources)}, schema={"src": freq.schema["dst"]})
    return (src.join(freq, how="cross")
            .select("src", "dst", pl.col("c").cast(pl.Float64).alias("p")))


def uniform_model(train_pairs: pl.DataFrame) -> pl.DataFrame:
    """Uniform over the neighbours observed in training (out-degree baseline)."""
    return train_pairs.select("src", "dst").unique().with_columns(p=pl.lit(1.0))


def count_model(train_pairs: pl.DataFrame) -> pl.DataFrame:
    """P(dst | src) by counting changes (a reference for tests and fallbacks)."""
    return train_pairs.group_by("src", "dst").agg(pl.len().cast(pl.Float64).alias("p"))


def score_conditional(model: pl.DataFrame, test_pairs: pl.DataFrame, n_values: int,
                      eps: float = DEFAULT_EPS) -> Score:
    """Score a conditional model ``(src, dst, p)`` on observed ``(src, dst)`` pairs.

    ``n_values`` is the number of prototypes ``dst`` may take (for the floor
    and the back-off); ``p`` need not be normalised.
    """
    steps = test_pairs.height
    if steps == 0:
        return Score(float("nan"), float("nan"), 0, 0)
    other = max(n_values - 1, 1)
    m = normalise_off_diagonal(model.select("src", "dst", pl.col("p").cast(pl.Float64)))
    rows = m.group_by("src").agg(pl.col("p").max().alias("pmax"))
    ties = (m.join(rows, on="src").filter(pl.col("p") >= pl.col("pmax") * (1 - 1e-12))
            .group_by("src").agg(pl.len().alias("k")))
    rows = rows.join(ties, on="src")
    t = (test_pairs.select("src", "dst").with_row_index("i")
         .join(rows, on="src", how="left")
         .join(m, on=["src", "dst"], how="left").sort("i"))
    covered = t.get_column("pmax").is_not_null().to_numpy()
    p = t.get_column("p").fill_null(0.0).to_numpy()
    pmax = t.get_column("pmax").fill_null(0.0).to_numpy()
    k = t.get_column("k").fill_null(1).to_numpy()
    p_eval = np.where(covered, (1 - eps) * p + eps / other, 1.0 / other)
    is_max = covered & (p > 0) & (p >= pmax * (1 - 1e-12))
    hit = np.where(is_max, 1.0 / k, np.where(covered, 0.0, 1.0 / other))
    return _score(p_eval, hit, covered, covered & (p > 0))


# --------------------------------------------------------------------- actions

@dataclass(frozen=True)
class ActionTables:
    """Dense action tables over ``k`` primitives and ``n`` states.

    ``given_state[s, a]`` = P(a | s), ``given_prev[a_prev, a]`` = P(a | a_prev),
    ``prior[a]`` = P(a); the forward model is stored per state-graph edge:
    ``forward[e, a]`` = P(edge_dst[e] | edge_src[e], a) (the layout of
    :class:`stages.learn.bayes_policy.BayesPolicy`). Absent entries are 0.
    """

    given_state: np.ndarray
    given_prev: np.ndarray
    prior: np.ndarray
    edge_src: np.ndarray
    edge_dst: np.ndarray
    forward: np.ndarray

    @classmethod
    def from_policy(cls, policy) -> ActionTables:
        """The tables a fitted ``BayesPolicy`` decides with."""
        return cls(policy.given_state_, policy.given_prev_, policy.prior_,
                   policy.edge_src_, policy.edge_dst_, policy.forward_)

    @classmethod
    def from_long(cls, given_state: np.ndarray, given_prev: np.ndarray, prior: np.ndarray,
                  forward: pl.DataFrame) -> ActionTables:
        """Build from a long forward table ``state, action, next_state, p``."""
        k = prior.shape[0]
        e = forward.select("state", "next_state").unique().sort("state", "next_state")
        fw = np.zeros((e.height, k))
        idx = forward.join(e.with_row_index("e"), on=["state", "next_state"])
        fw[idx["e"].to_numpy(), idx["action"].to_numpy()] = idx["p"].to_numpy()
        return cls(given_state, given_prev, prior, e["state"].to_numpy().astype(np.int64),
                   e["next_state"].to_numpy().astype(np.int64), fw)

    def forward_rows(self, s: np.ndarray, s_next: np.ndarray) -> np.ndarray:
        """``F[i, a] = P(s_next[i] | s[i], a)`` for every step (zeros off the graph)."""
        n = max(int(self.given_state.shape[0]), int(np.max(s_next, initial=0)) + 1,
                int(np.max(self.edge_dst, initial=0)) + 1)
        keys = self.edge_src.astype(np.int64) * n + self.edge_dst
        order = np.argsort(keys, kind="stable")
        keys = keys[order]
        q = np.asarray(s, np.int64) * n + np.asarray(s_next, np.int64)
        e = np.searchsorted(keys, q)
        ok = (e < len(keys)) & (keys[np.minimum(e, max(len(keys) - 1, 0))] == q) if len(keys) \
            else np.zeros(len(q), bool)
        out = np.zeros((len(q), self.prior.shape[0]))
        out[ok] = self.forward[order[e[ok]]]
        return out


def action_scores(tables: ActionTables, steps: pl.DataFrame,
                  fallback: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Unnormalised P(a_t = . ) per step for eq. 4 and its three ablations.

    eq. 4 (2005 paper): P(a | s, s', a_prev) ∝ P(s' | s, a) P(a | s) P(a | a_prev) / P(a).
    ``state_only`` = P(a | s), ``prev_only`` = P(a | a_prev), ``prior`` = P(a).
    Where eq. 4 is zero for every action (the observed s -> s' never seen with
    any primitive), it backs off to P(a | s) P(a | a_prev) / P(a), as the
    policy does. ``fallback[s]`` (the policy's) replaces a state without
    successors by the prototype the policy would act from.
    """
    n, k = tables.given_state.shape
    s = steps.get_column("state").to_numpy().astype(np.int64)
    if fallback is not None:
        inside = (s >= 0) & (s < len(fallback))
        s = np.where(inside, fallback[np.clip(s, 0, len(fallback) - 1)], s)
    s_next = steps.get_column("next_state").to_numpy().astype(np.int64)
    ap = steps.get_column("prev_action").to_numpy().astype(np.int64)
    known_s = (s >= 0) & (s < n)
    ps = np.where(known_s[:, None], tables.given_state[np.clip(s, 0, n - 1)], 0.0)
    known_a = (ap >= 0) & (ap < k)
    pa = np.where(known_a[:, None], tables.given_prev[np.clip(ap, 0, k - 1)], 0.0)
    prior = np.broadcast_to(tables.prior, (len(s), k))
    with np.errstate(divide="ignore", invalid="ignore"):
        temporal = np.where(prior > 0, ps * pa / prior, 0.0)
    full = tables.forward_rows(s, s_next) * temporal
    dead = full.sum(axis=1) <= 0
    full[dead] = temporal[dead]
    return {"eq4": full, "state_only": ps, "prev_only": pa, "prior": np.array(prior)}


def score_rows(scores: np.ndarray, observed: np.ndarray, eps: float = DEFAULT_EPS) -> Score:
    """NLL/top-1 of ``observed`` under row-wise scores (rows normalised here).

    All-zero rows are uncovered and score as uniform over the ``k`` columns.
    """
    n, k = scores.shape
    if n == 0:
        return Score(float("nan"), float("nan"), 0, 0)
    tot = scores.sum(axis=1)
    covered = tot > 0
    p = np.where(covered[:, None], scores / np.where(covered, tot, 1.0)[:, None], 1.0 / k)
    p_obs = p[np.arange(n), observed]
    pmax = p.max(axis=1)
    is_max = p >= pmax[:, None] * (1 - 1e-12)
    ties = is_max.sum(axis=1)
    hit = np.where(is_max[np.arange(n), observed], 1.0 / ties, 0.0)
    p_eval = (1 - eps) * p_obs + eps / k
    return _score(p_eval, hit, covered, covered & (p_obs > 0))


def _score(p_eval: np.ndarray, hit: np.ndarray, covered: np.ndarray, seen: np.ndarray) -> Score:
    bits = -np.log2(p_eval)
    return Score(float(bits.mean()), float(hit.mean()), len(bits), int(covered.sum()),
                 int(covered.sum() - seen.sum()),
                 float(bits[seen].mean()) if seen.any() else float("nan"))


def pooled(scores: list[Score]) -> Score:
    """Step-weighted mean of several folds' scores (for the ``all`` rows)."""
    live = [s for s in scores if s.steps]
    n = sum(s.steps for s in live)
    if not n:
        return Score(float("nan"), float("nan"), 0, 0)
    seen = [(s.covered - s.unseen, s.nll_seen) for s in live if s.covered > s.unseen]
    n_seen = sum(c for c, _ in seen)
    return Score(sum(s.nll * s.steps for s in live) / n, sum(s.top1 * s.steps for s in live) / n,
                 n, sum(s.covered for s in live), sum(s.unseen for s in live),
                 sum(c * v for c, v in seen) / n_seen if n_seen else float("nan"))


ROW_SCHEMA = {"map": pl.String, "test_demo": pl.String, "metric": pl.String, "model": pl.String,
              "value": pl.Float64, "steps": pl.Int64, "covered": pl.Int64, "unseen": pl.Int64,
              "nll_seen": pl.Float64, "split": pl.String}


def pooled_rows(rows: list[dict], all_name: str = "all") -> list[dict]:
    """Per map, metric and model: the step-weighted mean over folds (``test_demo = all``)."""
    df = pl.DataFrame(rows, schema=ROW_SCHEMA).filter(pl.col("value").is_not_nan()
                                                      & (pl.col("steps") > 0))
    if not df.height:
        return []
    n_seen = pl.col("covered") - pl.col("unseen")
    seen_ok = pl.col("nll_seen").is_not_null() & pl.col("nll_seen").is_not_nan()
    seen = (pl.when(seen_ok).then(pl.col("nll_seen") * n_seen).otherwise(0.0).sum()
            / pl.when(seen_ok).then(n_seen).otherwise(0).sum())
    agg = (df.group_by("map", "metric", "model", maintain_order=True)
           .agg(((pl.col("value") * pl.col("steps")).sum() / pl.col("steps").sum()).alias("value"),
                pl.col("steps").sum(), pl.col("covered").sum(), pl.col("unseen").sum(),
                seen.alias("nll_seen"), pl.col("split").first()))
    return agg.with_columns(test_demo=pl.lit(all_name)).to_dicts()


def js_divergence(p: np.ndarray, q: np.ndarray) -> float:
    """Jensen-Shannon divergence in bits (0 = identical, 1 = disjoint support)."""
    p = np.asarray(p, float) / np.sum(p)
    q = np.asarray(q, float) / np.sum(q)
    m = 0.5 * (p + q)

    def kl(a: np.ndarray) -> float:
        nz = a > 0
        return float(np.sum(a[nz] * np.log2(a[nz] / m[nz])))

    return 0.5 * kl(p) + 0.5 * kl(q)
