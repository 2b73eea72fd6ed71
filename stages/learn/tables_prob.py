"""The papers' conditional tables from clustered trajectories, each backed off to a base.

Counts come only from living players' frames (``alive``), in consecutive rows
of one segment. Every table is smoothed toward the level below it
(:mod:`stages.learn.smoothing`), so no held-out move or action ever gets
probability zero and every history, seen or not, has a full row:

* ``P(dst | src)`` over waypoint changes -> the geometric kernel over the
  waypoints within one step's reach (:mod:`stages.learn.kernel`);
* ``P(dst | prev, src)``, the second-order option (direction of travel) -> P(dst | src);
* ``P(s' | s)`` over state changes (2005, eq. 2) -> a kernel over the state
  prototypes' positions;
* ``P(s' | s, a)``, the forward model with s' the next *different* state -> P(s' | s);
  eq. 4's product P(s' | s, a) P(a | s) is P(a | s, s') P(s' | s), so for a
  pair (s, a) never seen it falls back to P(a | s) over a, as the chain
  P(a | s, s') -> P(a | s) asks;
* ``P(a | s)`` -> ``P(a)`` -> uniform over the ``k`` primitives;
* ``P(a | a_prev)`` -> ``P(a)`` -> uniform, with a row for every a_prev.

``Smoothing(method, alpha)``: Dirichlet with ``alpha`` fitted per table by
leave-one-group-out on the training counts (``alpha = 0``, the default) or
fixed, or Witten-Bell. Each builder returns the table and a row of facts
(alpha, its leave-one-out NLL, kernel reach and tau) for the ``smoothing`` table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from . import kernel as K
from .smoothing import MIN_GROUPS, fit_alpha, smooth
from .trajectories import TRAJECTORY


@dataclass(frozen=True)
class Smoothing:
    """``method``: ``dirichlet`` or ``witten_bell``; ``alpha``: the Dirichlet
    concentration, 0 = fitted per table by leave-one-group-out (:func:`with_groups`)."""

    method: str = "dirichlet"
    alpha: float = 0.0
    fixed: tuple[tuple[str, str, float], ...] = ()  # (table, method, alpha) taken as given

    def for_table(self, name: str) -> Smoothing:
        """The rule of one table: its fixed entry, else this rule."""
        for table, method, alpha in self.fixed:
            if table == name:
                return Smoothing(method, alpha)
        return Smoothing(self.method, self.alpha)

    def frozen(self, facts: pl.DataFrame) -> Smoothing:
        """This rule with every table's fitted choice in ``facts`` (a ``smoothing``
        table of one map) fixed: refits on parts of the same training data (eq. 4's
        inner folds) then count afresh but skip the leave-one-out search."""
        rows = facts.select("table", "method", pl.col("alpha").fill_null(0.0)).iter_rows()
        return Smoothing(self.method, self.alpha, tuple((t, m, float(a)) for t, m, a in rows))


CHUNK_FRAMES = 600  # a minute at 10 Hz: the group of a one-demo map's long segments


def with_groups(df: pl.DataFrame) -> pl.DataFrame:
    """Add ``group``, the unit of leave-one-out: demos where the frame's map has at least
    ``MIN_GROUPS`` (3), else minutes of its demos' segments (one long segment still splits):
    two demos would leave one guess each way, and Witten-Bell in place of a fitted alpha."""
    many = pl.col("demo_id").n_unique().over("map") >= MIN_GROUPS
    minute = (pl.col("frame") - pl.col("frame").min().over(TRAJECTORY)) // CHUNK_FRAMES
    return df.with_columns(group=pl.when(many).then(pl.col("demo_id")).otherwise(
        pl.col("segment").cast(pl.String) + ":" + minute.cast(pl.String)))


def changes(df: pl.DataFrame, col: str) -> pl.DataFrame:
    """One row per change of ``col`` between consecutive rows of a segment:
    ``group, segment, frame`` (where ``src`` was entered), ``src, dst`` and ``prev``,
    the value before ``src`` (null at a segment start).

    ``df`` is ordered (``trajectories.ordered``) and grouped (:func:`with_groups`).
    """
    run_start = (~pl.col("cont")) | (pl.col(col) != pl.col(col).shift(1)).fill_null(True)
    runs = df.filter(run_start).select(*TRAJECTORY, "group", "cont", "frame", pl.col(col).alias("src"))
    same = pl.lit(True)
    for k in TRAJECTORY:
        same = same & (pl.col(k) == pl.col(k).shift(-1))
    runs = runs.with_columns(dst=pl.when(same.fill_null(False)).then(pl.col("src").shift(-1)),
                             prev=pl.when(pl.col("cont")).then(pl.col("src").shift(1)))
    return runs.filter(pl.col("dst").is_not_null()).select(
        "group", "segment", "frame", pl.col("prev").cast(pl.Int64), pl.col("src").cast(pl.Int64),
        pl.col("dst").cast(pl.Int64))


def next_different(df: pl.DataFrame, col: str) -> pl.DataFrame:
    """Per row, ``next_<col>``: the next different value of ``col`` in its segment."""
    run_start = (~pl.col("cont")) | (pl.col(col) != pl.col(col).shift(1)).fill_null(True)
    df = df.with_columns(_run=run_start.cum_sum())
    runs = df.group_by("_run", maintain_order=True).agg(pl.col(c).first() for c in (*TRAJECTORY, col))
    same = pl.lit(True)
    for k in TRAJECTORY:
        same = same & (pl.col(k) == pl.col(k).shift(-1))
    runs = runs.with_columns(pl.when(same.fill_null(False)).then(pl.col(col).shift(-1))
                             .alias(f"next_{col}"))
    return df.join(runs.select("_run", f"next_{col}"), on="_run", how="left").drop("_run")


def _fit(support: pl.DataFrame, events: pl.DataFrame, given: list[str], value: str,
         sm: Smoothing) -> tuple[pl.DataFrame, dict]:
    """Smooth ``events`` (one row per observation, with ``group``) over ``support``."""
    counts = events.group_by(*given, value).agg(pl.len().alias("count"))
    method, alpha = sm.method, sm.alpha
    info = {"method": method, "alpha": None, "loo_nll": None}
    if method == "dirichlet" and alpha <= 0:
        grouped = events.group_by("group", *given, value).agg(pl.len().alias("count"))
        alpha, loo = fit_alpha(support, grouped, given, value)
        info["loo_nll"] = None if np.isnan(loo) else loo / np.log(2)  # bits per event
        if alpha is None:  # too few groups to fit on: the parameter-free rule
            method, alpha = "witten_bell", 0.0
            info["method"] = method
    if method == "dirichlet":
        info["alpha"] = alpha
    out = smooth(support, counts, given, value, method, alpha)
    return out.with_columns(pl.col("count").cast(pl.Int64)), info


def transition_table(moves: pl.DataFrame, xyz: np.ndarray, sm: Smoothing
                     ) -> tuple[pl.DataFrame, dict]:
    """P(dst | src) over prototype changes, backed off to the kernel over ``xyz``:
    columns ``src, dst, count, prob, base`` (``base`` is the kernel's own P)."""
    kern, sup = K.fit(xyz, moves.select("src", "dst"))
    table, info = _fit(sup.select("src", "dst", "base"), moves, ["src"], "dst", sm)
    info.update(reach=kern.reach, tau=kern.tau, support_rows=sup.height)
    return table.select("src", "dst", "count", "prob", "base").sort("src", "dst"), info


def second_order_table(moves: pl.DataFrame, first: pl.DataFrame, sm: Smoothing
                       ) -> tuple[pl.DataFrame, dict]:
    """P(dst | prev, src) for every observed (prev, src), backed off to ``first``."""
    m = moves.filter(pl.col("prev").is_not_null())
    hist = m.select("prev", "src").unique()
    sup = hist.join(first.select("src", "dst", pl.col("prob").alias("base")), on="src")
    table, info = _fit(sup, m, ["prev", "src"], "dst", sm)
    return table.select("prev", "src", "dst", "count", "prob").sort("prev", "src", "dst"), info


def action_tables(df: pl.DataFrame, n_states: int, k: int, transitions: pl.DataFrame,
                  sm: Smoothing) -> tuple[dict[str, pl.DataFrame], dict[str, dict]]:
    """P(a), P(a | s), P(a | a_prev) and the forward model P(s' | s, a) of one map.

    ``df`` is ordered, grouped and holds ``state``, ``primitive`` (nulls skipped);
    ``transitions`` is P(s' | s) from :func:`transition_table`.
    """
    prims = pl.DataFrame({"primitive": np.arange(k, dtype=np.int64)})
    acts = df.filter(pl.col("primitive").is_not_null() & (pl.col("primitive") < k)).with_columns(
        pl.col("primitive").cast(pl.Int64), pl.col("state").cast(pl.Int64))
    out, info = {}, {}
    prior, info["action_prior"] = _fit(prims.with_columns(base=pl.lit(1.0 / k)), acts, [],
                                       "primitive", sm.for_table("action_prior"))
    out["action_prior"] = prior.select("primitive", "count", "prob").sort("primitive")
    base = prior.select("primitive", pl.col("prob").alias("base"))
    states = pl.DataFrame({"state": np.arange(n_states, dtype=np.int64)})
    with_state = acts.filter(pl.col("state").is_not_null())
    given_state, info["action_given_state"] = _fit(states.join(base, how="cross"), with_state,
                                                   ["state"], "primitive",
                                                   sm.for_table("action_given_state"))
    out["action_given_state"] = given_state.select("state", "primitive", "count", "prob").sort(
        "state", "primitive")
    pairs = acts.with_columns(prev_primitive=pl.col("primitive").shift(1)).filter(
        pl.col("cont") & pl.col("prev_primitive").is_not_null())
    prevs = prims.rename({"primitive": "prev_primitive"})
    given_prev, info["action_given_prev"] = _fit(prevs.join(base, how="cross"), pairs,
                                                 ["prev_primitive"], "primitive",
                                                 sm.for_table("action_given_prev"))
    out["action_given_prev"] = given_prev.select("prev_primitive", "primitive", "count", "prob").sort(
        "prev_primitive", "primitive")
    fw = next_different(with_state, "state").filter(pl.col("next_state").is_not_null())
    fw = fw.with_columns(pl.col("next_state").cast(pl.Int64))
    hist = fw.select("state", "primitive").unique()
    sup = hist.join(transitions.select(pl.col("src").alias("state"), pl.col("dst").alias("next_state"),
                                       pl.col("prob").alias("base")), on="state")
    # a change never seen from s (outside the kernel's support) still needs a place
    seen = fw.select("state", "primitive", "next_state").unique().join(
        sup.select("state", "primitive", "next_state"), on=["state", "primitive", "next_state"],
        how="anti").with_columns(base=pl.lit(0.0))
    forward, info["forward"] = _fit(pl.concat([sup, seen]), fw, ["state", "primitive"],
                                    "next_state", sm.for_table("forward"))
    # sorted: the support's joins and uniques come in no fixed order, and a table's rows
    # must not differ between two runs on the same frames
    out["forward"] = forward.select("state", "primitive", "next_state", "count", "prob").sort(
        "state", "primitive", "next_state")
    return out, info
