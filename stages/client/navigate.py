"""Routes on the map's navigation graph (``world``'s ``nav_nodes`` and ``nav_edges``).

The learned controller says *where* to go (a waypoint of its graph); when the
bot is far from it (just spawned: spawns lie hundreds of qu from the humans'
waypoints) or stuck, :class:`Navigator` says *how*: the shortest chain of
navigation moves from the node nearest the player to the node nearest the
target, so the bot walks around walls instead of into them. Each leg keeps
its move kind, so the bot jumps where the graph says jump and climbs where it
says ladder. A ``door`` leg walks into a door that opens on touch (it costs the
wait, ``DOOR_WAIT_QU``); a ``teleport`` leg walks into the teleporter, and costs
``TELEPORT_QU`` however far its destination lies; a ``swim`` leg (out of water) costs
``SWIM_COST`` times its length.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import polars as pl
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

Z_WEIGHT = 2.0  # another floor is farther than the same distance on this one
AVOID_COST = 50.0
FAILED_EDGE_COST = 1000.0  # a move the player failed: taken again only if nothing else goes
DOOR_WAIT_QU = 150.0   # about a second of running: a door swings open at 90 degrees a second
TELEPORT_QU = 64.0     # a teleport's length is src to destination, its cost a step into it
SWIM_COST = 2.0        # per qu of a swim: pmove halves the wished speed in water
PATIENT_KINDS = ("door",)  # legs to keep walking into while blocked (not stuck: waiting)


@dataclass(frozen=True)
class Route:
    """Points to pass (nav node origins), the move kind reaching each, and its length."""

    points: np.ndarray  # (k, 3)
    kinds: tuple[str, ...]
    length: float
    nodes: np.ndarray | None = None  # (k,) their node ids


class Navigator:
    """Shortest routes over one map's navigation graph."""

    def __init__(self, xyz: np.ndarray, src: np.ndarray, dst: np.ndarray, length: np.ndarray,
                 kind: list[str]) -> None:
        self.xyz = np.asarray(xyz, float)
        n = len(self.xyz)
        self._kind = {(int(a), int(b)): k for a, b, k in zip(src, dst, kind)}
        kinds = np.asarray(kind, object)
        cost = np.maximum(np.asarray(length, float), 1e-3)
        cost = np.where(kinds == "teleport", TELEPORT_QU, cost + DOOR_WAIT_QU * (kinds == "door"))
        cost = np.where(kinds == "swim", SWIM_COST * cost, cost)
        self._graph = csr_matrix((cost, (src, dst)), shape=(n, n))
        self._tree = cKDTree(self.xyz * [1.0, 1.0, Z_WEIGHT]) if n else None

    def kind_of(self, a: int, b: int) -> str:
        """The kind of the move from node ``a`` to node ``b`` (KeyError: no such edge)."""
        return self._kind[(int(a), int(b))]

    def moves(self) -> dict[tuple[int, int], str]:
        """Every edge (src, dst) and its kind."""
        return dict(self._kind)

    @classmethod
    def from_tables(cls, nodes: pl.DataFrame, edges: pl.DataFrame, map_name: str
                    ) -> Navigator | None:
        """The map's navigator from the world tables; None when the map has no graph."""
        nodes = nodes.filter(pl.col("map") == map_name).sort("node")
        edges = edges.filter(pl.col("map") == map_name)
        if not nodes.height or not edges.height:
            return None
        return cls(nodes.select("x", "y", "z").to_numpy(), edges["src"].to_numpy(),
                   edges["dst"].to_numpy(), edges["length"].to_numpy(), edges["kind"].to_list())

    def nearest(self, xyz) -> int:
        return int(self._tree.query(np.asarray(xyz, float) * [1.0, 1.0, Z_WEIGHT])[1])

    def near(self, xyz, k: int) -> np.ndarray:
        """The ``k`` nodes nearest ``xyz``, nearest first."""
        k = min(k, len(self.xyz))
        _, i = self._tree.query(np.asarray(xyz, float) * [1.0, 1.0, Z_WEIGHT], k=k)
        return np.atleast_1d(i)

    def route(self, start, goal, avoid: Sequence[int] = (),
              avoid_edges: Sequence[tuple[int, int]] = (), start_node: int | None = None
              ) -> Route | None:
        """The shortest route from the node nearest ``start`` to the node nearest ``goal``;
        None when the goal's node cannot be reached. Moves onto the ``avoid`` nodes (where
        the bot got stuck: a closed door, a move it failed) cost ``AVOID_COST`` times more,
        the ``avoid_edges`` (src, dst) moves it failed ``FAILED_EDGE_COST`` times;
        ``start_node`` starts it there instead."""
        if self._tree is None:
            return None
        a, b = self.nearest(start) if start_node is None else start_node, self.nearest(goal)
        graph = self._graph
        if len(avoid) or len(avoid_edges):
            graph = graph.copy()
            hit = np.isin(graph.indices, np.asarray(avoid, np.int64))
            graph.data[hit] *= AVOID_COST
            for u, v in set(avoid_edges):
                row = slice(graph.indptr[u], graph.indptr[u + 1])
                graph.data[row][graph.indices[row] == v] *= FAILED_EDGE_COST
        dist, pred = dijkstra(graph, indices=a, return_predecessors=True)
        if not np.isfinite(dist[b]):
            return None
        chain = [b]
        while chain[-1] != a:
            chain.append(int(pred[chain[-1]]))
        chain.reverse()
        kinds = tuple(["walk"] + [self._kind[(u, v)] for u, v in zip(chain, chain[1:])])
        pts = self.xyz[chain]
        return Route(pts, kinds, float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()),
                     np.asarray(chain))
