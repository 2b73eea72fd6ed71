"""Refit the cluster stage's prototypes on a fold's training frames only.

The strict reading of "no frame of a test demo reaches a training table":
even the unsupervised Neural Gas prototypes (waypoints, situations, states)
are fit without the held-out demo. The fit is the cluster stage's own
``run`` on the training frames of ``extract.states`` (same parameters, same
count rules); the held-out frames are then assigned to the nearest refit
prototype in the cluster stage's coordinates (positions for waypoints; the
situation vector of health / armor / items; the z-scored 5-d state).

Two levels, by what the caller has:

* :func:`refit_all` needs ``extract.states`` and refits all three kinds;
* :func:`refit_waypoints` needs only positions and refits the waypoints
  (states and situations stay the cluster stage's, fit on all demos).
"""

from __future__ import annotations

import math

import numpy as np
import polars as pl

from pipeline.testing import MemoryContext
from stages import cluster

KEY = ["demo_id", "client", "frame"]
XYZ = ["x", "y", "z"]


def nearest(x: np.ndarray, protos: np.ndarray) -> np.ndarray:
    """Index of the nearest prototype per row (chunked by scikit-learn); -1 for NaN rows."""
    out = np.full(len(x), -1, np.int64)
    ok = np.isfinite(x).all(axis=1)
    if ok.any() and len(protos):
        from sklearn.metrics import pairwise_distances_argmin  # loaded only when used

        out[ok] = pairwise_distances_argmin(x[ok], protos)
    return out


def _labels(df: pl.DataFrame, **cols: np.ndarray) -> pl.DataFrame:
    series = [pl.Series(k, v, pl.Int64).replace(-1, None).cast(pl.Int32) for k, v in cols.items()]
    return df.with_columns(series)


def refit_waypoints(train: pl.DataFrame, test: pl.DataFrame, cp: cluster.Params, seed: int
                    ) -> tuple[pl.DataFrame, pl.DataFrame, pl.DataFrame]:
    """The cluster stage's waypoint rule (count and Neural Gas) on training positions."""
    map_name = train["map"][0]
    x = train.select(XYZ).to_numpy().astype(np.float64)
    n = int(min(cluster.auto_waypoints(x, cp), len(np.unique(x, axis=0))))
    from stages.neural_gas import BatchNeuralGas  # sklearn loads only when fitting

    ng = BatchNeuralGas(n, max_iter=cp.ng_max_iter, lambda_initial=cp.ng_lambda_initial,
                        random_state=seed).fit(x)
    c = ng.cluster_centers_
    wp = pl.DataFrame({"map": [map_name] * n, "waypoint": np.arange(n, dtype=np.int32),
                       "x": c[:, 0], "y": c[:, 1], "z": c[:, 2], "wins": ng.wins_})
    return (_labels(train, waypoint=ng.labels_),
            _labels(test, waypoint=nearest(test.select(XYZ).to_numpy().astype(float), c)), wp)


def situation_vectors(states: pl.DataFrame, items: list[str], scale: float) -> np.ndarray:
    """The cluster stage's situation space: health, armor / ``scale``, one 0/1 per item."""
    cols = [pl.col("health").cast(pl.Float64) / scale, pl.col("armor").cast(pl.Float64) / scale]
    cols += [pl.col("inventory").list.contains(it).cast(pl.Float64).alias(f"_i{i}")
             for i, it in enumerate(items)]
    return states.select(cols).to_numpy().astype(np.float64)


def state_scale(states: pl.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cluster stage's state space: (x, y, z, has_weapon, armor), z-scored with one
    shared scale for x, y, z; returns (vectors, mean, scale) of ``states``."""
    x = states.select(*XYZ, pl.col("has_weapon").cast(pl.Float64),
                      pl.col("armor").cast(pl.Float64)).to_numpy().astype(np.float64)
    ok = np.isfinite(x).all(axis=1)
    mu = x[ok].mean(0) if ok.any() else np.zeros(5)
    sd = x[ok].std(0) if ok.any() else np.ones(5)
    sd[:3] = math.sqrt(float((sd[:3] ** 2).mean()))
    sd[sd == 0] = 1.0
    return x, mu, sd


def refit_all(states: pl.DataFrame, actions: pl.DataFrame, train: pl.DataFrame,
              test: pl.DataFrame, cp: cluster.Params
              ) -> tuple[pl.DataFrame, pl.DataFrame, dict[str, pl.DataFrame], list[str]]:
    """Run the cluster stage on the training frames; assign the test frames.

    ``states``/``actions`` are extract's tables (any superset of the fold);
    ``train``/``test`` the fold's assignment rows. Returns the refit training
    and test assignments (other columns kept), the prototype tables and the
    cluster stage's warnings.
    """
    tr_keys = train.select(KEY)
    st_tr = states.join(tr_keys, on=KEY, how="semi")
    ac_tr = actions.select(*KEY, "primitive").join(tr_keys, on=KEY, how="semi")
    ctx = MemoryContext({"extract": {"states": st_tr.to_arrow(), "actions": ac_tr.to_arrow()}})
    out = {k: pl.from_arrow(v) for k, v in cluster.run(ctx, cp).items()}
    kinds = ["waypoint", "situation", "state"]
    new_train = train.drop(kinds).join(out["assignments"].select(*KEY, *kinds), on=KEY,
                                       how="left")
    st_te = test.select(KEY).join(states, on=KEY, how="left")
    wp, sit, sta = out["waypoints"], out["situations"], out["states"]
    w = nearest(st_te.select(XYZ).to_numpy().astype(float), wp.select(XYZ).to_numpy())
    items = sit["features"][0].to_list()[2:] if sit.height else []
    protos = (np.array(sit["vector"].to_list(), float) if sit.height else np.zeros((0, 2)))
    if protos.size:
        protos[:, :2] /= cp.situation_scale
    s = nearest(situation_vectors(st_te, items, cp.situation_scale), protos)
    _, mu, sd = state_scale(st_tr)
    x_te, _, _ = state_scale(st_te)
    p = sta.select(*XYZ, "has_weapon", "armor").to_numpy().astype(float)
    z = nearest((x_te - mu) / sd, (p - mu) / sd)
    new_test = _labels(test.drop(kinds), waypoint=w, situation=s, state=z)
    return new_train, new_test.select(test.columns), {
        "waypoints": wp, "situations": sit, "states": sta}, ctx.warnings
