"""The ``cluster`` stage: Neural Gas waypoints, situations and states per map.

Positions on different maps are unrelated, so every map is clustered on its
own (maps run in parallel through ``ctx.map``), with :class:`BatchNeuralGas`
(see :mod:`stages.neural_gas` for its parameters and defaults):

* ``waypoints`` from the positions (x, y, z) of all valid frames: the waypoint
  map of Thurau et al. 2004;
* ``situations`` from the situation variables of the 2004 paper: health and
  armor (each divided by ``situation_scale`` = 100, so 100 points weigh like
  one item) and one 0/1 dimension per item seen in the map's inventories;
* ``states`` from the 5-d state of the 2005 paper (x, y, z, has_weapon, armor),
  z-scored per dimension except that x, y, z share one scale so distances stay
  isotropic; ``states`` = 200 (the paper used 150-250).

Waypoint count
--------------
``waypoints = 0`` (the default) picks the count from the map and the data:
``clip(min(cells, ceil(n / points_per_waypoint)), min_waypoints, max_waypoints)``
where ``cells`` is the number of distinct ``waypoint_cell_qu`` (64 qu) cubes the
players visited -- the explored extent of the map, so a larger map gets more
waypoints -- and ``n / points_per_waypoint`` (17, the 2004 paper's 19,000
positions for 1,100 prototypes) keeps enough data behind each prototype. The
bounds are the 2005 paper's 50 for small worlds and the 2004 paper's 1,100.
Any count is finally capped by the number of distinct rows.

Prototypes are fitted on the frames of living players (``alive``: pm_type
normal), where a human actually stood; frames of dead or spectating players are
then assigned to their nearest prototype like all others. ``wins`` counts the
fitted frames. Degenerate input never stops the stage: rows with NaN are left unassigned,
too few distinct rows shrink the prototype count, an empty map gets no
prototypes; each case is reported through ``ctx.warn``. ``assignments`` maps
every valid frame to its prototypes and primitive; ``history.json`` holds the
quantization error per Neural Gas epoch (rows ``map, kind, epoch, lambda,
quantization_error``) for the recording.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline.stage import Stage
from schemas.cluster import ASSIGNMENTS, SITUATIONS, STATES, TABLES, WAYPOINTS


KINDS = ("waypoint", "situation", "state")
FRAME_KEY = ["demo_id", "client", "frame"]


@dataclass(frozen=True)
class Params:
    waypoints: int = 0               # 0 = auto from map extent and data
    waypoint_cell_qu: float = 64.0
    points_per_waypoint: int = 17
    min_waypoints: int = 50
    max_waypoints: int = 1100
    situations: int = 100
    situation_scale: float = 100.0
    states: int = 200
    ng_max_iter: int = 10
    ng_lambda_initial: float = 1.0
    seed: int = 0


def auto_waypoints(pos: np.ndarray, p: Params) -> int:
    """Waypoint count from the visited extent (occupied cells) and the data size."""
    if p.waypoints > 0:
        return p.waypoints
    if len(pos) == 0:
        return 0
    cells = len(np.unique(np.floor(pos / p.waypoint_cell_qu).astype(np.int64), axis=0))
    n = min(cells, math.ceil(len(pos) / p.points_per_waypoint))
    return int(np.clip(n, p.min_waypoints, p.max_waypoints))


def _fit_job(job: tuple) -> dict:
    """Fit one (map, kind): module-level so executors can pickle it."""
    map_name, kind, x, alive, k, p = job
    out = {"map": map_name, "kind": kind, "warnings": [], "labels": np.full(len(x), -1, np.int64)}
    finite = np.isfinite(x).all(axis=1)
    if (~finite).any():
        out["warnings"].append(f"cluster: map {map_name}: {int((~finite).sum())} frames with NaN "
                               f"{kind} variables left unassigned")
    train = finite & alive if (finite & alive).any() else finite   # dead/spectator frames: assigned only
    xf = x[train]
    # repeated rows (standing still, same health and items) are fitted once, weighted by count:
    # the batch update is the same, the cost is per distinct row
    uniq, inverse, counts = np.unique(xf, axis=0, return_inverse=True, return_counts=True)
    distinct = len(uniq)
    if distinct < k:
        who = "frames of living players" if train is not finite else "frames"
        out["warnings"].append(f"cluster: map {map_name}: {distinct} distinct {kind} rows in {len(xf)} "
                               f"{who} for {k} asked prototypes; fitting {distinct}")
        k = distinct
    if k == 0:
        out.update(centers=np.empty((0, x.shape[1])), wins=np.empty(0, np.int64), history=[])
        return out
    from .neural_gas import BatchNeuralGas  # sklearn loads only when fitting

    ng = BatchNeuralGas(k, max_iter=p.ng_max_iter, lambda_initial=p.ng_lambda_initial,
                        random_state=p.seed).fit(uniq, sample_weight=counts)
    won = ng.labels_[inverse.ravel()]
    out["labels"][finite] = won if train is finite else ng.predict(x[finite])
    out.update(centers=ng.cluster_centers_, wins=np.bincount(won, minlength=k), history=ng.history_,
               quantization_error=ng.quantization_error_)
    return out


def _scaled_states(st: pl.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """5-d states z-scored (one shared scale for x, y, z); returns (z, mean, scale)."""
    x = st.select("x", "y", "z", pl.col("has_weapon").cast(pl.Float64),
                  pl.col("armor").cast(pl.Float64)).to_numpy().astype(np.float64)
    ok = np.isfinite(x).all(axis=1)
    mu = x[ok].mean(0) if ok.any() else np.zeros(5)
    sd = x[ok].std(0) if ok.any() else np.ones(5)
    sd[:3] = math.sqrt(float((sd[:3] ** 2).mean()))
    sd[sd == 0] = 1.0
    return (x - mu) / sd, mu, sd


def _situation_matrix(st: pl.DataFrame, p: Params) -> tuple[np.ndarray, list[str]]:
    """health, armor (divided by situation_scale) and one 0/1 column per item."""
    items = sorted(set(st["inventory"].explode().drop_nulls().to_list()))
    cols = [pl.col("health").cast(pl.Float64) / p.situation_scale,
            pl.col("armor").cast(pl.Float64) / p.situation_scale]
    cols += [pl.col("inventory").list.contains(it).cast(pl.Float64).alias(f"_i{i}")
             for i, it in enumerate(items)]
    return st.select(cols).to_numpy().astype(np.float64), items


def _jobs(states: pl.DataFrame, p: Params) -> tuple[list, dict]:
    jobs, meta = [], {}
    for (map_name,), st in states.group_by(["map"], maintain_order=True):
        pos = st.select("x", "y", "z").to_numpy().astype(np.float64)
        sit, items = _situation_matrix(st, p)
        z, mu, sd = _scaled_states(st)
        alive = st["alive"].fill_null(True).to_numpy()
        meta[map_name] = {"items": items, "mu": mu, "sd": sd, "rows": st}
        usable = np.isfinite(pos).all(1)
        n_wp = auto_waypoints(pos[usable & alive] if (usable & alive).any() else pos[usable], p)
        jobs.append((map_name, "waypoint", pos, alive, n_wp, p))
        jobs.append((map_name, "situation", sit, alive, p.situations, p))
        jobs.append((map_name, "state", z, alive, p.states, p))
    return jobs, meta


def _prototype_tables(results: list[dict], meta: dict, p: Params) -> dict[str, pa.Table]:
    rows = {k: [] for k in KINDS}
    for r in results:
        m, c, n = r["map"], r["centers"], len(r["centers"])
        base = {"map": [m] * n, r["kind"]: np.arange(n, dtype=np.int32), "wins": r["wins"]}
        if r["kind"] == "waypoint":
            rows["waypoint"].append(pa.table({**base, "x": c[:, 0], "y": c[:, 1], "z": c[:, 2]}))
        elif r["kind"] == "state":
            o = c * meta[m]["sd"] + meta[m]["mu"]
            rows["state"].append(pa.table({**base, "x": o[:, 0], "y": o[:, 1], "z": o[:, 2],
                                           "has_weapon": o[:, 3], "armor": o[:, 4]}))
        else:
            items = meta[m]["items"]
            o = c.copy()
            o[:, :2] *= p.situation_scale
            feats = ["health", "armor", *items]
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


def run(ctx, params: Params) -> dict[str, pa.Table]:
    states = pl.from_arrow(ctx.table("extract", "states")).sort(FRAME_KEY)
    prim = pl.from_arrow(ctx.table("extract", "actions", columns=[*FRAME_KEY, "primitive"]))
    if states["map"].null_count():
        ctx.warn(f"cluster: {states['map'].null_count()} frames without a map name clustered as map ''")
        states = states.with_columns(pl.col("map").fill_null(""))
    jobs, meta = _jobs(states, params)
    results = list(ctx.map(_fit_job, jobs))
    history = []
    for r in results:
        for msg in r["warnings"]:
            ctx.warn(msg)
        history += [{"map": r["map"], "kind": r["kind"], "epoch": h["epoch"], "lambda": h.get("lambda"),
                     "quantization_error": h["quantization_error"]} for h in r["history"]]
    ctx.write_file("history.json", json.dumps(history))
    labels = {(r["map"], r["kind"]): r["labels"] for r in results}
    parts = []
    for m, info in meta.items():
        parts.append(info["rows"].select([*FRAME_KEY, "map", "time_s", "segment", "x", "y", "z"]).with_columns(
            [pl.Series(k, labels[(m, k)], pl.Int64).replace(-1, None).cast(pl.Int32) for k in KINDS]))
    asg = (pl.concat(parts) if parts else pl.DataFrame(schema=pl.from_arrow(ASSIGNMENTS.empty_table()).schema))
    asg = asg.join(prim, on=FRAME_KEY, how="left").sort(FRAME_KEY)
    return {**_prototype_tables(results, meta, params),
            "assignments": asg.select(ASSIGNMENTS.names).to_arrow().cast(ASSIGNMENTS)}


STAGE = Stage(name="cluster", version="2", params=Params, outputs=TABLES, upstream=("extract",), run=run, files={"history": "history.json"},
              view_reads=("world",),
              doc="Neural Gas waypoints, situations and 5-d states per map; frame assignments")
