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

The parts: :mod:`stages.maps.hull` (the lumps as arrays, solid entities added),
:mod:`stages.maps.tracekernels` (the compiled tree walk and clip), and here the
API over arrays of traces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .formats import MASK_PLAYERSOLID
from .hull import Hull, box_planes, load_hull, with_boxes, with_models, without_boxes
from .tracekernels import DIST_EPSILON, MAX_POSITION_LEAFS, point_leaf_of, trace_many

__all__ = ["DIST_EPSILON", "MAX_POSITION_LEAFS", "PLAYER_MAXS", "PLAYER_MINS", "Hull", "Trace",
           "box_planes", "box_trace", "load_hull", "point_leaf", "with_boxes", "with_models",
           "without_boxes"]

PLAYER_MINS = np.array([-16.0, -16.0, -24.0])
PLAYER_MAXS = np.array([16.0, 16.0, 32.0])


@dataclass(frozen=True)
class Trace:
    """Results of ``n`` traces, as the engine's ``trace_t`` fields."""

    fraction: np.ndarray    # (n,) share of the move made, 0..1
    endpos: np.ndarray      # (n, 3)
    normal: np.ndarray      # (n, 3) of the plane hit (zero when nothing was hit)
    startsolid: np.ndarray  # (n,) bool: the start lay inside a brush
    allsolid: np.ndarray    # (n,) bool: the whole move did
    contents: np.ndarray    # (n,) int32 of the brush hit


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
    trace_many(s, e, np.asarray(mins, np.float64), np.asarray(maxs, np.float64), int(mask),
                hull.headnode, *hull.kernel_args(), out)
    return Trace(out[:, 0].copy(), out[:, 7:10].copy(), out[:, 1:4].copy(), out[:, 4] > 0,
                 out[:, 5] > 0, out[:, 6].astype(np.int32))


def point_leaf(hull: Hull, points) -> np.ndarray:
    """The leaf holding each point (``CM_PointLeafnum``): its contents, cluster and area."""
    p = _points(points)
    out = np.empty(len(p), np.int64)
    point_leaf_of(p, hull.node_plane, hull.node_children, hull.plane_normal, hull.plane_dist,
                hull.plane_type, hull.headnode, out)
    return out
