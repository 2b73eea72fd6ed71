"""What a user would fit instead, and the floor: ``ppm``, ``bc`` and ``entropy_rate``.

Three more rows of ``next_waypoint_*``, per fold on its training demos only,
scored on the same held-out steps (changes of waypoint) and bootstrap units as
``graph`` and ``graph2`` (:mod:`.sequences`):

* ``ppm``: the variable-order Markov model of :mod:`stages.learn.ppm` over the
  last 1-4 waypoints, backed off to the kernel; order and discounts chosen on
  inner folds of the training demos;
* ``bc``: a conditional logit (:mod:`stages.learn.bc`) over the kernel's
  candidates, with features from :mod:`.move_features` (geometry, the last
  moves through ``ppm``'s cross-fitted log-probability, the situation, the time
  since the last pickup and the visits of the current life);
* ``bc_no_situation``: an ablation, not a model: ``bc`` fitted and scored with
  the situation features (:data:`SITUATION`) zero, so ``bc`` against it is what
  the health, armor, inventory and pickups add beyond geometry and history;
* ``entropy_rate``: not a model but the reference. The Lempel-Ziv estimate of
  each held-out trajectory's (demo, client) waypoint-change sequence
  (:mod:`stages.learn.lz_entropy`), given to each of its steps as its bits, so
  pooled it is the step-weighted mean of the trajectories' rates; its ``top1``
  is Fano's largest predictability over the waypoints the trajectory visits. An
  estimate from the held-out sequence alone, upward biased on short sequences:
  a model trained on other demos may well go below it.
"""

from __future__ import annotations

import copy

import numpy as np
import polars as pl

from stages.learn.bc import ConditionalLogit
from stages.learn.lz_entropy import lz_entropy_rate, max_predictability
from stages.learn.next_waypoint import NextWaypoint
from stages.learn.ppm import VariableOrderMarkov, history
from stages.learn.tables_prob import changes, with_groups
from stages.learn.trajectories import ordered

from . import move_features as MF
from .bootstrap import UNIT_FRAMES
from .sequences import per_segment, score

MODELS = ("ppm", "bc", "bc_no_situation", "entropy_rate")
#: the features ``bc_no_situation`` is fitted without (zero): health, armor, inventory, pickups
SITUATION = tuple(f for f in MF.FEATURES if f.startswith("to_"))
MAX_ORDER = 4
MAX_BC_STEPS = 20_000  # training choices the logit is fitted on (a seeded sample)


def steps_of(rows: pl.DataFrame, col: str = "waypoint", order: int = MAX_ORDER) -> pl.DataFrame:
    """Every change of ``col`` in living ``rows``: ``unit`` (the bootstrap unit of
    :func:`.sequences.test_moves`), ``group``, ``demo_id``, ``client``, ``segment``,
    ``frame`` (where ``h1`` was entered), ``h1`` (the current value) .. ``h{order}``
    and ``dst``, in trajectory order."""
    live = rows.filter(pl.col("alive").fill_null(True) & pl.col(col).is_not_null())
    cols = ["unit", "group", "demo_id", "client", "segment", "frame", *history(order), "dst"]
    if not live.height:
        return pl.DataFrame(schema={c: pl.Int64 for c in cols}).with_columns(
            pl.col("group", "demo_id").cast(pl.String))
    m = changes(with_groups(ordered(live)), col)
    who = live.select("segment", "frame", "demo_id", "client")
    f0 = live.group_by("segment").agg(pl.col("frame").min().alias("_f0"))
    hist = {"h1": pl.col("src"), "h2": pl.col("prev")}
    for j in range(3, order + 1):
        hist[f"h{j}"] = pl.col("prev").shift(j - 2).over("segment")
    return (m.with_columns(**{k: v.cast(pl.Int64) for k, v in hist.items()})
            .join(who, on=["segment", "frame"], how="left", maintain_order="left")
            .join(f0, on="segment", how="left", maintain_order="left")
            .with_columns(unit=pl.col("segment") * 100_000 + (pl.col("frame") - pl.col("_f0")) // UNIT_FRAMES)
            .select(cols))


def _sums(probs: pl.DataFrame, steps: pl.DataFrame, n_values: int, eps: float) -> pl.DataFrame:
    """Per-unit sums of a per-step distribution ``(row, dst, p)``."""
    s = steps.select(pl.col("unit").alias("segment"), "dst").with_row_index("row").cast({"row": pl.Int64})
    return per_segment(score(probs, ["row"], s, n_values, eps))


def fit_ppm(train_steps: pl.DataFrame, base: pl.DataFrame, seed: int) -> VariableOrderMarkov:
    return VariableOrderMarkov(max_order=MAX_ORDER, seed=seed).fit(train_steps, base)


def cross_fitted(model: VariableOrderMarkov, steps: pl.DataFrame, rows: np.ndarray) -> pl.DataFrame:
    """``model``'s ``(row, dst, base, p)`` on ``rows`` of its own training ``steps`` (``row``
    numbers them 0..), each inner fold's rows counted on the other folds' steps (order and
    discounts kept): the honest feature for a classifier stacked on it."""
    groups = sorted(steps["group"].unique().to_list())
    k = min(model.n_inner, len(groups))
    perm = np.random.default_rng([model.seed, 34]).permutation(len(groups))
    fold = pl.DataFrame({"group": [groups[i] for i in perm], "_f": np.arange(len(groups)) % max(k, 1)})
    s = steps.join(fold, on="group", how="left", maintain_order="left")
    f_of = s["_f"].to_numpy()
    parts = []
    for f in range(max(k, 1)):
        mine = np.flatnonzero(f_of[rows] == f)  # positions in ``rows``
        if not len(mine):
            continue
        m = copy.copy(model)
        m.moves_ = (s.filter(pl.col("_f") != f) if k > 1 else s).select(*history(model.max_order),
                                                                         "dst", "group")
        p = m.predict_proba(s[rows[mine]])
        parts.append(p.with_columns(row=pl.Series(mine.astype(np.int64)[p["row"].to_numpy()])))
    return pl.concat(parts).sort("row", "dst")


def entropy_sums(test_steps: pl.DataFrame) -> pl.DataFrame:
    """``entropy_rate`` as per-unit sums: each step carries its trajectory's LZ rate as
    bits and Fano's largest predictability as hits (trajectories of < 2 steps: none)."""
    parts = []
    for _key, t in test_steps.group_by(["demo_id", "client"], maintain_order=True):
        seq = t["dst"].to_numpy()
        rate = lz_entropy_rate(seq)
        if not np.isfinite(rate):
            continue
        pi = max_predictability(rate, len(np.unique(seq)))
        parts.append(t.select(pl.col("unit").alias("segment")).with_columns(
            bits=pl.lit(rate), hits=pl.lit(pi if np.isfinite(pi) else 0.0), covered=pl.lit(1, pl.Int64),
            unseen=pl.lit(0, pl.Int64), seen_bits=pl.lit(rate)))
    if not parts:
        return per_segment(pl.DataFrame(schema={"segment": pl.Int64, "bits": pl.Float64, "hits": pl.Float64,
                                                "covered": pl.Int64, "unseen": pl.Int64,
                                                "seen_bits": pl.Float64}))
    return per_segment(pl.concat(parts))


def without_situation(x: np.ndarray) -> np.ndarray:
    """``x`` (rows, :data:`move_features.FEATURES`) with the :data:`SITUATION` columns zero."""
    out = x.copy()
    out[:, [MF.FEATURES.index(f) for f in SITUATION]] = 0.0
    return out


def fit_bc(train_steps: pl.DataFrame, ppm: VariableOrderMarkov, context: MF.Context, seed: int,
           ablation: bool = True) -> tuple[ConditionalLogit, ConditionalLogit | None] | None:
    """The logit on a seeded sample of the training choices, ``ppm``'s feature cross-fitted;
    and, with ``ablation``, the same without the situation (``bc_no_situation``: a second
    L-BFGS only the evaluate folds score)."""
    rows = np.arange(train_steps.height)
    if train_steps.height > MAX_BC_STEPS:
        rows = np.sort(np.random.default_rng([seed, 35]).choice(rows, MAX_BC_STEPS, replace=False))
    sample = train_steps[rows]
    x, cand = MF.features(sample, cross_fitted(ppm, train_steps, rows), context, life=train_steps)
    chosen = (cand["dst"] == sample["dst"].gather(cand["row"])).to_numpy()
    if not chosen.any():
        return None
    choice = cand["row"].to_numpy()
    return (ConditionalLogit(l2=1e-3).fit(x, choice, chosen),
            ConditionalLogit(l2=1e-3).fit(without_situation(x), choice, chosen) if ablation else None)


def fit_next_waypoint(train: pl.DataFrame, base: pl.DataFrame, context: MF.Context, seed: int,
                      ablation: bool = True) -> tuple[NextWaypoint, ConditionalLogit | None] | None:
    """``ppm`` and ``bc`` fitted on the living ``train`` rows (assignments with ``waypoint``)
    with the kernel ``base`` (``src, dst, base``): the one fit path of the evaluate stage's
    folds and of the model stage's export. Also (``ablation``) ``bc_no_situation``; None
    without a change of waypoint to learn from."""
    tr = steps_of(train)
    if not tr.height:
        return None
    ppm = fit_ppm(tr, base, seed)
    fitted = fit_bc(tr, ppm, context, seed, ablation)
    bc, blind = fitted if fitted is not None else (None, None)
    return NextWaypoint(ppm, bc, context.xyz, context.kinds, list(context.weapons),
                        context.weapon_dist, spots=context.spots), blind


def next_move_sums(train: pl.DataFrame, test: pl.DataFrame, tables: dict[str, pl.DataFrame],
                   context: MF.Context, n_values: int, eps: float, seed: int
                   ) -> tuple[dict[str, pl.DataFrame], dict, NextWaypoint | None]:
    """``{model: per-unit sums}`` of the three rows on one fold, what was chosen, and the
    fitted :class:`NextWaypoint` (for the bayes agent; None: nothing fitted)."""
    base = tables["waypoint_transitions"].select("src", "dst", "base")
    te = steps_of(test)
    out: dict[str, pl.DataFrame] = {"entropy_rate": entropy_sums(te)}
    if not te.height:
        return out, {}, None
    fit = fit_next_waypoint(train, base, context, seed)
    if fit is None:
        return out, {}, None
    nw, blind = fit
    ppm = nw.ppm
    p_test = ppm.predict_proba(te)
    out["ppm"] = _sums(p_test, te, n_values, eps)
    info = {"ppm_order": ppm.order_, "ppm_discounts": [d for ds in ppm.discounts_ for d in ds]}
    if nw.bc is not None:
        x, cand = MF.features(te, p_test, context)
        for name, model, xs in (("bc", nw.bc, x), ("bc_no_situation", blind, without_situation(x))):
            p_bc = model.predict_proba(xs, cand["row"].to_numpy())
            probs = cand.select("row", "dst").with_columns(p=pl.Series(p_bc))
            out[name] = _sums(probs, te, n_values, eps)
        info["bc_coef"] = [float(c) for c in nw.bc.coef_]
    return out, info, nw
