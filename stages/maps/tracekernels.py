"""The compiled box traces (numba): a walk of the BSP tree to the leafs a swept box may
touch, and the clip of the sweep against each convex set of planes it meets.

``res``, one trace's state, is (fraction, normal x y z, startsolid, allsolid, contents). One
slab loop, :func:`clip_sides`, clips a sweep against a brush's sides and against a solid
box's six planes alike, and one, :func:`inside_sides`, tests a position against either. Every
index followed here was checked by :func:`stages.maps.hull.load_hull`.
"""

from __future__ import annotations

import numba
import numpy as np

from ..demo import jitcache  # noqa: F401  (first: numba's cache folder)

DIST_EPSILON = 0.03125  # 1/32 qu: how far a trace stops short of the surface it hits
MAX_POSITION_LEAFS = 1024  # the engine tests at most this many leafs per position test
# a SOLID_BBOX entity's box brush has CONTENTS_MONSTER (CM_InitBoxHull): a trace whose mask
# lacks it (MASK_SOLID, an item's droptofloor) passes through the box
BOX_CONTENTS = 0x2000000


@numba.njit(cache=True)
def clip_sides(pn, pd, sides, mins, maxs, p1, p2, ispoint, contents, res):
    """Clip the sweep p1 -> p2 against the convex set of planes ``pn[sides]``, ``pd[sides]``
    (a brush's sides, or a box's six), each pushed out by the box corner that touches it
    first: the latest side entered before the first side left is the one hit
    (CM_ClipBoxToBrush's rule); starting behind every side is startsolid, staying there
    allsolid."""
    if sides.shape[0] == 0:
        return
    enter, leave, clip = -1.0, 1.0, -1
    getout, startout = False, False
    for s in range(sides.shape[0]):
        p = sides[s]
        dist = pd[p]
        if not ispoint:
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
        res[6] = contents


@numba.njit(cache=True)
def inside_sides(pn, pd, sides, mins, maxs, p1):
    """The box at p1 overlaps the convex set of planes ``pn[sides]``, ``pd[sides]`` (behind
    every pushed-out side): a position test (CM_TestBoxInBrush)."""
    if sides.shape[0] == 0:
        return False
    for s in range(sides.shape[0]):
        p = sides[s]
        dist = pd[p]
        for j in range(3):
            dist -= pn[p, j] * (maxs[j] if pn[p, j] < 0 else mins[j])
        if pn[p, 0] * p1[0] + pn[p, 1] * p1[1] + pn[p, 2] * p1[2] - dist > 0:
            return False
    return True


@numba.njit(cache=True)
def leaf_brushes(leaf, position, mask, pn, pd, lcontents, lfirst, lcount, lbrush, bfirst, bcount,
                 bcontents, splane, mins, maxs, p1, p2, ispoint, seen, stamp, res):
    """Test the box at p1 (``position``) or clip the sweep p1 -> p2 against each brush of
    ``leaf`` in ``mask`` not yet met this trace (``seen[b] == stamp``), stopping at the first
    that starts it solid (position) or stops it at its start (sweep)."""
    if not (lcontents[leaf] & mask):
        return
    for k in range(lfirst[leaf], lfirst[leaf] + lcount[leaf]):
        b = lbrush[k]
        if seen[b] == stamp:
            continue
        seen[b] = stamp
        if not (bcontents[b] & mask):
            continue
        sides = splane[bfirst[b]:bfirst[b] + bcount[b]]
        if position:
            if inside_sides(pn, pd, sides, mins, maxs, p1):
                res[0], res[4], res[5], res[6] = 0.0, 1.0, 1.0, bcontents[b]
                return
        else:
            clip_sides(pn, pd, sides, mins, maxs, p1, p2, ispoint, bcontents[b], res)
            if res[0] == 0.0:
                return


@numba.njit(cache=True)
def trace_one(p1, p2, mins, maxs, mask, head, pn, pd, ptype, nplane, nchild, lcontents, lfirst,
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
            leafs += 1
            leaf_brushes(-1 - num, True, mask, pn, pd, lcontents, lfirst, lcount, lbrush, bfirst,
                         bcount, bcontents, splane, mins, maxs, p1, p2, ispoint, seen, stamp, res)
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
            leaf_brushes(-1 - num, False, mask, pn, pd, lcontents, lfirst, lcount, lbrush, bfirst,
                         bcount, bcontents, splane, mins, maxs, p1, p2, ispoint, seen, stamp, res)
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
def trace_all(p1, p2, mins, maxs, mask, head, pn, pd, ptype, nplane, nchild, lcontents, lfirst,
              lcount, lbrush, bfirst, bcount, bcontents, splane, shead, sorg, slo, shi, blo, bhi,
              bn, bd, bside, seen, stamp, stack, nums, res):
    """The world's trace, then each solid submodel's whose bounds the swept box meets (in
    the model's frame: start and end less its origin), then each solid box's; the nearest
    hit wins, and starting (or staying) inside any of them is startsolid (allsolid)."""
    trace_one(p1, p2, mins, maxs, mask, head, pn, pd, ptype, nplane, nchild, lcontents, lfirst,
              lcount, lbrush, bfirst, bcount, bcontents, splane, seen, stamp, stack, nums, res)
    position = p1[0] == p2[0] and p1[1] == p2[1] and p1[2] == p2[2]
    for k in range(blo.shape[0] if mask & BOX_CONTENTS else 0):
        meets = True
        for j in range(3):
            if (max(p1[j], p2[j]) + maxs[j] + 1.0 < blo[k, j]
                    or min(p1[j], p2[j]) + mins[j] - 1.0 > bhi[k, j]):
                meets = False
        if not meets:
            continue
        # a SOLID_BBOX entity is clipped through a box-shaped hull (CM_HeadnodeForBox)
        sides = bside[6 * k:6 * k + 6]
        if not position:
            clip_sides(bn, bd, sides, mins, maxs, p1, p2, False, BOX_CONTENTS, res)
        elif inside_sides(bn, bd, sides, mins, maxs, p1):
            res[0], res[4], res[5], res[6] = 0.0, 1.0, 1.0, float(BOX_CONTENTS)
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
        trace_one(q1, q2, mins, maxs, mask, shead[k], pn, pd, ptype, nplane, nchild, lcontents,
                  lfirst, lcount, lbrush, bfirst, bcount, bcontents, splane, seen, stamp, stack,
                  nums, tmp)
        if tmp[0] < res[0]:
            res[0:4] = tmp[0:4]
            res[6] = tmp[6]
        res[4] = max(res[4], tmp[4])
        res[5] = max(res[5], tmp[5])


@numba.njit(cache=True)
def trace_many(starts, ends, mins, maxs, mask, head, pn, pd, ptype, nplane, nchild, lcontents,
               lfirst, lcount, lbrush, bfirst, bcount, bcontents, splane, shead, sorg, slo, shi,
               blo, bhi, bn, bd, bside, out):
    n = starts.shape[0]
    seen = np.full(bcount.shape[0], -1, np.int64)
    depth = 2 * nchild.shape[0] + 2  # children after parents: no path is longer than N
    stack = np.empty((depth, 8))
    nums = np.empty(max(depth, MAX_POSITION_LEAFS + 2), np.int64)
    res = np.empty(7)
    for i in range(n):
        trace_all(starts[i], ends[i], mins, maxs, mask, head, pn, pd, ptype, nplane, nchild,
                  lcontents, lfirst, lcount, lbrush, bfirst, bcount, bcontents, splane, shead,
                  sorg, slo, shi, blo, bhi, bn, bd, bside, seen, i, stack, nums, res)
        out[i, :7] = res
        f = res[0]
        for j in range(3):
            a, z = starts[i, j], ends[i, j]
            out[i, 7 + j] = z if f == 1.0 else a + f * (z - a)


@numba.njit(cache=True)
def point_leaf_of(points, nplane, nchild, pn, pd, ptype, head, out):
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

