"""Neural Gas prototypes of one map: waypoints, situations and states, fitted one way.

The cluster stage fits every map of the corpus with these functions, and the
evaluate stage refits each fold's training frames with the same ones, so the
two can never drift apart (same spaces, same count rule, same seeds).

* waypoints from positions (x, y, z), the 2004 paper's waypoint map; their
  count follows :func:`auto_waypoints` unless fixed;
* situations in :class:`~stages.learn.spaces.SituationSpace`;
* states in :class:`~stages.learn.spaces.StateSpace`.

Prototypes are fitted on frames of living players (``alive``), where a human
actually stood; other frames are then assigned to their nearest prototype.
Repeated rows (standing still, same health and items) are fitted once,
weighted by their count: the batch update is the same, the cost is per
distinct row. ``params`` is any object with the cluster stage's fields
(``waypoints``, ``situations``, ``states``, ``ng_max_iter``, ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import polars as pl
import pyarrow as pa

from schemas.cluster import SITUATIONS, STATES, WAYPOINTS

from .spaces import XYZ, SituationSpace, StateSpace

KINDS = ("waypoint", "situation", "state")


def distinct_rows(cells: np.ndarray) -> int:
    """How many distinct rows an integer array has: ``len(np.unique(cells, axis=0))``, through
    one int64 key per row (mixed radix over each column's range) where the ranges allow, a
    sort of N keys instead of N rows (about 5x faster on 1.1 M positions)."""
    if not len(cells):
        return 0
    lo, hi = cells.min(0), cells.max(0)
    span = (hi - lo + 1).astype(object)  # exact products: no int64 overflow in the check
    if np.prod(span) >= 2 ** 62:
        return len(np.unique(cells, axis=0))
    key = np.zeros(len(cells), np.int64)
    for j in range(cells.shape[1]):
        key = key * np.int64(span[j]) + (cells[:, j] - lo[j])
    return len(np.unique(key))


def auto_waypoints(pos: np.ndarray, p) -> int:
    """Waypoint count from the visited extent (occupied cells) and the data size."""
    if p.waypoints > 0:
        return p.waypoints
    if len(pos) == 0:
        return 0
    cells = distinct_rows(np.floor(pos / p.waypoint_cell_qu).astype(np.int64))
    n = min(cells, math.ceil(len(pos) / p.points_per_waypoint))
    return int(np.clip(n, p.min_waypoints, p.max_waypoints))


@dataclass(frozen=True)
class FitJob:
    """One (map, kind) to fit: the rows ``x``, which of them are living players
    (``alive``), the prototypes asked for (``k``) and the cluster parameters."""

    map: str
    kind: str
    x: np.ndarray
    alive: np.ndarray
    k: int
    params: Any


@dataclass
class FitResult:
    """One (map, kind) fitted: centers, wins, the label of every row of the job's
    ``x`` (-1 for rows with NaN), the Neural Gas history and the warnings. With
    nothing to fit, ``fit_rows`` is 0 and the errors are None."""

    map: str
    kind: str
    labels: np.ndarray
    centers: np.ndarray
    wins: np.ndarray
    history: list
    warnings: list[str] = field(default_factory=list)
    fit_rows: int = 0
    train_rows: int = 0
    quantization_error: float | None = None
    qe_all: float | None = None


def fit_job(job: FitJob) -> FitResult:
    """Fit one (map, kind); module-level so executors can pickle it.

    The quantization error over *all* rows (``qe_all``) is beside the fit's own:
    with more than ``params.max_fit_rows`` training rows the fit sees a seeded
    sample of them, and ``qe_all`` shows what the sample cost.
    """
    map_name, kind, x, alive, k, p = job.map, job.kind, job.x, job.alive, job.k, job.params
    warnings: list[str] = []
    labels_all = np.full(len(x), -1, np.int64)
    finite = np.isfinite(x).all(axis=1)
    if (~finite).any():
        warnings.append(f"cluster: map {map_name}: {int((~finite).sum())} frames with NaN "
                        f"{kind} variables left unassigned")
    train = finite & alive if (finite & alive).any() else finite   # dead/spectator frames: assigned only
    rows = np.flatnonzero(train)
    cap = getattr(p, "max_fit_rows", 0)
    if cap and len(rows) > cap:
        rows = np.sort(np.random.default_rng([p.seed, len(rows)]).choice(rows, cap, replace=False))
    xf = x[rows]
    uniq, inverse, counts = np.unique(xf, axis=0, return_inverse=True, return_counts=True)
    distinct = len(uniq)
    if distinct < k:
        who = "frames of living players" if train is not finite else "frames"
        warnings.append(f"cluster: map {map_name}: {distinct} distinct {kind} rows in {len(xf)} "
                        f"{who} for {k} asked prototypes; fitting {distinct}")
        k = distinct
    if k == 0:
        return FitResult(map_name, kind, labels_all, centers=np.empty((0, x.shape[1])),
                         wins=np.empty(0, np.int64), history=[], warnings=warnings)
    from .neural_gas import BatchNeuralGas  # sklearn loads only when fitting

    ng = BatchNeuralGas(k, max_iter=p.ng_max_iter, lambda_initial=p.ng_lambda_initial,
                        random_state=p.seed).fit(uniq, sample_weight=counts)
    if len(rows) == int(finite.sum()):      # every usable row was fitted: labels are the fit's
        labels_all[rows] = ng.labels_[inverse.ravel()]
        qe_all = ng.quantization_error_
    else:
        labels, d2 = nearest_with_distance(x[finite], ng.cluster_centers_)
        labels_all[finite] = labels
        qe_all = float(d2[train[finite]].mean())
    won = labels_all[train]
    return FitResult(map_name, kind, labels_all, centers=ng.cluster_centers_,
                     wins=np.bincount(won, minlength=k), history=ng.history_, warnings=warnings,
                     fit_rows=len(rows), train_rows=int(train.sum()),
                     quantization_error=ng.quantization_error_, qe_all=qe_all)


@dataclass
class MapSpaces:
    """The fitted situation and state spaces of one map, and its training rows."""

    map: str
    situations: SituationSpace
    states: StateSpace
    rows: pl.DataFrame


def map_jobs(map_name: str, st: pl.DataFrame, p) -> tuple[list[FitJob], MapSpaces]:
    """The three fit jobs of one map's extract ``states`` rows, and the spaces they use."""
    pos = st.select(*XYZ).to_numpy().astype(np.float64)
    sit_space = SituationSpace(p.situation_scale).fit(st)
    state_space = StateSpace().fit(st)
    alive = st["alive"].fill_null(True).to_numpy()
    usable = np.isfinite(pos).all(1)
    n_wp = auto_waypoints(pos[usable & alive] if (usable & alive).any() else pos[usable], p)
    jobs = [FitJob(map_name, "waypoint", pos, alive, n_wp, p),
            FitJob(map_name, "situation", sit_space.transform(st), alive, p.situations, p),
            FitJob(map_name, "state", state_space.transform(st), alive, p.states, p)]
    return jobs, MapSpaces(map_name, sit_space, state_space, st)


def nearest_with_distance(x: np.ndarray, protos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest prototype and squared distance per (finite) row; memory stays
    O(chunk x prototypes), never an N x K matrix.

    Positions (3-D, many waypoints) go through a k-d tree, O(N log K) and exact;
    the higher-dimensional spaces through scikit-learn's chunked search, where a
    tree measured 4x slower (8-20 dimensions, 100-200 prototypes)."""
    if x.shape[1] <= 3 and len(protos) >= 32:
        from scipy.spatial import cKDTree  # loaded only when used

        dist, labels = cKDTree(protos).query(x, workers=1)
        return labels.astype(np.int64), dist.astype(np.float64) ** 2
    from sklearn.metrics import pairwise_distances_argmin_min  # loaded only when used

    labels, dist = pairwise_distances_argmin_min(x, protos)
    return labels.astype(np.int64), dist.astype(np.float64) ** 2


def nearest(x: np.ndarray, protos: np.ndarray) -> np.ndarray:
    """Index of the nearest prototype per row (chunked by scikit-learn); -1 for NaN rows."""
    out = np.full(len(x), -1, np.int64)
    ok = np.isfinite(x).all(axis=1)
    if ok.any() and len(protos):
        out[ok] = nearest_with_distance(x[ok], protos)[0]
    return out


def nearest_one(x: np.ndarray, protos: np.ndarray) -> int:
    """The nearest prototype of one point (a bot's loop: no chunking overhead)."""
    return int(np.argmin(((np.asarray(protos) - np.asarray(x).reshape(1, -1)) ** 2).sum(axis=1)))


def assign(spaces: MapSpaces, centers: dict[str, np.ndarray], states: pl.DataFrame
           ) -> dict[str, np.ndarray]:
    """Nearest prototype of each kind for new frames (e.g. held out), in the fitted spaces."""
    return {"waypoint": nearest(states.select(*XYZ).to_numpy().astype(np.float64),
                                centers["waypoint"]),
            "situation": nearest(spaces.situations.transform(states), centers["situation"]),
            "state": nearest(spaces.states.transform(states), centers["state"])}


def prototype_tables(results: list[FitResult], spaces: dict[str, MapSpaces]) -> dict[str, pa.Table]:
    """The cluster stage's ``waypoints``, ``situations``, ``states`` tables, in game units."""
    rows = {k: [] for k in KINDS}
    for r in results:
        m, c, n = r.map, r.centers, len(r.centers)
        base = {"map": [m] * n, r.kind: np.arange(n, dtype=np.int32), "wins": r.wins}
        if r.kind == "waypoint":
            rows["waypoint"].append(pa.table({**base, "x": c[:, 0], "y": c[:, 1], "z": c[:, 2]}))
        elif r.kind == "state":
            o = spaces[m].states.to_original(c)
            rows["state"].append(pa.table({**base, "x": o[:, 0], "y": o[:, 1], "z": o[:, 2],
                                           "has_weapon": o[:, 3], "armor": o[:, 4]}))
        else:
            items = spaces[m].situations.items_
            o = spaces[m].situations.to_original(c)
            feats = spaces[m].situations.features_
            rows["situation"].append(pa.table({
                **base, "health": o[:, 0], "armor": o[:, 1],
                "inventory": [[it for it, v in zip(items, row[2:]) if v >= 0.5] for row in o],
                "features": [feats] * n, "vector": [row.tolist() for row in o]}))
    out = {}
    for kind, name, schema in (("waypoint", "waypoints", WAYPOINTS), ("situation", "situations", SITUATIONS),
                               ("state", "states", STATES)):
        t = [tbl.select(schema.names).cast(schema) for tbl in rows[kind] if tbl.num_rows]
        out[name] = pa.concat_tables(t) if t else schema.empty_table()
    return out
