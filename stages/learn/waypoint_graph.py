"""The waypoint map of Thurau et al. 2004 (section 2.1) from clustered trajectories.

An edge i -> j exists only where a player was seen moving from waypoint i to
waypoint j in consecutive frames of one segment (not Hebbian co-activation,
which would connect the two sides of a wall or a one-way drop); its length is
the Euclidean distance of the prototypes. ``distance_matrix`` gives the
all-pairs shortest directed path lengths, the paper's matrix D.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa

from schemas import graph as schema

from .frames import frame
from .trajectories import changes, ordered, with_xyz

MIN_LENGTH = 1e-3  # qu; csgraph drops explicit zeros, so coincident prototypes keep an edge


def distance_matrix(src: np.ndarray, dst: np.ndarray, length: np.ndarray, n: int) -> np.ndarray:
    """All-pairs shortest directed path lengths (Dijkstra); inf where unreachable."""
    from scipy.sparse import csr_matrix  # (scipy loads in 0.25 s: only where it is used)
    from scipy.sparse.csgraph import shortest_path

    w = np.maximum(np.asarray(length, dtype=np.float64), MIN_LENGTH)
    g = csr_matrix((w, (np.asarray(src), np.asarray(dst))), shape=(n, n))
    return shortest_path(g, method="D", directed=True)


def build_edges(assignments: pa.Table | pl.DataFrame, waypoints: pa.Table | pl.DataFrame,
                ) -> pa.Table:
    """Directed waypoint edges: observed moves src -> dst with count, P and length."""
    df = ordered(assignments)
    moves = (changes(df, "waypoint")
             .group_by("map", "a", "b").agg(pl.len().alias("count"))
             .rename({"a": "src", "b": "dst"}))
    moves = moves.with_columns(pl.col("count").cast(pl.Int64)).with_columns(  # eq. 2's weights
        prob=pl.col("count") / pl.col("count").sum().over("map", "src"))
    wp = with_xyz(waypoints).select("map", "waypoint", "x", "y", "z")
    moves = (moves.join(wp.rename({"waypoint": "src", "x": "x0", "y": "y0", "z": "z0"}),
                        on=["map", "src"], how="left")
                  .join(wp.rename({"waypoint": "dst", "x": "x1", "y": "y1", "z": "z1"}),
                        on=["map", "dst"], how="left"))
    length = ((pl.col("x1") - pl.col("x0")) ** 2 + (pl.col("y1") - pl.col("y0")) ** 2
              + (pl.col("z1") - pl.col("z0")) ** 2).sqrt()
    return (moves.with_columns(length=length.cast(pl.Float64))
                 .select("map", "src", "dst", "count", "prob", "length")
                 .sort("map", "src", "dst").to_arrow())


def build_nodes(assignments: pa.Table, waypoints: pa.Table, edges: pa.Table) -> pa.Table:
    """Waypoint prototypes with their visit count and observed out-degree."""
    wp = with_xyz(waypoints).select("map", "waypoint", "x", "y", "z")
    visits = (frame(assignments).filter(pl.col("waypoint").is_not_null())
              .group_by("map", "waypoint").agg(pl.len().cast(pl.Int64).alias("visits")))
    deg = (frame(edges).group_by("map", pl.col("src").alias("waypoint"))
           .agg(pl.len().cast(pl.Int32).alias("out_degree")))
    wp = wp.cast({"waypoint": pl.Int32})
    out = (wp.join(visits.cast({"waypoint": pl.Int32}), on=["map", "waypoint"], how="left")
             .join(deg.cast({"waypoint": pl.Int32}), on=["map", "waypoint"], how="left")
             .with_columns(pl.col("visits").fill_null(0), pl.col("out_degree").fill_null(0)))
    return out.sort("map", "waypoint").to_arrow()


def build_distances(edges: pa.Table, nodes: pa.Table) -> pa.Table:
    """Long table of the finite off-diagonal entries of D, per map."""
    e, nd = frame(edges), frame(nodes)
    parts = []
    for (m,), sub in e.group_by("map", maintain_order=True):
        ids = nd.filter(pl.col("map") == m)["waypoint"]
        n = int(max(ids.max() if len(ids) else -1, sub["src"].max(), sub["dst"].max())) + 1
        d = distance_matrix(sub["src"].to_numpy(), sub["dst"].to_numpy(),
                            sub["length"].fill_null(MIN_LENGTH).to_numpy(), n)
        i, j = np.nonzero(np.isfinite(d) & ~np.eye(n, dtype=bool))
        parts.append(pa.table({"map": pa.array([m] * len(i), pa.string()),
                               "src": i.astype(np.int32), "dst": j.astype(np.int32),
                               "distance": d[i, j]}))
    return pa.concat_tables(parts) if parts else schema.DISTANCES.empty_table()


def build_patterns(assignments: pa.Table | pl.DataFrame) -> pa.Table:
    """Movement patterns: per segment, maximal runs of one situation, as waypoint lists.

    A run ends when the situation changes (``ends_in_change``; mostly an item
    pickup) or the segment ends. Consecutive repeats of a waypoint are one step.
    """
    df = ordered(assignments).filter(pl.col("waypoint").is_not_null()
                                     & pl.col("situation").is_not_null())
    new = (~pl.col("cont")) | (pl.col("situation") != pl.col("situation").shift(1)).fill_null(True)
    df = df.with_columns(_new=new)
    df = df.with_columns(
        _pid=pl.col("_new").cum_sum(),
        _chg=(pl.col("cont").shift(-1) & pl.col("_new").shift(-1)).fill_null(False),
        _keep=pl.col("_new") | (pl.col("waypoint") != pl.col("waypoint").shift(1)).fill_null(True))
    ends = df.group_by("_pid").agg(pl.col("_chg").last().alias("ends_in_change"))
    out = (df.filter("_keep").join(ends, on="_pid", how="left")
             .with_columns(pattern=(pl.col("_pid").rank("dense").over("map") - 1).cast(pl.Int32),
                           step=(pl.int_range(pl.len()).over("_pid")).cast(pl.Int32)))
    cols = [c for c in schema.PATTERNS.names]
    return out.select(cols).sort("map", "pattern", "step").to_arrow()


