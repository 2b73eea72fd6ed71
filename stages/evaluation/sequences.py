"""Held-out next-prototype prediction: the learned tables against honest baselines.

A *step* is a change of waypoint (or of state prototype) between consecutive
living frames of one held-out segment; every model predicts the next
prototype given the current one and that it changes. Models, all over the
same support (the prototypes within a step's reach of the current one, plus
those seen entered from it in training; ``stages.learn.kernel``):

* ``graph``: the smoothed count table (counts backed off to the kernel);
* ``graph2``: second order, P(next | previous, current), backed off to ``graph``;
* ``kernel``: exp(-d / tau) alone, tau fitted on the training moves;
* ``frequency``: destinations weighted by how often players visit them (frames
  at the prototype in training): it knows where people go, not which moves;
* ``uniform``: every prototype of the support alike.

NLL is ``-log2 p`` averaged over steps, with every model's p mixed with a
floor, ``p' = (1 - eps) p + eps / (n - 1)``, so a move outside the support is
finite; a current prototype with an empty support is *uncovered* and scored
uniform over the other ``n - 1``. top-1 credits ``1 / k`` for a k-way tie that
holds the observed value. Results are per-segment sums, for the bootstrap.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from stages.learn.group_sums import group_codes
from stages.learn.tables_prob import changes, with_groups
from stages.learn.trajectories import ordered

from .bootstrap import UNIT_FRAMES

SUMS = ("steps", "bits", "hits", "covered", "unseen", "seen_bits")


def test_moves(test: pl.DataFrame, col: str) -> pl.DataFrame:
    """``segment`` (the bootstrap unit: a held-out segment's minute), ``prev, src, dst``
    of every change of ``col`` in living held-out frames."""
    live = test.filter(pl.col("alive").fill_null(True) & pl.col(col).is_not_null())
    if not live.height:
        return pl.DataFrame(schema={"segment": pl.Int64, "prev": pl.Int64, "src": pl.Int64,
                                    "dst": pl.Int64})
    moves = changes(with_groups(ordered(live)), col)
    starts = live.group_by("segment").agg(pl.col("frame").min().alias("_f0"))
    return (moves.join(starts, on="segment").with_columns(
        segment=pl.col("segment") * 100_000 + (pl.col("frame") - pl.col("_f0")) // UNIT_FRAMES)
        .select("segment", "prev", "src", "dst"))


def score(model: pl.DataFrame, keys: list[str], steps: pl.DataFrame, n_values: int,
          eps: float) -> pl.DataFrame:
    """Per step: ``bits``, ``hits``, ``covered``, ``unseen`` under ``model`` (keys..., dst, p)."""
    other = max(n_values - 1, 1)
    m = model.select(*keys, "dst", pl.col("p").cast(pl.Float64)).filter(pl.col("p") > 0)
    code, first = group_codes(m, keys)
    p_all = m["p"].to_numpy()
    pmax = np.full(len(first), -np.inf)
    np.maximum.at(pmax, code, p_all)
    rows = m[first].select(keys).with_columns(  # z added in row order (group_sums)
        z=pl.Series(np.bincount(code, weights=p_all, minlength=len(first))), pmax=pl.Series(pmax))
    ties = (m.join(rows, on=keys).filter(pl.col("p") >= pl.col("pmax") * (1 - 1e-12))
            .group_by(keys).agg(pl.len().alias("k")))
    t = (steps.with_row_index("_i").join(rows.join(ties, on=keys), on=keys, how="left")
         .join(m, on=[*keys, "dst"], how="left").sort("_i"))
    covered = t["z"].is_not_null().to_numpy()
    z = t["z"].fill_null(1.0).to_numpy()
    p = t["p"].fill_null(0.0).to_numpy() / z
    pmax = t["pmax"].fill_null(0.0).to_numpy() / z
    k = t["k"].fill_null(1).to_numpy()
    p_eval = np.where(covered, (1 - eps) * p + eps / other, 1.0 / other)
    is_max = covered & (p > 0) & (p >= pmax * (1 - 1e-12))
    hit = np.where(is_max, 1.0 / k, np.where(covered, 0.0, 1.0 / other))
    bits = -np.log2(p_eval)
    seen = covered & (p > 0)
    return pl.DataFrame({"segment": steps["segment"], "bits": bits, "hits": hit,
                         "covered": covered.astype(np.int64), "unseen": (covered & ~seen).astype(np.int64),
                         "seen_bits": np.where(seen, bits, 0.0)})


def per_segment(scored: pl.DataFrame) -> pl.DataFrame:
    """Sums per segment: steps, bits, hits, covered, unseen, seen_bits.

    Added in row order (``group_sums``), so two runs on the same data give the same bits."""
    inverse, first = group_codes(scored, ["segment"])
    n = len(first)
    out = {"segment": scored["segment"].gather(first),
           "steps": pl.Series("steps", np.bincount(inverse, minlength=n), dtype=pl.UInt32)}
    for c in ("bits", "hits", "covered", "unseen", "seen_bits"):
        total = np.bincount(inverse, weights=scored[c].to_numpy().astype(np.float64), minlength=n)
        out[c] = pl.Series(c, total).cast(scored.schema[c])
    return pl.DataFrame(out)


def baseline_models(table: pl.DataFrame, visits: pl.DataFrame) -> dict[str, pl.DataFrame]:
    """``graph``, ``kernel``, ``frequency`` and ``uniform`` as (src, dst, p) over the
    support of a smoothed transition table (``src, dst, prob, base``)."""
    sup = table.select(pl.col("src").cast(pl.Int64), pl.col("dst").cast(pl.Int64), "prob", "base")
    v = visits.select(pl.col("id").cast(pl.Int64).alias("dst"), pl.col("visits").cast(pl.Float64))
    freq = sup.join(v, on="dst", how="left").select("src", "dst", pl.col("visits").fill_null(0.0)
                                                    .alias("p"))
    return {"graph": sup.select("src", "dst", pl.col("prob").alias("p")),
            "kernel": sup.select("src", "dst", pl.col("base").alias("p")),
            "frequency": freq,
            "uniform": sup.select("src", "dst", pl.lit(1.0).alias("p"))}


def second_order(table2: pl.DataFrame, first: pl.DataFrame, steps: pl.DataFrame, n_values: int,
                 eps: float) -> pl.DataFrame:
    """``graph2`` per step: the second-order row where (prev, src) was seen, else ``first``."""
    t2 = table2.select(pl.col("prev").cast(pl.Int64), pl.col("src").cast(pl.Int64),
                       pl.col("dst").cast(pl.Int64), pl.col("prob").alias("p"))
    hist = t2.select("prev", "src").unique().with_columns(_h=pl.lit(True))
    s = steps.with_row_index("_i").join(hist, on=["prev", "src"], how="left").sort("_i")
    has = s["_h"].fill_null(False).to_numpy()
    one = score(first, ["src"], steps, n_values, eps)
    if not has.any():
        return one
    two = score(t2, ["prev", "src"], steps.filter(pl.Series(has)), n_values, eps)
    out = one.to_dict(as_series=False)
    idx = np.flatnonzero(has)
    for c in ("bits", "hits", "covered", "unseen", "seen_bits"):
        col = np.asarray(out[c], dtype=np.float64 if c in ("bits", "hits", "seen_bits") else np.int64)
        col[idx] = two[c].to_numpy()
        out[c] = col
    return pl.DataFrame(out)


def sequence_sums(table: pl.DataFrame, table2: pl.DataFrame | None, visits: pl.DataFrame,
                  steps: pl.DataFrame, n_values: int, eps: float) -> dict[str, pl.DataFrame]:
    """Per model, the per-segment sums of one fold's held-out steps."""
    models = baseline_models(table, visits)
    out = {name: per_segment(score(m, ["src"], steps, n_values, eps)) for name, m in models.items()}
    if table2 is not None:
        out["graph2"] = per_segment(second_order(table2, models["graph"], steps, n_values, eps))
    return out
