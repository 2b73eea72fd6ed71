"""navcheck: edges sampled from the spawns' component, passing an edge's end seen between two
frames, and (q2ded) a client completing sampled edges of terminal's graph."""

from __future__ import annotations

import numpy as np
import pytest

from stages.client.navcheck import segment_miss, check_edges, sample_edges, success_rate
from stages.maps.navgraph import NavGraph


def _graph():
    xyz = np.array([[0, 0, 0], [32, 0, 0], [64, 0, 0], [500, 0, 0]], float)
    src, dst = np.array([0, 1, 1, 2, 3]), np.array([1, 0, 2, 1, 2])
    return NavGraph(xyz, np.zeros(4, np.int32), np.array([0, 0, 0, 1], np.int32), src, dst,
                    np.ones(5, np.int8), np.ones(5, np.float32))


def test_samples_stay_in_the_home_component_and_repeat():
    g = _graph()
    got = sample_edges(g, 10, seed=3)
    assert got.tolist() == [0, 1, 2, 3]  # edge 4 starts in component 1
    assert sample_edges(g, 2, seed=3).tolist() == sample_edges(g, 2, seed=3).tolist()


def test_a_step_that_passes_the_end_counts_as_reaching_it():
    miss, dz = segment_miss(np.array([0.0, -30, 0]), np.array([0.0, 30, 4]), np.array([5.0, 0, 2]))
    assert miss == pytest.approx(5.0) and dz == pytest.approx(0.0)


@pytest.mark.slow
@pytest.mark.maps
def test_a_client_completes_sampled_edges_on_q2ded(q2ded, maps_dir):
    from stages.maps.bsp import open_bsp, parse_entities
    from stages.maps.collision import load_hull
    from stages.maps.mesh import build_mesh
    from stages.maps.navgraph import build_navgraph

    path = maps_dir / "terminal.bsp"
    bsp = open_bsp(path.read_bytes(), str(path))
    ents, _ = parse_entities(bsp)
    g = build_navgraph(load_hull(bsp), build_mesh(bsp, ents, False))
    runs = check_edges(path, g, n=60, seed=1)
    assert sum(r.placed for r in runs) >= 55
    assert success_rate(runs) >= 0.95  # measured on 200 edges: 0.995


@pytest.mark.slow
@pytest.mark.maps
def test_drops_into_urbanjungles_deep_pool_reach_its_floor_swimming_down_on_q2ded(
        q2ded, urbanjungle_plan):
    """The three drops of navcheck's 200-edge sample (seed 0) that end on the deep pool's
    floor, 160 qu below the floor at -904 and 152 qu under the surface: walked at, the
    player floats at the top and misses the end in height; with down pressed in water
    (``SINK``) it reaches it. Measured 2026-12-25 (``scripts/nav_report.py --edges 200
    --map urbanjungle``): urbanjungle's edge success 0.948 before, 0.964 after."""
    from stages.client.legcheck import _player
    from stages.client.navcheck import walk_edge
    from stages.maps.navmoves import DROP

    nav = urbanjungle_plan.nav
    drops = [((2016, 2176, -904), (1984, 2208, -1064)), ((2000, 1856, -904), (1984, 1888, -1064)),
             ((2000, 1952, -904), (1984, 1952, -1064))]
    ends = [(nav.nearest(a), nav.nearest(b)) for a, b in drops]
    assert all(nav.kind_of(a, b) == "drop" for a, b in ends)
    with _player(urbanjungle_plan, 10.0) as player:
        runs = {}
        for wet in (None, urbanjungle_plan.liquid):
            runs[wet is not None] = []
            for a, b in ends:
                if not player.me.alive:
                    player.wait_alive()
                runs[wet is not None].append(walk_edge(player, nav.xyz[a], nav.xyz[b], DROP,
                                                       liquid=wet))
    assert all(r.placed for rs in runs.values() for r in rs)
    assert sum(r.reached for r in runs[True]) == 3, runs[True]
    assert sum(r.reached for r in runs[False]) == 0, runs[False]
