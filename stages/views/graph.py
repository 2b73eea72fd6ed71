"""graph recording: the waypoint graph in 3D and the state transition graph.

* ``/world/<map>/edges``: one straight line strip per observed move
  ``src -> dst`` between waypoint prototypes, thicker (in screen points) and
  brighter (viridis: blue -> yellow) the higher ``P(dst | src)``; at most
  ``max_edges`` per map,
  most observed first;
* ``/world/<map>/nodes``: the waypoints, radius by visits, red where a node has
  no observed successor (a dead end of the data);
* ``/graph/<map>/states``: the state transition graph (``transitions``) as a
  node-link graph of the at most ``max_states`` most visited states, edges with
  ``prob >= min_prob``;
* ``/docs/graph/<map>``: node, edge and transition counts.
* ``/world/<map>/level``: the map's geometry from the ``world`` stage, when its
  BSP was given (:func:`stages.views.worldmesh.world_mesh`; nothing otherwise).
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import recording as R

from . import path, xyz
from .cluster import win_radii
from .worldmesh import world_mesh

MAX_EDGES = 20_000     # waypoint edges per map
MAX_STATES = 250       # state nodes per map in the graph view (2005 paper: 150-250 states)
MIN_PROB = 0.05        # transitions drawn in the graph view
MAX_MAPS = 8
DEAD_END = (230, 60, 60)


def edge_style(prob: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Colour and radius of an edge from its transition probability."""
    p = np.nan_to_num(np.asarray(prob, np.float64), nan=0.0).clip(0, 1)
    return R.colormap(p, 0.0, 1.0, low=0.2), (-(0.5 + 2.5 * p)).astype(np.float32)


def waypoint_edges(nodes: pl.DataFrame, edges: pl.DataFrame, max_edges: int = MAX_EDGES
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start and end coordinates and probability of the most observed edges of one map."""
    e = edges.sort(["count", "src", "dst"], descending=[True, False, False]).head(max_edges)
    pos = nodes.select(["waypoint", "x", "y", "z"])
    a = e.join(pos, left_on="src", right_on="waypoint", how="inner")
    ab = a.join(pos, left_on="dst", right_on="waypoint", how="inner", suffix="_dst")
    start = ab.select(["x", "y", "z"]).to_numpy()
    end = ab.select(["x_dst", "y_dst", "z_dst"]).to_numpy()
    return start, end, ab["prob"].to_numpy()


def state_graph(tr: pl.DataFrame, max_states: int = MAX_STATES, min_prob: float = MIN_PROB
                ) -> tuple[pl.DataFrame, pl.DataFrame]:
    """The most visited states (by outgoing count) and their kept transitions."""
    out = tr.group_by("state").agg(pl.col("count").sum().alias("n")).sort(
        ["n", "state"], descending=[True, False]).head(max_states)
    keep = out["state"].to_list()
    e = tr.filter(pl.col("state").is_in(keep) & pl.col("next_state").is_in(keep)
                  & (pl.col("prob") >= min_prob) & (pl.col("state") != pl.col("next_state")))
    return out.sort("state"), e.sort(["state", "next_state"])


def _log_map(rec: R.Recording, m: str, nodes: pl.DataFrame, edges: pl.DataFrame,
             tr: pl.DataFrame, max_edges: int, max_states: int, min_prob: float) -> np.ndarray:
    n = nodes.filter(pl.col("map") == m).sort("waypoint")
    e = edges.filter(pl.col("map") == m)
    start, end, prob = waypoint_edges(n, e, max_edges)
    colors, radii = edge_style(prob)
    rec.segments(path("world", m, "edges"), start, end, colors=colors, radii=radii)
    visits = n["visits"].fill_null(0).to_numpy()
    node_colors = np.tile(np.array((200, 200, 210), np.uint8), (len(n), 1))
    node_colors[n["out_degree"].fill_null(0).to_numpy() == 0] = DEAD_END
    rec.static_points(path("world", m, "nodes"), xyz(n.to_arrow()), colors=node_colors,
                      radii=win_radii(visits, -1.5, -5.0),
                      labels=[str(i) for i in n["waypoint"].to_list()], show_labels=False)
    t = tr.filter(pl.col("map") == m)
    states, kept = state_graph(t, max_states, min_prob)
    if len(states):
        rec.graph(path("graph", m, "states"), states["state"].to_list(),
                  kept["state"].to_list(), kept["next_state"].to_list(),
                  labels=[str(s) for s in states["state"].to_list()],
                  radii=win_radii(states["n"].to_numpy(), 3.0, 12.0))
    rec.document(path("docs", "graph", m), "\n".join([
        f"## {m}", f"- waypoints: {len(n)}, observed edges: {len(e)} (drawn: {len(prob)})",
        f"- dead ends (no observed successor): {int((n['out_degree'].fill_null(0) == 0).sum())}",
        f"- states with transitions: {t['state'].n_unique()}, transitions: {len(t)} "
        f"(drawn: {len(kept)} with P >= {min_prob} among the {len(states)} most visited states)",
        "- edge colour and width: P(dst | src), dark = low, yellow = high"]))
    return xyz(n.to_arrow())


def log(ctx, rec: R.Recording, params=None, *, max_edges: int = MAX_EDGES,
        max_states: int = MAX_STATES, min_prob: float = MIN_PROB, max_maps: int = MAX_MAPS) -> None:
    """Log the waypoint and state graphs of at most ``max_maps`` maps (defaults above)."""
    nodes = pl.from_arrow(ctx.table("graph", "nodes"))
    edges = pl.from_arrow(ctx.table("graph", "edges"))
    tr = pl.from_arrow(ctx.table("graph", "transitions"))
    sizes = nodes.group_by("map").agg(pl.col("visits").sum()).sort(
        ["visits", "map"], descending=[True, False])
    maps = sizes["map"].to_list()[:max_maps]
    extents = {m: _log_map(rec, m, nodes, edges, tr, max_edges, max_states, min_prob) for m in maps}
    for m in maps:
        world_mesh(ctx, rec, m)
    rec.set_blueprint(blueprint(extents))


def blueprint(map_extents: dict[str, np.ndarray]):
    """Per map: the 3D waypoint graph (large) beside the state graph and the counts."""
    per_map = []
    for m, pts in map_extents.items():
        world = R.view_3d(path("world", m), name=f"{m}: waypoint graph, P(dst | src)",
                          eye=R.eye_over(pts))
        side = R.column(R.view_graph(path("graph", m), name=f"{m}: state transitions"),
                        R.view_doc(path("docs", "graph", m), name="counts"), shares=[3, 1])
        per_map.append(R.row(world, side, shares=[3, 2], name=m))
    root = (per_map[0] if len(per_map) == 1 else R.tabs(*per_map)) if per_map else R.view_3d("/world")
    return R.layout(root, timeline=None)
