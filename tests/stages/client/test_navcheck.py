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
