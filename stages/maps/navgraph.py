"""A navigation graph from the map alone: standable nodes on the floors, linked by moves.

Bots for Quake II have had their navigation made by a person walking the map
(route and node files). Here it comes from the BSP: the world's faces say
where the floors are, box traces (:mod:`stages.maps.collision`) where a player
fits, and :mod:`stages.maps.navmoves` which moves join two places.

1. **nodes**: points on a ``SPACING_QU`` grid (and one per floor triangle the
   grid misses) on every world triangle whose normal is walkable, turned into
   the origin of a player standing there (nudged off walls, dropped if the box
   does not fit or the place is outside the playable space or in lava or
   slime), duplicates (same grid cell, within ``MERGE_Z_QU`` in height) merged;
2. **edges**: every ordered pair within ``LINK_QU`` horizontally (``JUMP_QU``
   for a jump over a gap from a node at a floor's edge) and at most ``MAX_DROP_QU`` below
   or a jump's apex above, kept when a move works, with its kind and length; climbs along
   ladders, and swims out of water (:mod:`stages.maps.navswim`);
3. **brush entities** (:mod:`stages.maps.brushents`): their floors are floors, the solid ones
   are in the hull's collision, a walk through a door that opens on touch is a ``door``
   edge, and a teleporter links the nodes beside it to the node where it puts the player
   (``teleport``);
4. **components**: strongly connected components (a drop is one-way).

Positions are player origins (the floor is 24 qu lower); ``area`` is the BSP
area of the leaf holding the origin (areas are what doors split a map into).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .brushents import TELEPORTER_MAXS, TELEPORTER_MINS, BrushEntities
from .collision import DIST_EPSILON, PLAYER_MAXS, PLAYER_MINS, Hull, box_trace, point_leaf
from .formats import MASK_SOLID, Contents
from .mesh import Mesh
from .navmoves import (DOOR, DROP, JUMP, JUMP_APEX_QU, LADDER, LEDGE_QU, MAX_DROP_QU,
                       MIN_WALK_NORMAL, STEP_QU, SWIM, TELEPORT, move_kinds, stand_points)
from .navswim import swims

SPACING_QU = 32.0
MERGE_Z_QU = 8.0
LINK_QU = 48.0          # 8 grid neighbours (45.3 qu diagonally)
JUMP_QU = 160.0       # a running jump at RUN_SPEED covers 195 qu before it is back down
NEAR_QU = 32.0          # a spawn or item this close to a node is covered
ITEM_MINS, ITEM_MAXS = np.full(3, -15.0), np.full(3, 15.0)  # droptofloor's box
SPAWN_UP_QU = 9.0       # a player is put in 9 qu above its spawn point (SelectSpawnPoint)
PAD_TOP_QU = -16.0      # a deathmatch spawn point is a teleporter pad: its box tops out here


@dataclass(frozen=True)
class NavGraph:
    """Nodes (player origins) and directed edges of one map."""

    xyz: np.ndarray        # (n, 3) float64
    area: np.ndarray       # (n,) int32
    component: np.ndarray  # (n,) int32, strongly connected, 0 the largest
    src: np.ndarray        # (e,) int32
    dst: np.ndarray        # (e,) int32
    kind: np.ndarray       # (e,) int8 (navmoves.KINDS)
    length: np.ndarray     # (e,) float32, qu


def floor_candidates(mesh: Mesh, spacing: float = SPACING_QU, models=(0,)) -> np.ndarray:
    """Grid points on the walkable triangles of brush ``models`` (0 the world; plus each
    triangle's centroid)."""
    world = np.isin(mesh.model[: len(mesh.triangles)], np.asarray(models, np.int64))
    tri = mesh.triangles[world]
    nz = mesh.normals[tri[:, 0], 2]
    tri = tri[nz >= MIN_WALK_NORMAL]
    v = mesh.vertices[tri].astype(np.float64)  # (t, 3, 3)
    if not len(v):
        return np.zeros((0, 3))
    lo = np.ceil(v[:, :, :2].min(axis=1) / spacing).astype(np.int64)
    hi = np.floor(v[:, :, :2].max(axis=1) / spacing).astype(np.int64)
    nx, ny = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0), np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    count = nx * ny
    owner = np.repeat(np.arange(len(v)), count)
    k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    gx = lo[owner, 0] + k % np.maximum(nx[owner], 1)
    gy = lo[owner, 1] + k // np.maximum(nx[owner], 1)
    p = np.stack([gx, gy], axis=1) * spacing
    a, b, c = v[owner, 0, :2], v[owner, 1, :2], v[owner, 2, :2]

    def cross(o, s, q):
        return (s[:, 0] - o[:, 0]) * (q[:, 1] - o[:, 1]) - (s[:, 1] - o[:, 1]) * (q[:, 0] - o[:, 0])

    w0, w1, w2 = cross(b, c, p), cross(c, a, p), cross(a, b, p)
    area = w0 + w1 + w2
    same_side = ((w0 >= 0) & (w1 >= 0) & (w2 >= 0)) | ((w0 <= 0) & (w1 <= 0) & (w2 <= 0))
    inside = (area != 0) & same_side
    p, owner = p[inside], owner[inside]
    l0, l1 = w0[inside] / area[inside], w1[inside] / area[inside]
    z = l0 * v[owner, 0, 2] + l1 * v[owner, 1, 2] + (1 - l0 - l1) * v[owner, 2, 2]
    grid = np.column_stack([p, z])
    return np.concatenate([grid, v.mean(axis=1)])


def _merge(xyz: np.ndarray, spacing: float) -> np.ndarray:
    """One node per grid cell and height band (the lowest-index candidate)."""
    cell = np.column_stack([np.round(xyz[:, :2] / spacing), np.round(xyz[:, 2] / MERGE_Z_QU)])
    _, first = np.unique(cell.astype(np.int64), axis=0, return_index=True)
    return xyz[np.sort(first)]


def build_navgraph(hull: Hull, mesh: Mesh, spacing: float = SPACING_QU,
                   ents: BrushEntities | None = None) -> NavGraph:
    """The navigation graph of one map (see the module docstring); ``hull`` should hold
    ``ents.solid`` (:func:`stages.maps.brushents.nav_hull`)."""
    models = (0,) if ents is None else (0, *ents.solid.tolist())
    cand = floor_candidates(mesh, spacing, models)
    if ents is not None and len(ents.pad_lo):  # pads' tops: the centre and the 8 around it
        grid = np.array([[dx, dy, 0.0] for dx in (-32, 0, 32) for dy in (-32, 0, 32)])
        top = np.column_stack([(ents.pad_lo[:, :2] + ents.pad_hi[:, :2]) / 2, ents.pad_hi[:, 2]])
        cand = np.concatenate([cand, (top[:, None, :] + grid).reshape(-1, 3)])
    origins, ok = stand_points(hull, cand)
    xyz = _merge(origins[ok], spacing)
    leaf = point_leaf(hull, xyz)
    bad = Contents.LAVA | Contents.SLIME
    keep = (hull.leaf_cluster[leaf] >= 0) & ((hull.leaf_contents[leaf] & bad) == 0)
    xyz, leaf = xyz[keep], leaf[keep]
    src, dst, kind = _link(hull, xyz, spacing)
    if ents is not None:
        kind[_through(xyz[src], xyz[dst], ents.door_lo, ents.door_hi) & (kind != DROP)] = DOOR
        ts, td = _teleports(hull, xyz, ents)
        src, dst = np.concatenate([src, ts]), np.concatenate([dst, td])
        kind = np.concatenate([kind, np.full(len(ts), TELEPORT, np.int8)])
    length = np.linalg.norm(xyz[dst] - xyz[src], axis=1).astype(np.float32)
    comp = _components(len(xyz), src, dst)
    return NavGraph(xyz, hull.leaf_area[leaf].astype(np.int32), comp, src.astype(np.int32),
                    dst.astype(np.int32), kind, length)


def _link(hull: Hull, xyz: np.ndarray, spacing: float):
    tree = cKDTree(xyz[:, :2])
    pairs = tree.query_pairs(JUMP_QU, output_type="ndarray")
    pairs = np.concatenate([pairs, pairs[:, ::-1]])
    a, b = pairs[:, 0], pairs[:, 1]
    dz = xyz[b, 2] - xyz[a, 2]
    flat = np.linalg.norm(xyz[b, :2] - xyz[a, :2], axis=1)
    near = (flat <= LINK_QU) & (dz >= -MAX_DROP_QU) & (dz <= LEDGE_QU)
    # a node at a floor's edge lacks some of its 8 grid neighbours at its height
    same = near & (np.abs(dz) <= spacing)
    edge_node = np.bincount(a[same], minlength=len(xyz)) < 8
    # far: a running jump's arc over a gap (q2ded fails far jumps onto ledges near the top
    # of their reach, so a far jump ends at most where the arc still comes down)
    far = (~near & (flat > LINK_QU) & edge_node[a] & (dz >= -LEDGE_QU)
           & (dz <= JUMP_APEX_QU - 2.0))
    cand = near | far
    a, b, far = a[cand], b[cand], far[cand]
    kinds = move_kinds(hull, xyz[a], xyz[b], try_jump=np.ones(len(a), bool))
    kinds[far & (kinds != JUMP)] = 0  # beyond LINK_QU only a jump counts
    ok = kinds > 0
    la, lb = _ladders(hull, xyz)
    sa, sb = swims(hull, xyz)
    a, b, kinds = (np.concatenate([a[ok], la, sa]), np.concatenate([b[ok], lb, sb]),
                   np.concatenate([kinds[ok], np.full(len(la), LADDER, np.int8),
                                   np.full(len(sa), SWIM, np.int8)]))
    a, first = np.unique(np.column_stack([a, b]), axis=0, return_index=True)
    return a[:, 0], a[:, 1], kinds[first]


def _through(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Whether the player box moving a -> b meets any of the boxes lo..hi (slab test of the
    segment against each box grown by the player's extents)."""
    hit = np.zeros(len(a), bool)
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        for blo, bhi in zip(lo - PLAYER_MAXS, hi - PLAYER_MINS):  # a handful of doors a map
            t0, t1 = (blo - a) / d, (bhi - a) / d
            inside = (a >= blo) & (a <= bhi)  # for an axis the move does not change
            t_in = np.where(d == 0, np.where(inside, -np.inf, np.inf), np.minimum(t0, t1))
            t_out = np.where(d == 0, np.where(inside, np.inf, -np.inf), np.maximum(t0, t1))
            enter, leave = t_in.max(axis=1), t_out.min(axis=1)
            hit |= (enter <= leave) & (enter <= 1.0) & (leave >= 0.0)
    return hit


def _teleports(hull: Hull, xyz: np.ndarray, ents: BrushEntities) -> tuple[np.ndarray, np.ndarray]:
    """Edges from every node whose player box, walked a step on, touches a teleporter's
    trigger to the node nearest where the teleporter puts the player (after the fall)."""
    if not len(ents.teleport_from) or not len(xyz):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    out = standing(hull, ents.teleport_to, pad=False)
    d, land = cKDTree(xyz).query(out)
    src, dst = [], []
    for t in range(len(ents.teleport_from)):
        if d[t] > NEAR_QU:
            continue
        lo = ents.teleport_from[t] + TELEPORTER_MINS - PLAYER_MAXS - [SPACING_QU, SPACING_QU, 0]
        hi = ents.teleport_from[t] + TELEPORTER_MAXS - PLAYER_MINS + [SPACING_QU, SPACING_QU, 0]
        near = np.flatnonzero(((xyz >= lo) & (xyz <= hi)).all(axis=1))
        src.append(near)
        dst.append(np.full(len(near), land[t]))
    if not src:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(src), np.concatenate(dst)


def ladder_boxes(hull: Hull) -> np.ndarray:
    """(k, 2, 3) bounds of the ``CONTENTS_LADDER`` brushes, from their axial sides (qbsp gives
    every brush its six)."""
    ids = np.flatnonzero(hull.brush_contents & Contents.LADDER)
    out = np.zeros((len(ids), 2, 3))
    for k, b in enumerate(ids):  # a few dozen brushes, a few sides each
        planes = hull.side_plane[hull.brush_first[b]:hull.brush_first[b] + hull.brush_count[b]]
        n, d = hull.plane_normal[planes], hull.plane_dist[planes]
        for j in range(3):
            out[k, 1, j] = d[n[:, j] > 0.999].min(initial=np.inf)
            out[k, 0, j] = -(d[n[:, j] < -0.999]).min(initial=np.inf)
    return _merge_touching(out[np.isfinite(out).all(axis=(1, 2))])


def _merge_touching(boxes: np.ndarray) -> np.ndarray:
    """Stacked boxes (footprints overlapping, heights within 1 qu) joined into their bounds: a
    ladder is often built of stacked brushes, and a climb runs the whole of it."""
    boxes = boxes.copy()
    group = np.arange(len(boxes))
    for _ in range(len(boxes)):  # a few dozen boxes: join until nothing changes
        lo, hi = boxes[:, 0], boxes[:, 1]
        # stacked: the footprints overlap, the heights meet (side by side pieces stay apart)
        a, b = lo[:, None], hi[:, None]
        flat = ((a[..., :2] < hi[None, :, :2]) & (b[..., :2] > lo[None, :, :2])).all(axis=2)
        touch = flat & (a[..., 2] <= hi[None, :, 2] + 1.0) & (b[..., 2] >= lo[None, :, 2] - 1.0)
        new = np.array([group[touch[i]].min() for i in range(len(boxes))])
        if np.array_equal(new, group):
            break
        group = new
        for g in np.unique(group):
            m = group == g
            boxes[m, 0], boxes[m, 1] = boxes[m, 0].min(axis=0), boxes[m, 1].max(axis=0)
    _, first = np.unique(group, return_index=True)
    return boxes[np.sort(first)]


def _ladders(hull: Hull, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Climbs: from a node beside a ladder, onto it, along it, off it onto a node at the other
    end (more than a step higher or lower), each leg checked by box traces."""
    boxes = ladder_boxes(hull)
    src, dst = [], []
    for lo, hi in boxes:
        gap = np.maximum(np.maximum(lo[:2] - xyz[:, :2], xyz[:, :2] - hi[:2]), 0.0)
        near = np.flatnonzero((np.hypot(gap[:, 0], gap[:, 1]) <= _REACH)
                              & (xyz[:, 2] >= lo[2] - 48) & (xyz[:, 2] <= hi[2] + 72))
        if len(near) < 2:
            continue
        i, j = np.meshgrid(near, near, indexing="ij")
        i, j = i.ravel(), j.ravel()
        # a climb goes up (or down) at one spot: its ends lie within a ladder's reach of it
        keep = ((np.abs(xyz[j, 2] - xyz[i, 2]) > STEP_QU)
                & (np.hypot(*(xyz[j, :2] - xyz[i, :2]).T) <= 2 * _REACH))
        i, j = i[keep], j[keep]
        # the spot touching one of the ladder's four sides nearest the start node, else
        # nearest the end node (a pole one climbs round, a balcony beside it)
        ok = np.zeros(len(i), bool)
        for near_end, (axis, out) in itertools.product((i, j), _SIDES):
            todo = np.flatnonzero(~ok)
            if not len(todo):
                break
            touch, fits = _side(lo, hi, xyz[i[todo]], xyz[j[todo]], xyz[near_end[todo], :2],
                                axis, out)
            ok[todo] = fits & _climb(hull, xyz[i[todo]], xyz[j[todo]], touch)
        src.append(i[ok])
        dst.append(j[ok])
    if not src:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(src), np.concatenate(dst)


_SIDES = ((0, -1), (0, 1), (1, -1), (1, 1))  # a ladder box's sides: axis, outward sign
_REACH = -PLAYER_MINS[0] + 24.0  # the box touches a ladder from this far, plus a step


def _side(lo, hi, a: np.ndarray, b: np.ndarray, near: np.ndarray, axis: int, out: int
          ) -> tuple[np.ndarray, np.ndarray]:
    """The spot touching the ladder box (``lo``, ``hi``) on one side (``axis``, ``out``)
    nearest ``near`` ((n, 2)), and whether climbs ``a`` -> ``b`` may start there: pmove climbs
    only while the player faces the ladder (a 1-qu trace ahead meets it), and a climber heads
    for b, so going up b must lie beyond this side, and b within reach of the spot."""
    touch = np.clip(near, lo[:2] - 16.5, hi[:2] + 16.5)
    touch[:, axis] = hi[axis] + 16.5 if out > 0 else lo[axis] - 16.5
    faces = (b[:, axis] - touch[:, axis]) * out < -8.0
    up = b[:, 2] > a[:, 2]
    close = np.hypot(*(b[:, :2] - touch).T) <= _REACH + 8.0
    return touch, (faces | ~up) & close


def climb_spot(hull: Hull, box: np.ndarray, a, b) -> np.ndarray | None:
    """Where the graph's climb ``a`` -> ``b`` on the ladder ``box`` ((2, 3): lo, hi) starts:
    the first touching spot, in the order the graph tries them (the sides nearest ``a``,
    then nearest ``b``), from which its box traces go (:func:`_ladders`); None if none does.
    A client climbing from the side nearest ``a`` instead met what the graph had gone round:
    on city the floor at 304 overhangs the landing at 176 on one side of each pole, and the
    climbs up from that landing stopped under it."""
    a, b = np.asarray(a, float).reshape(1, 3), np.asarray(b, float).reshape(1, 3)
    lo, hi = box
    for near, (axis, out) in itertools.product((a, b), _SIDES):
        touch, fits = _side(lo, hi, a, b, near[:, :2], axis, out)
        if fits[0] and _climb(hull, a, b, touch)[0]:
            return touch[0]
    return None


def _climb(hull: Hull, a: np.ndarray, b: np.ndarray, touch: np.ndarray) -> np.ndarray:
    """Each climb a -> b works: walk at a's height to ``touch`` (a spot touching the ladder),
    climb to just above b (or a step above, for a lip), move across over b (the player keeps
    climbing while it moves off) and down onto it."""
    t1 = box_trace(hull, a, np.column_stack([touch, a[:, 2]]))
    onto = np.hypot(*(t1.endpos[:, :2] - touch).T) <= 2.0
    at = np.column_stack([t1.endpos[:, :2], a[:, 2]])
    ok = np.zeros(len(a), bool)
    for above in (1.0, STEP_QU / 2, STEP_QU):  # the lowest that clears the lip (and any lintel)
        top = np.column_stack([at[:, :2], np.maximum(b[:, 2], a[:, 2]) + above])
        t2 = box_trace(hull, at, top)
        over = np.column_stack([b[:, :2], t2.endpos[:, 2]])
        t3 = box_trace(hull, t2.endpos, over)
        t4 = box_trace(hull, over, b - [0.0, 0.0, 4.0])
        landed = (t4.fraction < 1.0) & (t4.normal[:, 2] >= MIN_WALK_NORMAL)
        ok |= (onto & ~t2.startsolid & (t2.endpos[:, 2] >= b[:, 2] + 1.0) & (t3.fraction == 1.0)
               & landed & (np.abs(t4.endpos[:, 2] - b[:, 2]) <= 4.0))
    return ok


def _components(n: int, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Strongly connected components numbered by size, 0 the largest."""
    if n == 0:
        return np.zeros(0, np.int32)
    g = coo_matrix((np.ones(len(src)), (src, dst)), shape=(n, n)).tocsr()
    _, labels = connected_components(g, directed=True, connection="strong")
    sizes = np.bincount(labels)
    rank = np.empty(len(sizes), np.int64)
    rank[np.lexsort((np.arange(len(sizes)), -sizes))] = np.arange(len(sizes))
    return rank[labels].astype(np.int32)


def standing(hull: Hull, xyz: np.ndarray, item: bool = False, pad: bool = True) -> np.ndarray:
    """Where a spawned player or a dropped item comes to rest, as the origin of a player
    standing there.

    A player is put in ``SPAWN_UP_QU`` above the spawn point and falls; in deathmatch the
    spawn point is a ``misc_teleporter_dest`` pad, a box up to ``PAD_TOP_QU`` around its
    origin, so the player rests on the pad (``pad``) unless the floor is higher (checked
    against q2ded: 8.125 qu above the spawn point, the server snapping to 1/8 qu).
    An item falls from its origin with its own box onto ``MASK_SOLID`` (droptofloor)."""
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    if item:
        t = box_trace(hull, xyz, xyz - [0, 0, 128], ITEM_MINS, ITEM_MAXS, mask=int(MASK_SOLID))
        return t.endpos + [0.0, 0.0, ITEM_MINS[2] - PLAYER_MINS[2]]
    t = box_trace(hull, xyz + [0, 0, SPAWN_UP_QU], xyz - [0, 0, MAX_DROP_QU])
    out = t.endpos.copy()
    if pad:
        on_pad = xyz[:, 2] + PAD_TOP_QU - PLAYER_MINS[2] + DIST_EPSILON
        out[:, 2] = np.maximum(out[:, 2], on_pad)
    return out


def coverage(graph: NavGraph, places: np.ndarray, home: int | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(distance to the nearest node, that node's component, that node) for each place;
    with ``home``, the nearest node of that component instead (-1 where there is none)."""
    none = np.full(len(places), np.inf), np.full(len(places), -1), np.full(len(places), -1)
    if not len(graph.xyz) or not len(places):
        return none
    pick = np.arange(len(graph.xyz)) if home is None else np.flatnonzero(graph.component == home)
    if not len(pick):
        return none
    d, i = cKDTree(graph.xyz[pick]).query(places)
    return d, graph.component[pick[i]], pick[i]


def home_component(graph: NavGraph, spawns: np.ndarray) -> int:
    """The component holding most spawns' nearest nodes (ties: the larger one)."""
    d, comp, _ = coverage(graph, spawns)
    comp = comp[d <= NEAR_QU]
    return int(np.bincount(comp).argmax()) if len(comp) else 0
