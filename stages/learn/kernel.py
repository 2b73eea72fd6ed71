"""The geometric base measure: where can a player go in one step, and how likely is each.

A move between prototypes (waypoints, or states by their position) mostly goes
to a near one: the next waypoint is one of the few within a step's reach. The
kernel puts P(dst | src) proportional to exp(-d(src, dst) / tau) on the
*support* of src: every prototype within ``reach`` of it (a high quantile of
the observed move lengths, and at least 1.5 x the prototypes' typical spacing,
so a map with few moves still has neighbours), plus every prototype a training
move from src reached (a jump or a drop can be longer). ``tau`` is fitted by maximum
likelihood on the training moves. This is the ``kernel`` baseline of the
evaluation and the base measure the learned transition tables back off to.

Tables are long: one row per (src, dst) of the support, never an n x n matrix
beyond the candidate pairs a KD-tree query returns.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from .group_sums import group_totals

REACH_QUANTILE = 0.995   # moves longer than this share of training moves: only where observed
NEIGHBOUR_REACH = 1.5    # x the median nearest-prototype distance: the reach with little data
MIN_TAU, MAX_TAU = 1.0, 1e5  # qu


@dataclass(frozen=True)
class Kernel:
    """A fitted kernel: ``reach`` and ``tau`` in the units of the coordinates."""

    reach: float
    tau: float


def move_lengths(moves: pl.DataFrame, xyz: np.ndarray) -> np.ndarray:
    """Euclidean length of each ``(src, dst)`` move between prototypes at ``xyz``."""
    s, d = moves["src"].to_numpy(), moves["dst"].to_numpy()
    return np.linalg.norm(xyz[d] - xyz[s], axis=1)


def spacing(xyz: np.ndarray) -> float:
    """Median distance from a prototype to its nearest other prototype (0 for < 2)."""
    from scipy.spatial import cKDTree  # loaded only when used

    ok = xyz[np.isfinite(xyz).all(axis=1)]
    if len(ok) < 2:
        return 0.0
    d, _ = cKDTree(ok).query(ok, k=2)
    return float(np.median(d[:, 1]))


def support(xyz: np.ndarray, reach: float, observed: pl.DataFrame | None = None) -> pl.DataFrame:
    """``(src, dst, d)`` for every prototype pair within ``reach`` (self excluded), plus
    the observed ``(src, dst)`` pairs whatever their length."""
    from scipy.spatial import cKDTree  # loaded only when used

    n = len(xyz)
    ok = np.isfinite(xyz).all(axis=1)
    if n == 0 or not ok.any():
        return pl.DataFrame(schema={"src": pl.Int64, "dst": pl.Int64, "d": pl.Float64})
    ids = np.flatnonzero(ok)
    pairs = cKDTree(xyz[ids]).query_pairs(max(reach, 0.0), output_type="ndarray")
    src = np.r_[ids[pairs[:, 0]], ids[pairs[:, 1]]] if len(pairs) else np.empty(0, np.int64)
    dst = np.r_[ids[pairs[:, 1]], ids[pairs[:, 0]]] if len(pairs) else np.empty(0, np.int64)
    if observed is not None and observed.height:
        o = observed.select(pl.col("src").cast(pl.Int64), pl.col("dst").cast(pl.Int64)).unique()
        o = o.filter(pl.col("src") != pl.col("dst"))
        src, dst = np.r_[src, o["src"].to_numpy()], np.r_[dst, o["dst"].to_numpy()]
    df = pl.DataFrame({"src": src.astype(np.int64), "dst": dst.astype(np.int64)}).unique()
    d = np.linalg.norm(xyz[df["dst"].to_numpy()] - xyz[df["src"].to_numpy()], axis=1)
    return df.with_columns(d=pl.Series(d)).sort("src", "dst")


def weights(sup: pl.DataFrame, tau: float) -> pl.DataFrame:
    """Add ``base`` = exp(-d / tau) normalised per src over its support."""
    w = np.exp(-sup["d"].to_numpy() / tau)
    return sup.with_columns(base=pl.Series(w / group_totals(sup, ["src"], w)))


def _neg_loglik_of(sup: pl.DataFrame, moves: pl.DataFrame):
    """tau -> -sum log [exp(-d_obs/tau) / Z(src)], Z(src) = sum over the support of src, for
    the moves whose src has a support; Z added in row order (``group_sums``)."""
    ids, inv = np.unique(sup["src"].to_numpy(), return_inverse=True)
    inv, d_sup = inv.reshape(-1), sup["d"].to_numpy()
    m_src = moves["src"].to_numpy()
    at = np.minimum(np.searchsorted(ids, m_src), max(len(ids) - 1, 0))
    known = (ids[at] == m_src) if len(ids) else np.zeros(len(m_src), bool)
    at, d_obs = at[known], moves["d"].to_numpy()[known]

    def nll(tau: float) -> float:
        z = np.bincount(inv, weights=np.exp(-d_sup / tau), minlength=len(ids))
        return float(np.sum(d_obs / tau) + np.log(z[at]).sum())
    return nll


def fit(xyz: np.ndarray, moves: pl.DataFrame) -> tuple[Kernel, pl.DataFrame]:
    """Fit reach and tau on training ``moves`` (``src``, ``dst`` prototype ids, one row per
    move); returns the kernel and its weighted support over every prototype."""
    from scipy.optimize import minimize_scalar  # loaded only when fitting

    moves = moves.filter(pl.col("src") != pl.col("dst"))
    lengths = move_lengths(moves, xyz) if moves.height else np.empty(0)
    lengths = lengths[np.isfinite(lengths)]
    reach = max(float(np.quantile(lengths, REACH_QUANTILE)) if len(lengths) else 0.0,
                NEIGHBOUR_REACH * spacing(xyz))
    sup = support(xyz, reach, moves)
    if not len(lengths):
        return Kernel(reach, MAX_TAU), weights(sup, MAX_TAU)
    m = moves.select(pl.col("src").cast(pl.Int64), pl.col("dst").cast(pl.Int64)).with_columns(
        d=pl.Series(move_lengths(moves, xyz)))
    nll = _neg_loglik_of(sup, m)
    res = minimize_scalar(lambda lt: nll(float(np.exp(lt))),
                          bounds=(np.log(MIN_TAU), np.log(MAX_TAU)), method="bounded",
                          options={"xatol": 1e-3})
    tau = float(np.exp(res.x))
    return Kernel(reach, tau), weights(sup, tau)
