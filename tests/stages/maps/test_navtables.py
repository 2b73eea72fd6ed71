"""nav_coverage on a real map: where a spawn is measured when its pad floats above the floor.

urbanjungle's deathmatch spawn at (-224, 2192, -488) stands on its pad, a solid box
(-32,-32,-24)..(32,32,-16) about the origin (SP_misc_teleporter_dest), whose top is 58 qu
above the sloped ground under it (player origin -480 on the pad, -545.5 on the ground). A
spawned player rests on the pad and leaves it by a one-way drop: the ground nodes within a
standing jump (48 qu) are about 59 qu below the pad's top nodes, above the 56-qu ledge a
jump reaches, and since 6439992 a running jump from farther up the slope (52-55 qu) is no
longer an edge (q2ded fails far jumps that high). So the pad's nodes are a component of
their own; the player lands in the spawns' component, and that is where the spawn must be
measured (it was measured on the pad's top: spawns home fell from 1.00 to 0.75 at 6439992)."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from stages.maps.navgraph import NavGraph
from stages.maps.navtables import _reaches

FLOATING = (-224.0, 2192.0, -488.0)  # urbanjungle's spawn over a 58-qu drop


@pytest.mark.maps
@pytest.mark.slow
def test_a_spawn_on_a_floating_pad_is_measured_where_the_player_drops_to(urbanjungle):
    et, cov, g, home = urbanjungle
    sp = pl.from_arrow(et["spawns"]).filter(
        (pl.col("x") == FLOATING[0]) & (pl.col("y") == FLOATING[1]) & (pl.col("z") == FLOATING[2]))
    row = cov.filter(pl.col("entity") == sp["entity"][0]).row(0, named=True)
    assert row["home"] and row["component"] == home, (row, home)
    # its nearest node is on the ground below the pad, not on the pad's top (z -480)
    z = g.xyz[row["node"], 2]
    assert z == pytest.approx(-545.5, abs=2.0), z
    # and the pad's top nodes are off the spawns' component (the drop is one-way)
    top = np.flatnonzero((np.abs(g.xyz[:, 0] - FLOATING[0]) <= 48)
                         & (np.abs(g.xyz[:, 1] - FLOATING[1]) <= 48)
                         & (np.abs(g.xyz[:, 2] + 480.0) <= 1.0))
    assert len(top) and (g.component[top] != row["component"]).all()
    # the drop exists: an edge leaves the pad's top, and from there the edges reach home
    assert np.isin(g.src, top).any()
    assert _reaches(g, row["component"])[top].all()
    spawns = cov.filter(pl.col("what") == "spawn")
    assert spawns["home"].all(), spawns  # all 4 of urbanjungle's deathmatch spawns


def test_reaches_follows_edges_forward_only():
    """0 -> 1 -> 2 <-> 3 (home, component 0); 4 -> 5 is cut off; 6 is only reached from home
    (a pit the home drops into), so it does not reach home."""
    src = np.array([0, 1, 2, 3, 4, 2], np.int32)
    dst = np.array([1, 2, 3, 2, 5, 6], np.int32)
    comp = np.array([2, 3, 0, 0, 4, 5, 1], np.int32)
    g = NavGraph(np.zeros((7, 3)), np.zeros(7, np.int32), comp, src, dst,
                 np.ones(6, np.int8), np.ones(6, np.float32))
    assert _reaches(g, 0).tolist() == [True, True, True, True, False, False, False]
