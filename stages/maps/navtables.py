"""The ``world`` stage's navigation tables of a map: ``nav_nodes``, ``nav_edges``, ``nav_coverage``.

Coverage is measured where spawns and items come to rest in game (a player
spawns 9 qu up and falls onto its spawn pad; an item drops onto the floor at
spawn), against the nodes: the nearest node's distance and component, and
whether a node of the spawns' component (the one holding most spawn points) is
within ``NEAR_QU``. A pad may float above the floor (urbanjungle's at
(-224, 2192) by 58 qu): its top is then left by a one-way drop, so a spawn
whose pad is off the spawns' component, but whose pad's node reaches that
component along ``nav_edges``, is measured at the floor it drops to (traced
with the pads out of the collision). A pad over a pit, or one walled in, has
no such path and stays measured on the pad, off home.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from schemas import world as schema

from .brushents import BrushEntities
from .collision import Hull, without_boxes
from .formats import SPAWN_PREFIX
from .mesh import Mesh
from .navgraph import NEAR_QU, NavGraph, build_navgraph, coverage, home_component, standing
from .navmoves import KINDS

DEATHMATCH_SPAWN = SPAWN_PREFIX[0] + "deathmatch"


def _xyz(t: pa.Table) -> np.ndarray:
    return np.stack([t[c].to_numpy(zero_copy_only=False) for c in "xyz"], 1).astype(np.float64)


def _places(hull: Hull, spawns: pa.Table, items: pa.Table):
    """(entity, classname, what, resting origin, floor) of deathmatch spawns and items with an
    origin; ``floor`` is where a spawned player lands stepping off its pad (the pads out of the
    collision), an item's rest for an item."""
    sp = spawns.filter(pc.equal(spawns["classname"], DEATHMATCH_SPAWN))
    bare = without_boxes(hull)
    entity, classname, what, rest, floor = [], [], [], [], []
    for t, kind in ((sp, "spawn"), (items, "item")):
        t = t.filter(pc.is_valid(t["x"]))
        entity.append(t["entity"].to_numpy())
        classname += t["classname"].to_pylist()
        what += [kind] * t.num_rows
        xyz, item = _xyz(t), kind == "item"
        on = standing(hull, xyz, item=item, pad=False) if t.num_rows else np.zeros((0, 3))
        rest.append(on)
        floor.append(standing(bare, xyz, pad=False) if t.num_rows and not item else on)
    return (np.concatenate(entity), classname, what, np.concatenate(rest),
            np.concatenate(floor))


def nav_tables(map_name: str, hull: Hull, mesh: Mesh, spawns: pa.Table, items: pa.Table,
               ents: BrushEntities | None = None
               ) -> tuple[dict[str, pa.Table], NavGraph, int]:
    """The three navigation tables of ``map_name``, the graph they hold and the spawns'
    component ``home`` was measured against; ``hull`` and ``ents`` from
    :func:`stages.maps.brushents.nav_hull`."""
    g = build_navgraph(hull, mesh, ents=ents)
    n, e = len(g.xyz), len(g.src)
    nodes = pa.Table.from_arrays([
        pa.array([map_name] * n, pa.string()), pa.array(np.arange(n, dtype=np.int32)),
        *(pa.array(g.xyz[:, i].astype(np.float32)) for i in range(3)),
        pa.array(g.area), pa.array(g.component)], schema=schema.NAV_NODES)
    edges = pa.Table.from_arrays([
        pa.array([map_name] * e, pa.string()), pa.array(g.src), pa.array(g.dst),
        pa.array(np.asarray(KINDS, object)[g.kind].tolist(), pa.string()), pa.array(g.length)],
        schema=schema.NAV_EDGES)
    entity, classname, what, rest, floor = _places(hull, spawns, items)
    is_spawn = np.asarray(what) == "spawn"
    home = home_component(g, rest[is_spawn])
    dist, comp, node = coverage(g, rest)
    home_d = coverage(g, rest, home=home)[0]
    # off its pad, where the pad is off home but leads there
    drops = is_spawn & (home_d > NEAR_QU) & (dist <= NEAR_QU)
    drops[drops] = _reaches(g, home)[node[drops]]
    if drops.any():
        rest[drops] = floor[drops]
        dist[drops], comp[drops], node[drops] = coverage(g, rest[drops])
        home_d[drops] = coverage(g, rest[drops], home=home)[0]
    cov = pa.Table.from_arrays([
        pa.array([map_name] * len(what), pa.string()), pa.array(entity.astype(np.int32)),
        pa.array(classname, pa.string()), pa.array(what, pa.string()),
        pa.array(node, pa.int32()), pa.array(dist.astype(np.float32)),
        pa.array(comp.astype(np.int32)), pa.array(home_d <= NEAR_QU)], schema=schema.NAV_COVERAGE)
    return {"nav_nodes": nodes, "nav_edges": edges, "nav_coverage": cov}, g, home


def _reaches(g: NavGraph, home: int) -> np.ndarray:
    """(n,) bool: the nodes from which some path along the edges reaches component ``home``
    (one breadth-first search backwards from a virtual node linked to all of ``home``)."""
    n = len(g.xyz)
    if not n:
        return np.zeros(0, bool)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order

    into = np.flatnonzero(g.component == home)
    src = np.concatenate([np.asarray(g.dst, np.int64), np.full(len(into), n)])
    dst = np.concatenate([np.asarray(g.src, np.int64), into])
    back = coo_matrix((np.ones(len(src)), (src, dst)), shape=(n + 1, n + 1)).tocsr()
    out = np.zeros(n + 1, bool)
    out[breadth_first_order(back, n, directed=True, return_predecessors=False)] = True
    return out[:n]

