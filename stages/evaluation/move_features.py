"""The features of ``bc``'s candidates: one row per (step, candidate next waypoint).

A step's candidates are the kernel's support of its current waypoint. Per
candidate (:data:`FEATURES`):

* the last moves: ``lp_ppm``, the variable-order model's log-probability (its
  counts of the step's last 1-4 waypoints); ``back``, the candidate is the
  waypoint just left; ``turn``, the cosine between the heading (previous ->
  current waypoint) and the move;
* the geometry: ``lp_kernel``, the kernel's log-probability (distance);
* the situation: how much the move shortens the walk (graph distance, per qu
  moved) to the nearest health, armor, ammo spot that the player has not emptied
  itself within the item's respawn time (:mod:`stages.learn.item_availability`)
  and to the nearest spot of a weapon the player does not hold, the first two also times the need (``1 -
  health/100``, ``1 - armor/100``), the nearest item spot times the log of the
  seconds since the last pickup of the current life;
* ``visits``: log(1 + the times the candidate was entered before in the current
  life), the pheromone of the 2004 paper.

All columnar (joins, gathers, one sort); no per-row Python.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from stages.learn.item_availability import MAX_TAKEN, TAKEN_KINDS, kind_of, nearest_spots, respawn_s
from stages.learn.next_waypoint import FEATURES, KINDS, candidate_features

__all__ = ["FEATURES", "KINDS", "Context", "context", "features", "kind_of"]
KEY = ["demo_id", "client", "frame"]
MATCH_QU = 128.0  # a pickup is of the nearest spot of its item within this of the player
FRAMES_PER_S = 10


@dataclass
class Context:
    """What a fold's features read: waypoint positions, graph distances from every waypoint to
    the nearest spots of each kind (``kinds``, (4, K, n), and their waypoints ``spots``) and
    of each weapon (``weapons`` names, ``weapon_dist`` (w, n)), the situation per frame
    (``states``: KEY, health, armor, inventory), the pickups (KEY) and ``taken``: each
    pickup's spot (KEY, ``node``, ``kind`` of :data:`TAKEN_KINDS`, ``empty``: the frames it
    stays empty), sorted by player and frame."""

    xyz: np.ndarray
    kinds: np.ndarray
    weapons: list[str]
    weapon_dist: np.ndarray
    states: pl.DataFrame
    pickups: pl.DataFrame
    spots: np.ndarray | None = None
    taken: pl.DataFrame | None = None


def graph_distances(src: np.ndarray, dst: np.ndarray, length: np.ndarray, n: int,
                    sources: list[int]) -> np.ndarray:
    """(len(sources), n) shortest walking distances on the waypoint graph (inf: unreachable)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    if not sources:
        return np.empty((0, n))
    g = csr_matrix((np.maximum(length, 1e-3), (dst, src)), shape=(n, n))  # reversed: to the spot
    return dijkstra(g, indices=np.asarray(sources), directed=True)


def context(spots, edges: pl.DataFrame, xyz: np.ndarray, states: pl.DataFrame,
            pickups: pl.DataFrame) -> Context:
    """A fold's :class:`Context` from its item spots (``tasks.Spot``), graph and frames."""
    n = len(xyz)
    nodes = sorted({s.node for s in spots})
    d = graph_distances(edges["src"].to_numpy(), edges["dst"].to_numpy(),
                        edges["length"].fill_null(1.0).to_numpy(), n, nodes)
    at = {v: i for i, v in enumerate(nodes)}
    finite = d[np.isfinite(d)]
    far = float(finite.max()) + 1.0 if len(finite) else 1.0

    def nearest(sel) -> np.ndarray:
        rows = sorted({at[s.node] for s in spots if sel(s)})
        return np.where(np.isfinite(d[rows]), d[rows], far).min(0) if rows else np.full(n, far)

    rows = [np.array(sorted({at[s.node] for s in spots if k == "any" or kind_of(s.item) == k}), np.int64)
            for k in KINDS]
    kinds, near = nearest_spots(np.where(np.isfinite(d), d, far), np.asarray(nodes, np.int64), rows, far)
    weapons = sorted({s.item for s in spots if kind_of(s.item) == "weapon"})
    wd = np.stack([nearest(lambda s, w=w: s.item == w) for w in weapons]) if weapons else np.empty((0, n))
    st = states.select(*KEY, pl.col("health").cast(pl.Float64), pl.col("armor").cast(pl.Float64),
                       "inventory")
    return Context(xyz, kinds, weapons, wd, st, pickups.select(KEY).unique(), near,
                   taken_spots(spots, pickups, states))


def taken_spots(spots, pickups: pl.DataFrame, states: pl.DataFrame) -> pl.DataFrame:
    """Each pickup's spot: the nearest spot of the same item within :data:`MATCH_QU` of the
    player's position at the pickup's frame (KEY, ``node``, ``kind``, ``empty`` frames; a
    pickup of no such spot is dropped), sorted by player and frame. One distance matrix per
    item name (its pickups by its few spots), not a loop over pickups."""
    schema = {"demo_id": pl.String, "client": pl.Int64, "frame": pl.Int64, "node": pl.Int64,
              "kind": pl.Int64, "empty": pl.Int64}
    if "item" not in pickups.columns or "x" not in states.columns or not spots or not pickups.height:
        return pl.DataFrame(schema=schema)
    pos = states.select(*KEY, "x", "y", "z").cast({"client": pl.Int64, "frame": pl.Int64})
    pk = (pickups.select(*KEY, "item").drop_nulls().cast({"client": pl.Int64, "frame": pl.Int64})
          .join(pos, on=KEY, how="inner"))
    parts = []
    for (item,), grp in pk.group_by(["item"], maintain_order=True):
        mine = [s for s in spots if s.item == item]
        if not mine:
            continue
        sxyz = np.array([s.xyz for s in mine], np.float64)
        pxyz = grp.select("x", "y", "z").to_numpy().astype(np.float64)
        dist = np.linalg.norm(pxyz[:, None, :] - sxyz[None, :, :], axis=2)
        best = dist.argmin(1)
        ok = dist[np.arange(len(best)), best] <= MATCH_QU
        parts.append(grp.filter(pl.Series(ok)).select(*KEY).with_columns(
            node=pl.Series(np.array([s.node for s in mine], np.int64)[best[ok]]),
            kind=pl.lit(TAKEN_KINDS.index(kind_of(item)), pl.Int64),
            empty=pl.lit(int(round(respawn_s(item) * FRAMES_PER_S)), pl.Int64)))
    if not parts:
        return pl.DataFrame(schema=schema)
    return pl.concat(parts).cast(schema).sort("demo_id", "client", "frame", "node", "kind")


def _taken(steps: pl.DataFrame, life: pl.DataFrame, ctx: Context
           ) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
    """(steps, :data:`MAX_TAKEN`) spot waypoints (-1: none) and kinds of the spots each step's
    player emptied itself and that are still empty when it leaves ``h1``: its pickups up to
    the step's frame (where it entered ``h1``), and those at ``h1``'s own spot before it
    entered ``dst`` (taken while standing there: no hint of where it goes next; ``life``: all
    the steps of the lives of ``steps``, which tell when that was)."""
    if ctx.taken is None or not ctx.taken.height or not steps.height:
        return None, None
    tk = ctx.taken.with_row_index("_g")
    nxt = (life.select("segment", pl.col("frame").cast(pl.Int64)).sort("segment", "frame")
           .with_columns(_dec=pl.col("frame").shift(-1).over("segment") - 1))
    s = (steps.select("demo_id", pl.col("client").cast(pl.Int64), pl.col("frame").cast(pl.Int64),
                      "segment", "h1")
         .with_row_index("_i")
         .join(nxt, on=["segment", "frame"], how="left", maintain_order="left"))
    s = s.with_columns(_dec=pl.max_horizontal("frame", pl.col("_dec").fill_null(pl.col("frame"))))
    s = s.sort("_dec")
    s = s.join_asof(tk.select("demo_id", "client", pl.col("frame").alias("_pf"), "_g"),
                    left_on="_dec", right_on="_pf", by=["demo_id", "client"], strategy="backward",
                    check_sortedness=False).sort("_i")
    g = s["_g"].fill_null(-1).cast(pl.Int64).to_numpy()
    frame, dec, h1 = (s[c].to_numpy() for c in ("frame", "_dec", "h1"))
    who = (tk["demo_id"] + "/" + tk["client"].cast(pl.String)).to_numpy()
    pf, node, kind, empty = (tk[c].to_numpy() for c in ("frame", "node", "kind", "empty"))
    idx = g[:, None] - np.arange(MAX_TAKEN)[None, :]  # (steps, M): the player's last pickups
    safe = np.maximum(idx, 0)
    ok = (g[:, None] >= 0) & (idx >= 0) & (who[safe] == who[np.maximum(g, 0)][:, None])
    ok &= dec[:, None] - pf[safe] < empty[safe]
    ok &= (pf[safe] <= frame[:, None]) | (node[safe] == h1[:, None])
    return np.where(ok, node[safe], -1), np.where(ok, kind[safe], -1)


def _since_pickup(steps: pl.DataFrame, life: pl.DataFrame, ctx: Context) -> np.ndarray:
    """Seconds since the last pickup of the step's life (or since the life began)."""
    start = life.group_by("segment").agg(pl.col("frame").min().alias("_s"))
    pk = ctx.pickups.cast({"client": steps.schema["client"], "frame": pl.Int64}).rename({"frame": "_p"})
    s = (steps.select("demo_id", "client", "segment", pl.col("frame").cast(pl.Int64)).with_row_index("_i")
         .join(start, on="segment", how="left").sort("frame")
         .join_asof(pk.sort("_p"), left_on="frame", right_on="_p", by=["demo_id", "client"],
                    strategy="backward", check_sortedness=False).sort("_i"))
    last = np.maximum(s["_p"].fill_null(-1).to_numpy(), s["_s"].to_numpy())
    return (s["frame"].to_numpy() - last) / 10.0


def _visits(steps: pl.DataFrame, life: pl.DataFrame, row: np.ndarray, cand: np.ndarray, n: int
            ) -> np.ndarray:
    """Times ``cand`` was entered earlier in the life of step ``row``, among ``life``'s steps."""
    ids, seg = np.unique(life["segment"].to_numpy(), return_inverse=True)
    big = np.int64(1) << 31
    enc = np.sort((seg * n + life["h1"].to_numpy()) * big + life["frame"].to_numpy().astype(np.int64))
    at = np.searchsorted(ids, steps["segment"].to_numpy())[row]
    frame = steps["frame"].to_numpy().astype(np.int64)[row]
    key = (at * n + cand) * big
    return (np.searchsorted(enc, key + frame) - np.searchsorted(enc, key)).astype(np.float64)


def features(steps: pl.DataFrame, probs: pl.DataFrame, ctx: Context, life: pl.DataFrame | None = None
             ) -> tuple[np.ndarray, pl.DataFrame]:
    """(rows, len(FEATURES)) features of every candidate of ``probs`` (``row, dst, base, p``:
    ``ppm`` over each step's support) and those candidates (``row, dst``). ``life``: every step
    of the lives of ``steps`` (a sample of them) that visits and pickups count from."""
    life = steps if life is None else life
    n = len(ctx.xyz)
    cand = probs.select(pl.col("row").cast(pl.Int64), pl.col("dst").cast(pl.Int64), "base", "p")
    row, dst = cand["row"].to_numpy(), cand["dst"].to_numpy()
    h1 = steps["h1"].to_numpy()[row]
    h2 = steps["h2"].fill_null(-1).to_numpy()[row]
    sit = steps.select(*KEY).with_columns(pl.col("frame").cast(ctx.states.schema["frame"]),
                                          pl.col("client").cast(ctx.states.schema["client"]))
    sit = sit.join(ctx.states, on=KEY, how="left", maintain_order="left")
    health = sit["health"].fill_null(100.0).to_numpy()[row]
    armor = sit["armor"].fill_null(0.0).to_numpy()[row]
    lacks = None
    if ctx.weapons:
        inv = sit.select(pl.col("inventory").fill_null([]).list.contains(w).alias(w) for w in ctx.weapons)
        lacks = ~inv.to_numpy().astype(bool)[row]  # (rows, w)
    since = _since_pickup(steps, life, ctx)[row]
    taken, taken_kind = _taken(steps, life, ctx)
    x = candidate_features(ctx.xyz, ctx.kinds, ctx.weapon_dist, h1, h2, dst, cand["p"].to_numpy(),
                           cand["base"].to_numpy(), _visits(steps, life, row, dst, n), health, armor,
                           lacks, since, ctx.spots, *((taken[row], taken_kind[row]) if taken is not None
                                                      else (None, None)))
    return x, cand.select("row", "dst")

