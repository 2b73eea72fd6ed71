"""Box traces through a map's brushes, with Quake II's collision semantics.

The server moves a player by sweeping its box (``PLAYER_MINS``..``PLAYER_MAXS``)
through the world's brushes (``CM_BoxTrace`` in the engine's collision code):
the BSP tree routes the swept box to the leafs it may touch, and each leaf's
brushes (convex sets of planes) are clipped against the sweep, the box pushed
out by its extents along each plane's normal. The result is the share of the
move made before the first hit (``fraction``, backed off by ``DIST_EPSILON``
from the surface), the point reached, the plane hit, and whether the start or
the whole move lay inside a brush. A trace whose start equals its end is a
position test (is the box inside anything here?).

This is our own implementation of those semantics, compiled with numba and
run over arrays of traces (one box and contents mask per call). It computes in
float64 where the engine uses float32, so a result may differ from the
server's by a fraction of a unit near a surface, never by more.
``load_hull`` checks every index the compiled code follows (planes, children,
leaf brushes, brush sides) and that the tree is stored parent before child, as
qbsp writes it, so a malformed map is a :class:`MapError` and never a crash
or an endless walk.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numba
import numpy as np

from ..demo import jitcache  # noqa: F401  (first: numba's cache folder)
from .bsp import Bsp
from .formats import MASK_PLAYERSOLID, Lump

PLAYER_MINS = np.array([-16.0, -16.0, -24.0])
PLAYER_MAXS = np.array([16.0, 16.0, 32.0])
DIST_EPSILON = 0.03125  # 1/32 qu: how far a trace stops short of the surface it hits
MAX_POSITION_LEAFS = 1024  # the engine tests at most this many leafs per position test


@dataclass(frozen=True)
class Hull:
    """The collision lumps of one map as flat arrays (indices checked by :func:`load_hull`)."""

    plane_normal: np.ndarray   # (P, 3) float64
    plane_dist: np.ndarray     # (P,) float64
    plane_type: np.ndarray     # (P,) int32: 0-2 axial (x, y, z), else any
    node_plane: np.ndarray     # (N,) int32
    node_children: np.ndarray  # (N, 2) int32: >= 0 a node, < 0 the leaf -1 - c
    leaf_contents: np.ndarray  # (L,) int32
    leaf_cluster: np.ndarray   # (L,) int32: -1 outside the playable space (or solid)
    leaf_area: np.ndarray      # (L,) int32
    leaf_first: np.ndarray     # (L,) int32 into leafbrushes
    leaf_count: np.ndarray     # (L,) int32
    leafbrushes: np.ndarray    # (LB,) int32 brush indices
    brush_first: np.ndarray    # (B,) int32 into side_plane
    brush_count: np.ndarray    # (B,) int32
    brush_contents: np.ndarray  # (B,) int32
    side_plane: np.ndarray     # (S,) int32
    headnode: int = 0          # of the world model
    mins: tuple = (-4096.0,) * 3  # the model's bounds
    maxs: tuple = (4096.0,) * 3
    # solid brush entities (doors, walls: the BSP's submodels) traced with the world, each
    # moved by its origin as the game places it at spawn (see :func:`with_models`)
    sub_head: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    sub_origin: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sub_lo: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # world bounds
    sub_hi: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    # solid point entities' boxes (SOLID_BBOX: the teleporter pads of deathmatch spawns)
    box_lo: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    box_hi: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def kernel_args(self) -> tuple:
        return (self.plane_normal, self.plane_dist, self.plane_type, self.node_plane,
                self.node_children, self.leaf_contents, self.leaf_first, self.leaf_count,
                self.leafbrushes, self.brush_first, self.brush_count, self.brush_contents,
                self.side_plane, self.sub_head, self.sub_origin, self.sub_lo, self.sub_hi,
                self.box_lo, self.box_hi)


@dataclass(frozen=True)
class Trace:
    """Results of ``n`` traces, as the engine's ``trace_t`` fields."""

    fraction: np.ndarray    # (n,) share of the move made, 0..1
    endpos: np.ndarray      # (n, 3)
    normal: np.ndarray      # (n, 3) of the plane hit (zero when nothing was hit)
    startsolid: np.ndarray  # (n,) bool: the start lay inside a brush
    allsolid: np.ndarray    # (n,) bool: the whole move did
    contents: np.ndarray    # (n,) int32 of the brush hit


def _check(bsp: Bsp, lump: Lump, index: np.ndarray, bad: np.ndarray, what: str) -> None:
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise bsp.error(bsp.offset_of(lump, i), f"{lump.name} record {i}: {what} out of range "
                                                 f"({int(index[i])})")


def load_hull(bsp: Bsp, model: int = 0) -> Hull:
    """The collision arrays of ``bsp`` for brush model ``model`` (0: the world).

    Raises :class:`MapError` (at the record's byte) on any index the traces would follow
    outside its lump, and on a child stored before its parent node.
    """
    planes, nodes, leafs = (bsp.records(x) for x in (Lump.PLANES, Lump.NODES, Lump.LEAFS))
    lb, brushes, sides = (bsp.records(x) for x in (Lump.LEAFBRUSHES, Lump.BRUSHES, Lump.BRUSHSIDES))
    models = bsp.records(Lump.MODELS)
    if model >= len(models) or not len(nodes) or not len(leafs) or not len(planes):
        raise bsp.error(bsp.lumps[Lump.NODES][0], "map has no BSP tree (nodes, leafs, planes)")
    head = int(models[model]["headnode"])
    if not 0 <= head < len(nodes):
        raise bsp.error(bsp.offset_of(Lump.MODELS, model), f"headnode {head} out of range")
    children = nodes["children"].astype(np.int32)
    idx = np.arange(len(nodes))[:, None]
    _check(bsp, Lump.NODES, nodes["planenum"], (nodes["planenum"] < 0)
           | (nodes["planenum"] >= len(planes)), "plane")
    bad = np.where(children >= 0, (children <= idx) | (children >= len(nodes)),
                   -1 - children >= len(leafs)).any(axis=1)
    _check(bsp, Lump.NODES, children.max(axis=1), bad, "child (or one stored before its parent)")
    first = leafs["firstleafbrush"].astype(np.int64)
    count = leafs["numleafbrushes"].astype(np.int64)
    _check(bsp, Lump.LEAFS, first, first + count > len(lb), "leaf brushes")
    _check(bsp, Lump.LEAFBRUSHES, lb, lb >= len(brushes), "brush")
    bfirst, bcount = brushes["firstside"].astype(np.int64), brushes["numsides"].astype(np.int64)
    _check(bsp, Lump.BRUSHES, bfirst, (bfirst < 0) | (bcount < 0) | (bfirst + bcount > len(sides)),
           "brush sides")
    _check(bsp, Lump.BRUSHSIDES, sides["planenum"], sides["planenum"] >= len(planes), "plane")
    i32 = np.int32
    # an axial plane's type is its axis, an index the kernels read without a bounds check:
    # any other value (3-5 in real maps, anything in a damaged one) is a general plane
    ptype = planes["type"].astype(np.int64)
    ptype = np.where((ptype >= 0) & (ptype < 3), ptype, 3).astype(i32)
    return Hull(planes["normal"].astype(np.float64), planes["dist"].astype(np.float64),
                ptype, nodes["planenum"].astype(i32),
                np.ascontiguousarray(children), leafs["contents"].astype(i32),
                leafs["cluster"].astype(i32), leafs["area"].astype(i32), first.astype(i32),
                count.astype(i32), lb.astype(i32), bfirst.astype(i32), bcount.astype(i32),
                brushes["contents"].astype(i32), sides["planenum"].astype(i32), head,
                tuple(float(v) for v in models[model]["mins"]),
                tuple(float(v) for v in models[model]["maxs"]))


def with_boxes(hull: Hull, lo: np.ndarray, hi: np.ndarray) -> Hull:
    """``hull`` with solid axis-aligned boxes ``lo``..``hi`` ((m, 3) world bounds)."""
    return replace(hull, box_lo=np.asarray(lo, np.float64).reshape(-1, 3),
                   box_hi=np.asarray(hi, np.float64).reshape(-1, 3))


def with_models(hull: Hull, bsp: Bsp, models: np.ndarray, origins: np.ndarray) -> Hull:
    """``hull`` with brush models ``models`` (indices into the models lump, > 0) solid at
    ``origins``, as the server clips a move against the world and then each solid entity
    (SV_ClipMoveToEntities; angles are left out: every door here starts closed, unturned)."""
    recs = bsp.records(Lump.MODELS)
    models = np.asarray(models, np.int64).reshape(-1)
    bad = (models <= 0) | (models >= len(recs))
    if bad.any():
        raise bsp.error(bsp.lumps[Lump.MODELS][0], f"no brush model {int(models[bad][0])}")
    head = recs["headnode"][models].astype(np.int64)
    if ((head < 0) | (head >= len(hull.node_plane))).any():
        i = int(models[(head < 0) | (head >= len(hull.node_plane))][0])
        raise bsp.error(bsp.offset_of(Lump.MODELS, i), f"headnode of model {i} out of range")
    org = np.asarray(origins, np.float64).reshape(-1, 3)
    return replace(hull, sub_head=head.astype(np.int32), sub_origin=org,
                   sub_lo=recs["mins"][models].astype(np.float64) + org,
                   sub_hi=recs["maxs"][models].astype(np.float64) + org)


# ----------------------------------------------------------------------------- kernels
# res (one trace's state): fraction, normal x y z, startsolid, allsolid, contents

@numba.njit(cache=True)
def _clip_brush(b, mins, maxs, p1, p2, ispoint, pn, pd, bfirst, bcount, bcontents, splane, res):
    """Clip the sweep p1 -> p2 against brush ``b``: the latest side entered before the
    first side left is the one hit (CM_ClipBoxToBrush's rule)."""
    n = bcount[b]
    if n == 0:
        return
    enter, leave, clip = -1.0, 1.0, -1
    getout, startout = False, False
    for s in range(bfirst[b], bfirst[b] + n):
        p = splane[s]
        dist = pd[p]
        if not ispoint:  # push the plane out by the box corner that touches it first
            for j in range(3):
                dist -= pn[p, j] * (maxs[j] if pn[p, j] < 0 else mins[j])
        d1 = pn[p, 0] * p1[0] + pn[p, 1] * p1[1] + pn[p, 2] * p1[2] - dist
        d2 = pn[p, 0] * p2[0] + pn[p, 1] * p2[1] + pn[p, 2] * p2[2] - dist
        if d2 > 0:
            getout = True
        if d1 > 0:
            startout = True
        if d1 > 0 and d2 >= d1:
            return  # wholly in front of this side: never touches the brush
        if d1 <= 0 and d2 <= 0:
            continue
        if d1 > d2:
            f = (d1 - DIST_EPSILON) / (d1 - d2)
            if f > enter:
                enter, clip = f, p
        else:
            f = (d1 + DIST_EPSILON) / (d1 - d2)
            if f < leave:
                leave = f
    if not startout:
        res[4] = 1.0
        if not getout:
            res[5] = 1.0
        return
    if enter < leave and enter > -1.0 and enter < res[0] and clip >= 0:
        res[0] = max(enter, 0.0)
        res[1], res[2], res[3] = pn[clip, 0], pn[clip, 1], pn[clip, 2]
        res[6] = bcontents[b]


@numba.njit(cache=True)
def _box_inside(b, mins, maxs, p1, pn, pd, bfirst, bcount, splane):
    """The box at p1 overlaps brush ``b`` (behind every pushed-out side)."""
    n = bcount[b]
    if n == 0:
        return False
    for s in range(bfirst[b], bfirst[b] + n):
        p = splane[s]
        dist = pd[p]
        for j in range(3):
            dist -= pn[p, j] * (maxs[j] if pn[p, j] < 0 else mins[j])
        if pn[p, 0] * p1[0] + pn[p, 1] * p1[1] + pn[p, 2] * p1[2] - dist > 0:
            return False
    return True


@numba.njit(cache=True)
def _trace_one(p1, p2, mins, maxs, mask, head, pn, pd, ptype, nplane, nchild, lcontents, lfirst,
               lcount, lbrush, bfirst, bcount, bcontents, splane, seen, stamp, stack, nums, res):
    """One box trace into ``res``; ``seen[b] == stamp`` marks brushes already clipped."""
    res[:] = 0.0
    res[0] = 1.0
    ispoint = True
    ext = np.zeros(3)
    for j in range(3):
        ext[j] = max(-mins[j], maxs[j])
        if mins[j] != 0.0 or maxs[j] != 0.0:
            ispoint = False
    if p1[0] == p2[0] and p1[1] == p2[1] and p1[2] == p2[2]:  # position test
        lo = p1 + mins - 1.0
        hi = p1 + maxs + 1.0
        top, leafs = 0, 0
        nums[0] = head
        top = 1
        while top > 0 and leafs < MAX_POSITION_LEAFS and res[5] == 0.0:
            top -= 1
            num = nums[top]
            while num >= 0:
                p = nplane[num]
                t = ptype[p]
                if t < 3:
                    side = 1 if pd[p] <= lo[t] else (2 if pd[p] >= hi[t] else 3)
                else:
                    far, near = 0.0, 0.0
                    for j in range(3):
                        if pn[p, j] >= 0:
                            far += pn[p, j] * hi[j]
                            near += pn[p, j] * lo[j]
                        else:
                            far += pn[p, j] * lo[j]
                            near += pn[p, j] * hi[j]
                    side = (1 if far >= pd[p] else 0) | (2 if near < pd[p] else 0)
                if side == 1:
                    num = nchild[num, 0]
                elif side == 2:
                    num = nchild[num, 1]
                else:
                    nums[top] = nchild[num, 1]
                    top += 1
                    num = nchild[num, 0]
            leaf = -1 - num
            leafs += 1
            if not (lcontents[leaf] & mask):
                continue
            for k in range(lfirst[leaf], lfirst[leaf] + lcount[leaf]):
                b = lbrush[k]
                if seen[b] == stamp:
                    continue
                seen[b] = stamp
                if bcontents[b] & mask and _box_inside(b, mins, maxs, p1, pn, pd, bfirst, bcount,
                                                       splane):
                    res[0], res[4], res[5], res[6] = 0.0, 1.0, 1.0, bcontents[b]
                    break
        return
    # the sweep: a depth-first walk of the tree, the near side of each split first
    nums[0] = head
    stack[0, 0], stack[0, 1] = 0.0, 1.0
    stack[0, 2:5] = p1
    stack[0, 5:8] = p2
    top = 1
    while top > 0:
        top -= 1
        num = nums[top]
        f1, f2 = stack[top, 0], stack[top, 1]
        a = stack[top, 2:5].copy()
        z = stack[top, 5:8].copy()
        if res[0] <= f1:
            continue  # already hit something nearer
        if num < 0:
            leaf = -1 - num
            if not (lcontents[leaf] & mask):
                continue
            for k in range(lfirst[leaf], lfirst[leaf] + lcount[leaf]):
                b = lbrush[k]
                if seen[b] == stamp:
                    continue
                seen[b] = stamp
                if bcontents[b] & mask:
                    _clip_brush(b, mins, maxs, p1, p2, ispoint, pn, pd, bfirst, bcount,
                                bcontents, splane, res)
                    if res[0] == 0.0:
                        break
            continue
        p = nplane[num]
        t = ptype[p]
        if t < 3:
            t1, t2, offset = a[t] - pd[p], z[t] - pd[p], ext[t]
        else:
            t1 = pn[p, 0] * a[0] + pn[p, 1] * a[1] + pn[p, 2] * a[2] - pd[p]
            t2 = pn[p, 0] * z[0] + pn[p, 1] * z[1] + pn[p, 2] * z[2] - pd[p]
            offset = 0.0 if ispoint else (abs(ext[0] * pn[p, 0]) + abs(ext[1] * pn[p, 1])
                                          + abs(ext[2] * pn[p, 2]))
        if t1 >= offset and t2 >= offset:
            nums[top] = nchild[num, 0]
            top += 1  # the same segment, one level down
            continue
        if t1 < -offset and t2 < -offset:
            nums[top] = nchild[num, 1]
            top += 1
            continue
        if t1 < t2:
            idist = 1.0 / (t1 - t2)
            side = 1
            frac2 = (t1 + offset + DIST_EPSILON) * idist
            frac = (t1 - offset + DIST_EPSILON) * idist
        elif t1 > t2:
            idist = 1.0 / (t1 - t2)
            side = 0
            frac2 = (t1 - offset - DIST_EPSILON) * idist
            frac = (t1 + offset + DIST_EPSILON) * idist
        else:
            side, frac, frac2 = 0, 1.0, 0.0
        frac = min(max(frac, 0.0), 1.0)
        frac2 = min(max(frac2, 0.0), 1.0)
        # far part first on the stack, so the near part is walked first
        nums[top] = nchild[num, side ^ 1]
        stack[top, 0], stack[top, 1] = f1 + (f2 - f1) * frac2, f2
        stack[top, 2:5] = a + frac2 * (z - a)
        stack[top, 5:8] = z
        top += 1
        nums[top] = nchild[num, side]
        stack[top, 0], stack[top, 1] = f1, f1 + (f2 - f1) * frac
        stack[top, 2:5] = a
        stack[top, 5:8] = a + frac * (z - a)
        top += 1


@numba.njit(cache=True)
def _clip_aabb(lo, hi, mins, maxs, p1, p2, res):
    """Clip the sweep against the solid box lo..hi as against a six-sided brush (the engine
    clips a SOLID_BBOX entity through a box-shaped temporary hull, CM_HeadnodeForBox)."""
    enter, leave, clip, sign = -1.0, 1.0, -1, 0.0
    getout, startout = False, False
    for s in range(6):
        j, up = s // 2, s % 2 == 0
        if up:  # normal +e_j at hi[j], pushed out by the box's mins
            dist = hi[j] - mins[j]
            d1, d2 = p1[j] - dist, p2[j] - dist
        else:   # normal -e_j at lo[j], pushed out by its maxs
            dist = -lo[j] + maxs[j]
            d1, d2 = -p1[j] - dist, -p2[j] - dist
        if d2 > 0:
            getout = True
        if d1 > 0:
            startout = True
        if d1 > 0 and d2 >= d1:
            return
        if d1 <= 0 and d2 <= 0:
            continue
        if d1 > d2:
            f = (d1 - DIST_EPSILON) / (d1 - d2)
            if f > enter:
                enter, clip, sign = f, j, 1.0 if up else -1.0
        else:
            f = (d1 + DIST_EPSILON) / (d1 - d2)
            if f < leave:
                leave = f
    if not startout:
        res[4] = 1.0
        if not getout:
            res[5] = 1.0
        return
    if enter < leave and enter > -1.0 and enter < res[0] and clip >= 0:
        res[0] = max(enter, 0.0)
        res[1], res[2], res[3] = 0.0, 0.0, 0.0
        res[1 + clip] = sign
        res[6] = 1.0  # CONTENTS_SOLID


@numba.njit(cache=True)
def _trace_all(p1, p2, mins, maxs, mask, head, pn, pd, ptype, nplane, nchild, lcontents, lfirst,
               lcount, lbrush, bfirst, bcount, bcontents, splane, shead, sorg, slo, shi, blo, bhi,
               seen, stamp, stack, nums, res):
    """The world's trace, then each solid submodel's whose bounds the swept box meets (in
    the model's frame: start and end less its origin), then each solid box's; the nearest
    hit wins, and starting (or staying) inside any of them is startsolid (allsolid)."""
    _trace_one(p1, p2, mins, maxs, mask, head, pn, pd, ptype, nplane, nchild, lcontents, lfirst,
               lcount, lbrush, bfirst, bcount, bcontents, splane, seen, stamp, stack, nums, res)
    for k in range(blo.shape[0]):
        meets = True
        for j in range(3):
            if (max(p1[j], p2[j]) + maxs[j] + 1.0 < blo[k, j]
                    or min(p1[j], p2[j]) + mins[j] - 1.0 > bhi[k, j]):
                meets = False
        if meets:
            _clip_aabb(blo[k], bhi[k], mins, maxs, p1, p2, res)
    if shead.shape[0] == 0:
        return
    tmp = np.empty(7)
    q1, q2 = np.empty(3), np.empty(3)
    for k in range(shead.shape[0]):
        meets = True
        for j in range(3):
            lo = min(p1[j], p2[j]) + mins[j] - 1.0
            hi = max(p1[j], p2[j]) + maxs[j] + 1.0
            if hi < slo[k, j] or lo > shi[k, j]:
                meets = False
        if not meets:
            continue
        for j in range(3):
            q1[j] = p1[j] - sorg[k, j]
            q2[j] = p2[j] - sorg[k, j]
        _trace_one(q1, q2, mins, maxs, mask, shead[k], pn, pd, ptype, nplane, nchild, lcontents,
                   lfirst, lcount, lbrush, bfirst, bcount, bcontents, splane, seen, stamp, stack,
                   nums, tmp)
        if tmp[0] < res[0]:
            res[0:4] = tmp[0:4]
            res[6] = tmp[6]
        res[4] = max(res[4], tmp[4])
        res[5] = max(res[5], tmp[5])


@numba.njit(cache=True)
def _trace_many(starts, ends, mins, maxs, mask, head, pn, pd, ptype, nplane, nchild, lcontents,
                lfirst, lcount, lbrush, bfirst, bcount, bcontents, splane, shead, sorg, slo, shi,
                blo, bhi, out):
    n = starts.shape[0]
    seen = np.full(bcount.shape[0], -1, np.int64)
    depth = 2 * nchild.shape[0] + 2  # children after parents: no path is longer than N
    stack = np.empty((depth, 8))
    nums = np.empty(max(depth, MAX_POSITION_LEAFS + 2), np.int64)
    res = np.empty(7)
    for i in range(n):
        _trace_all(starts[i], ends[i], mins, maxs, mask, head, pn, pd, ptype, nplane, nchild,
                   lcontents, lfirst, lcount, lbrush, bfirst, bcount, bcontents, splane, shead,
                   sorg, slo, shi, blo, bhi, seen, i, stack, nums, res)
        out[i, :7] = res
        f = res[0]
        for j in range(3):
            a, z = starts[i, j], ends[i, j]
            out[i, 7 + j] = z if f == 1.0 else a + f * (z - a)


@numba.njit(cache=True)
def _point_leaf(points, nplane, nchild, pn, pd, ptype, head, out):
    for i in range(points.shape[0]):
        num = head
        while num >= 0:
            p = nplane[num]
            t = ptype[p]
            if t < 3:
                d = points[i, t] - pd[p]
            else:
                d = (pn[p, 0] * points[i, 0] + pn[p, 1] * points[i, 1]
                     + pn[p, 2] * points[i, 2] - pd[p])
            num = nchild[num, 1] if d < 0 else nchild[num, 0]
        out[i] = -1 - num


# ----------------------------------------------------------------------------- API

def _points(a, n: int | None = None) -> np.ndarray:
    a = np.asarray(a, np.float64)
    a = a.reshape(1, 3) if a.ndim == 1 else a
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"points must be (n, 3), got {a.shape}")
    return np.ascontiguousarray(np.broadcast_to(a, (n, 3)) if n is not None else a)


def box_trace(hull: Hull, start, end, mins=PLAYER_MINS, maxs=PLAYER_MAXS,
              mask: int = MASK_PLAYERSOLID) -> Trace:
    """Sweep the box ``mins``..``maxs`` from each ``start`` to its ``end`` ((n, 3) or (3,),
    broadcast), stopping at brushes whose contents meet ``mask``.

    Non-finite coordinates give ``fraction`` NaN-free nonsense but never a crash; callers pass
    places inside the map's +-4096 box.
    """
    s, e = np.asarray(start, np.float64), np.asarray(end, np.float64)
    n = max(s.reshape(-1, 3).shape[0], e.reshape(-1, 3).shape[0])
    s, e = _points(s, n), _points(e, n)
    out = np.empty((n, 10))
    _trace_many(s, e, np.asarray(mins, np.float64), np.asarray(maxs, np.float64), int(mask),
                hull.headnode, *hull.kernel_args(), out)
    return Trace(out[:, 0].copy(), out[:, 7:10].copy(), out[:, 1:4].copy(), out[:, 4] > 0,
                 out[:, 5] > 0, out[:, 6].astype(np.int32))


def point_leaf(hull: Hull, points) -> np.ndarray:
    """The leaf holding each point (``CM_PointLeafnum``): its contents, cluster and area."""
    p = _points(points)
    out = np.empty(len(p), np.int64)
    _point_leaf(p, hull.node_plane, hull.node_children, hull.plane_normal, hull.plane_dist,
                hull.plane_type, hull.headnode, out)
    return out
