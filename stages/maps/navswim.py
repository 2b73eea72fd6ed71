"""Swims: the navigation graph's way out of water, as pmove's water jump makes it.

A player whose waist is under water swims (``waterlevel`` 2 or more: the point 1 qu below
its origin is in a liquid, yquake2 ``PM_CatagorizePosition``). Holding up lifts it to the
surface; it rides there with its origin within ``(S - 22, S + 1)`` of the surface ``S``
(waist wet, eyes, 22 qu up, dry). Pressed at a wall there, pmove's ``PM_CheckSpecialMovement``
jumps it out: when the point 30 qu ahead (the view's flat forward) and 4 qu up is solid,
and the point 20 qu up is empty (no contents at all), the velocity becomes 50 forward and
350 up, which lifts the box about 76 qu, over the bank. So a bank is left by a water jump
when its floor ``F`` lets some surface origin ``o`` meet ``F - 20 < o < F - 4``: a floor from
18 qu below the surface to 21 above it. Walls higher than that are swum along, not left.

A **swim** edge runs from a node in water (its floor under the surface, the player's waist
wet) to a node within ``SWIM_LINK_QU`` across and more than a step higher:

* onto a bank (the node dry): its floor is within the water jump's window; the box swims
  up from the start to the window's middle, meets the bank's wall on the way across, the
  water jump's two points read solid and empty there, and the box passes over the bank at
  its floor's height onto the node;
* up an underwater step (the node wet too, under the start's surface): the box swims up
  to the node's height and across onto it.

Without these a player in a pool whose sides are more than a jump high (urbanjungle's at
(1560, 1888): floor 152 qu below the surface, banks 8 and 72 qu above it) was on a graph
component of its own, and navigation had no way out for a bot that fell in.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .collision import Hull, box_trace, point_leaf
from .formats import MASK_WATER, Contents
from .navmoves import MIN_WALK_NORMAL, STEP_QU

SWIM_LINK_QU = 48.0       # 8 grid neighbours, as walks
WAIST_QU = 1.0            # wet 1 qu below the origin: the player swims (waterlevel 2)
EYES_QU = 22.0            # ... and its eyes (viewheight 22) are under at waterlevel 3
JUMP_AHEAD_QU = 30.0      # the water jump's points: 30 qu ahead of the origin,
JUMP_SOLID_QU = 4.0       # ... 4 qu up solid,
JUMP_EMPTY_QU = 20.0      # ... 20 qu up empty
MAX_DEPTH_QU = 1024.0     # deepest water searched for its surface
SURFACE_STEP_QU = 8.0


def wet(hull: Hull, xyz: np.ndarray) -> np.ndarray:
    """Whether a player at each origin swims there (``WAIST_QU`` below it in a liquid)."""
    return (hull.leaf_contents[point_leaf(hull, xyz - [0.0, 0.0, WAIST_QU])] & MASK_WATER) > 0


def surface(hull: Hull, xyz: np.ndarray) -> np.ndarray:
    """The height of the water's surface over each origin (in water), to 1/8 qu: the first
    point above it out of the liquid (NaN when there is none within ``MAX_DEPTH_QU``)."""
    xyz = np.asarray(xyz, float).reshape(-1, 3)
    lo = xyz[:, 2] - WAIST_QU  # in the liquid
    hi = np.full(len(xyz), np.nan)
    for dz in np.arange(SURFACE_STEP_QU, MAX_DEPTH_QU, SURFACE_STEP_QU):
        todo = np.isnan(hi)
        if not todo.any():
            break
        p = np.column_stack([xyz[todo, :2], xyz[todo, 2] - WAIST_QU + dz])
        dry = (hull.leaf_contents[point_leaf(hull, p)] & MASK_WATER) == 0
        idx = np.flatnonzero(todo)
        hi[idx[dry]] = p[dry, 2]
        lo[idx[~dry]] = p[~dry, 2]
    ok = np.isfinite(hi)
    lo, hi = lo[ok], hi[ok]
    for _ in range(6):  # 8 qu to 1/8 qu
        mid = (lo + hi) / 2
        p = np.column_stack([xyz[ok, :2], mid])
        dry = (hull.leaf_contents[point_leaf(hull, p)] & MASK_WATER) == 0
        hi, lo = np.where(dry, mid, hi), np.where(dry, lo, mid)
    out = np.full(len(xyz), np.nan)
    out[ok] = hi
    return out


def swims(hull: Hull, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(src, dst) of the swim edges among the nodes ``xyz`` (module docstring)."""
    none = np.zeros(0, np.int64), np.zeros(0, np.int64)
    if not len(xyz):
        return none
    start = np.flatnonzero(wet(hull, xyz))
    if not len(start):
        return none
    top = surface(hull, xyz[start])
    over = np.column_stack([xyz[start, :2], top + 2.0])
    air = (np.isfinite(top)
           & (hull.leaf_contents[point_leaf(hull, np.nan_to_num(over))] == 0))  # open water
    start, top = start[air], top[air]
    near = cKDTree(xyz[:, :2]).query_ball_point(xyz[start, :2], SWIM_LINK_QU)
    a = np.repeat(start, [len(n) for n in near])
    s = np.repeat(top, [len(n) for n in near])
    b = np.concatenate([np.asarray(n, np.int64) for n in near]) if len(a) else a
    up = xyz[b, 2] > xyz[a, 2] + STEP_QU
    a, b, s = a[up], b[up], s[up]
    if not len(a):
        return none
    ok = np.zeros(len(a), bool)
    into = wet(hull, xyz[b])
    i = np.flatnonzero(into & (xyz[b, 2] - WAIST_QU < s))  # up through the start's water
    ok[i] = _swim_across(hull, xyz[a[i]], xyz[b[i]])
    i = np.flatnonzero(~into)
    ok[i] = _water_jump(hull, xyz[a[i]], xyz[b[i]], s[i])
    return a[ok], b[ok]


def _swim_across(hull: Hull, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Up from ``a`` to ``b``'s height, then across onto ``b`` (both under water)."""
    rise = np.column_stack([a[:, :2], b[:, 2]])
    t1 = box_trace(hull, a, rise)
    t2 = box_trace(hull, rise, b)
    return (t1.fraction == 1.0) & ~t1.startsolid & (t2.fraction == 1.0)


def _water_jump(hull: Hull, a: np.ndarray, b: np.ndarray, top: np.ndarray) -> np.ndarray:
    """Each swim from ``a`` (in water under the surface ``top``) out onto the bank node ``b``
    by a water jump (module docstring)."""
    floor = b[:, 2] - 24.0
    lo = np.maximum(top - EYES_QU, floor - JUMP_EMPTY_QU)
    hi = np.minimum(top + WAIST_QU, floor - JUMP_SOLID_QU)
    ok = hi - lo > 2.0  # a window to ride in
    ride = (lo + hi) / 2
    at = np.column_stack([a[:, :2], ride])
    t1 = box_trace(hull, a, at)  # up to the surface
    t2 = box_trace(hull, at, np.column_stack([b[:, :2], ride]))  # across, into the bank's wall
    d = b[:, :2] - a[:, :2]
    u = d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-6)[:, None]
    ahead = t2.endpos[:, :2] + JUMP_AHEAD_QU * u
    solid = hull.leaf_contents[point_leaf(hull, np.column_stack([ahead, ride + JUMP_SOLID_QU]))]
    empty = hull.leaf_contents[point_leaf(hull, np.column_stack([ahead, ride + JUMP_EMPTY_QU]))]
    lip = np.column_stack([t2.endpos[:, :2], floor + 25.0])
    t3 = box_trace(hull, t2.endpos, lip)  # the jump's rise at the wall, over the bank's floor
    t4 = box_trace(hull, lip, b + [0.0, 0.0, 1.0])  # and over onto the node
    return (ok & (t1.fraction == 1.0) & ~t1.startsolid & (t2.fraction < 1.0)
            & (np.abs(t2.normal[:, 2]) < MIN_WALK_NORMAL)
            & ((solid & Contents.SOLID) > 0) & (empty == 0)
            & (t3.fraction == 1.0) & (t4.fraction == 1.0))
