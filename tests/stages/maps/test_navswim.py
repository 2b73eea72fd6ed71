"""Swims out of water (``stages.maps.navswim``) on urbanjungle, whose deep pool at
(1536-1920, 1568-2240) has its floor at z -1088 (a player's origin -1064), 152 qu under the
surface, and banks 8 qu (origin -904) and 72 qu (origin -840) above the surface. Only a water
jump leaves it: pmove's (yquake2 ``PM_CheckSpecialMovement``) needs the point 30 qu ahead
and 4 up solid and 20 up empty, so a floor from 18 qu under the surface to 21 over it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order

from stages.maps.formats import Contents
from stages.maps.navmoves import SWIM, STEP_QU
from stages.maps.navswim import surface, wet

POOL = (1560.0, 1888.0)


def _water_top(hull, p) -> float:
    """The top of the water brush holding ``p``, from the brush's own planes (independent of
    the BSP tree's leafs that ``surface`` reads)."""
    tops = []
    for b in np.flatnonzero(hull.brush_contents & Contents.WATER):
        planes = hull.side_plane[hull.brush_first[b]:hull.brush_first[b] + hull.brush_count[b]]
        n, d = hull.plane_normal[planes], hull.plane_dist[planes]
        if (n @ p <= d + 1e-6).all():
            tops.append(float(d[n[:, 2] > 0.999].min()))
    assert tops, p
    return max(tops)


@pytest.mark.maps
def test_the_surface_over_a_pool_is_its_water_brushs_top(urbanjungle_hull):
    hull = urbanjungle_hull
    floor = np.array([[*POOL, -1064.0]])
    top = _water_top(hull, np.array([*POOL, -1000.0]))
    assert surface(hull, floor)[0] == pytest.approx(top, abs=0.125), top
    assert wet(hull, floor)[0]
    assert not wet(hull, np.array([[1400.0, 1984.0, -840.0]]))[0]  # the west bank


def _reach(g, kinds_ok, start):
    keep = kinds_ok[g.kind]
    m = coo_matrix((np.ones(int(keep.sum())), (g.src[keep], g.dst[keep])),
                   shape=(len(g.xyz), len(g.xyz))).tocsr()
    return breadth_first_order(m, start, directed=True, return_predecessors=False)


@pytest.mark.maps
@pytest.mark.slow
def test_swims_lead_out_of_the_deep_pool_onto_its_low_banks(urbanjungle, urbanjungle_hull):
    _, _, g, home = urbanjungle
    hull = urbanjungle_hull
    x, y, z = g.xyz.T
    pool = np.flatnonzero((np.abs(z + 1064.0) < 1.0) & (x >= 1536) & (x <= 1920)
                          & (y >= 1568) & (y <= 2240))
    assert len(pool) > 50 and wet(hull, g.xyz[pool]).all()
    assert (g.component[pool] == home).all()  # the pool is part of the spawns' component
    every = np.ones(16, bool)
    no_swim = every.copy()
    no_swim[SWIM] = False
    start = int(pool[0])
    # without the swims nothing above the water is reached from the pool's floor
    assert (g.xyz[_reach(g, no_swim, start), 2] < -936.0).all()
    out = g.xyz[_reach(g, every, start)]
    assert (out[:, 2] > -910).sum() > 1000
    # every swim on the map rises more than a step; onto a bank only where a water jump
    # can leave the surface over its start (the floor -18..+21 qu from it), and under water
    # only below that surface
    sw = np.flatnonzero(g.kind == SWIM)
    a, b = g.xyz[g.src[sw]], g.xyz[g.dst[sw]]
    assert (b[:, 2] - a[:, 2] > STEP_QU).all()
    top = surface(hull, a)
    dry = ~wet(hull, b)
    f = b[dry, 2] - 24.0
    assert ((f > top[dry] - 18.0) & (f < top[dry] + 21.0)).all()
    assert (b[~dry, 2] - 1.0 < top[~dry]).all()
    # the deep pool's swims go to its low banks (origin -904 or -896), never the 72-qu one
    from_pool = np.isin(g.src[sw], pool)
    assert from_pool.sum() > 20
    assert (b[from_pool, 2] < -880.0).all()
