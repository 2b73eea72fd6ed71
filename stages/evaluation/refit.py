"""Refit the cluster stage's prototypes on a fold's training frames only.

The strict reading of "no frame of a test demo reaches a training table":
even the unsupervised Neural Gas prototypes (waypoints, situations, states)
are fit without the held-out demo, by the cluster stage's own fit path
(:mod:`stages.learn.prototypes`: same spaces, count rules and seeds) on the
training frames of ``extract.states``; the held-out frames are then assigned
to the nearest refit prototype in the spaces fitted on the training frames.

Two levels, by what the caller has:

* :func:`refit_all` needs ``extract.states`` and refits all three kinds;
* :func:`refit_waypoints` needs only positions and refits the waypoints
  (states and situations stay the cluster stage's, fit on all demos).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from stages.learn import prototypes as P

KEY = ["demo_id", "client", "frame"]


def fit_map(states: pl.DataFrame, p) -> tuple[P.MapSpaces, dict[str, P.FitResult]]:
    """The cluster stage's fit of one map's ``states`` rows: spaces and per-kind results."""
    states = states.sort(KEY)
    jobs, spaces = P.map_jobs(states["map"][0], states, p)
    return spaces, {job.kind: P.fit_job(job) for job in jobs}


def _labels(df: pl.DataFrame, **cols: np.ndarray) -> pl.DataFrame:
    series = [pl.Series(k, v, pl.Int64).replace(-1, None).cast(pl.Int32) for k, v in cols.items()]
    return df.with_columns(series)


def refit_waypoints(train: pl.DataFrame, test: pl.DataFrame, p
                    ) -> tuple[pl.DataFrame, pl.DataFrame, pl.DataFrame]:
    """The cluster stage's waypoint fit on training positions; test frames assigned."""
    x = train.select(P.XYZ).to_numpy().astype(np.float64)
    n = P.auto_waypoints(x, p)
    r = P.fit_job(P.FitJob(train["map"][0], "waypoint", x, np.ones(len(x), bool), n, p))
    c = r.centers
    wp = pl.DataFrame({"map": [train["map"][0]] * len(c), "waypoint": np.arange(len(c), dtype=np.int32),
                       "x": c[:, 0], "y": c[:, 1], "z": c[:, 2], "wins": r.wins})
    test_xyz = test.select(P.XYZ).to_numpy().astype(np.float64)
    return (_labels(train, waypoint=r.labels), _labels(test, waypoint=P.nearest(test_xyz, c)), wp)


@dataclass
class Refit:
    """A fold's prototypes refit: its training and test rows relabelled (other columns
    kept), the prototype tables, the fitted spaces, the centers (in those spaces)
    and the fit's warnings."""

    train: pl.DataFrame
    test: pl.DataFrame
    protos: dict[str, pl.DataFrame]
    spaces: P.MapSpaces
    centers: dict[str, np.ndarray]
    warnings: list[str]


def refit_all(states: pl.DataFrame, train: pl.DataFrame, test: pl.DataFrame, p) -> Refit:
    """Fit the three kinds on the training frames; assign the test frames.

    ``states`` is extract's table (any superset of the fold); ``train``/``test``
    the fold's assignment rows.
    """
    kinds = list(P.KINDS)
    st_tr = states.join(train.select(KEY), on=KEY, how="semi")
    spaces, results = fit_map(st_tr, p)
    fitted = _labels(spaces.rows.select(KEY), **{k: results[k].labels for k in kinds})
    new_train = train.drop(kinds).join(fitted, on=KEY, how="left")
    st_te = test.select(KEY).join(states, on=KEY, how="left")
    centers = {k: results[k].centers for k in kinds}
    near = P.assign(spaces, centers, st_te)
    new_test = _labels(test.drop(kinds), **near)
    tables = {k: pl.from_arrow(v) for k, v in
              P.prototype_tables(list(results.values()), {spaces.map: spaces}).items()}
    warnings = [w for r in results.values() for w in r.warnings]
    return Refit(new_train.select(train.columns), new_test.select(test.columns), tables, spaces,
                 centers, warnings)


ACTION_COLUMNS = ["yaw", "pitch", "forward", "side", "up"]


def refit_primitives(actions: pl.DataFrame, train: pl.DataFrame, test: pl.DataFrame, *,
                     k: int, minibatch_above: int, seed: int, max_fit_rows: int
                     ) -> tuple[pl.DataFrame, pl.DataFrame, np.ndarray, list[str]]:
    """The extract stage's k-means primitives fitted on the training frames' actions only.

    Fitted on living, non-terminal training frames (as extract fits); every
    train and test row gets its nearest training primitive. Returns both frames
    with ``primitive`` replaced, the centroids and the fit's warnings.
    """
    from stages.learn.primitives import fit_primitives

    cols = [*KEY, *ACTION_COLUMNS, "terminal"]
    a = actions.select(cols)
    tr = train.select(*KEY, "alive").join(a, on=KEY, how="left")
    x = tr.select(ACTION_COLUMNS).to_numpy().astype(np.float64)
    mask = (tr["alive"].fill_null(True) & ~tr["terminal"].fill_null(True)).to_numpy()
    warnings: list[str] = []
    prims, labels = fit_primitives(x, mask, k=k, minibatch_above=minibatch_above, seed=seed,
                                   max_fit_rows=max_fit_rows, warn=warnings.append)
    te = test.select(KEY).join(a, on=KEY, how="left")
    test_labels = prims.predict(te.select(ACTION_COLUMNS).to_numpy().astype(np.float64))
    new_train = train.drop("primitive").join(
        _labels(tr.select(KEY), primitive=labels), on=KEY, how="left")
    new_test = test.drop("primitive").join(
        _labels(te.select(KEY), primitive=test_labels), on=KEY, how="left")
    return new_train.select(train.columns), new_test.select(test.columns), prims.centers, warnings
