"""The 2004 potential-field controller on graphs whose right answers are known."""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from stages.learn.graph_tables import build_tables
from stages.learn.potential_field import (
    DEAD_END,
    EXPLORE,
    OK,
    SITUATION_FALLBACK,
    FieldParams,
    PotentialField,
    _inverse_power,
    fit_forces,
)


def assignments(segments, situations):
    rows = []
    for seg, (path, sit) in enumerate(zip(segments, situations)):
        for i, w in enumerate(path):
            rows.append({"demo_id": "d", "client": 0, "frame": 100 * seg + i, "map": "m",
                         "segment": seg, "waypoint": w, "situation": sit, "state": w,
                         "primitive": 0})
    return pa.Table.from_pylist(rows)


def waypoints(xy):
    return pa.table({"map": ["m"] * len(xy), "waypoint": list(range(len(xy))),
                     "x": [float(p[0]) for p in xy], "y": [float(p[1]) for p in xy],
                     "z": [0.0] * len(xy), "wins": [1] * len(xy)})


def states(xy):
    """One state prototype per waypoint, at the waypoint (the field reads none of them)."""
    return pa.table({"map": ["m"] * len(xy), "state": list(range(len(xy))),
                     "x": [float(p[0]) for p in xy], "y": [float(p[1]) for p in xy],
                     "z": [0.0] * len(xy), "has_weapon": [0.0] * len(xy), "armor": [0.0] * len(xy),
                     "wins": [1] * len(xy)})


def field(segments, situations, xy, params=FieldParams(), sit_table=None):
    t = build_tables(assignments(segments, situations), waypoints(xy), states(xy))
    return PotentialField(params).fit(t["edges"], t["nodes"], t["patterns"], sit_table), t


CORRIDOR = [(100 * i, 0) for i in range(10)]
# stem 0-1-2, arm 3-4 up, arm 5-6 down
T_XY = [(0, 0), (100, 0), (200, 0), (200, 100), (200, 200), (200, -100), (200, -200)]
T_SEGMENTS = [[0, 1, 2, 3, 4], [0, 1, 2, 5, 6], [4, 3, 2, 1, 0], [6, 5, 2, 1, 0]]
T_SITUATIONS = [0, 1, 2, 2]


def test_corridor_field_reproduces_ascending_potentials_and_reaches_goal():
    pf, _ = field([list(range(10)), list(range(9, -1, -1))], [0, 1], CORRIDOR)
    s0, _ = pf.situation_index(0)
    assert pf.fit_error_[s0] < 1e-6
    assert np.all(np.diff(pf.potentials_[s0]) > 0)  # f_desired = 1..10 along the corridor
    ok, path = pf.run_to_goal(0, 0, 9, max_steps=30)
    assert ok and path == list(range(10))


def test_gradient_descent_matches_the_least_squares_solution():
    rng = np.random.default_rng(0)
    d = 1.0 + np.abs(np.subtract.outer(np.arange(8), np.arange(8))).astype(float)
    k = _inverse_power(d, 2)  # d_ii = 1 here, so K is diagonally dominant
    fdes = rng.uniform(1, 10, 8)
    gold = np.linalg.solve(k, fdes)
    got = fit_forces(k, fdes, FieldParams(n_iter=3000, final_rate=0.5))
    assert np.allclose(got, gold, rtol=1e-4, atol=1e-6)


def test_t_junction_turns_towards_each_situations_goal():
    pf, _ = field(T_SEGMENTS, T_SITUATIONS, T_XY)
    assert pf.step(2, 0) == (3, OK)
    pf.reset()
    assert pf.step(2, 1) == (5, OK)
    assert pf.run_to_goal(0, 0, 4, 20)[1] == [0, 1, 2, 3, 4]
    assert pf.run_to_goal(0, 1, 6, 20)[1] == [0, 1, 2, 5, 6]


def test_detour_in_a_pattern_still_gives_a_goal_directed_field():
    # Figure 4 of the paper: the player went 2 -> 7 -> 2 before heading on to 4.
    xy = [(0, 0), (100, 0), (200, 0), (300, 0), (400, 0), (0, 0), (0, 0), (200, 100)]
    segs = [[0, 1, 2, 7, 2, 3, 4], [4, 3, 2, 1, 0]]
    pf, _ = field(segs, [0, 1], xy)
    ok, path = pf.run_to_goal(0, 0, 4, 20)
    assert ok and 7 not in path


RING = [(100 * np.cos(a), 100 * np.sin(a)) for a in np.linspace(0, 2 * np.pi, 6, endpoint=False)]
RING_SEGS = [[0, 1, 2, 3, 4, 5, 0], [0, 5, 4, 3, 2, 1, 0]]


def _explore(pf, steps):
    node, seen, flags = 0, [0], set()
    for _ in range(steps):
        node, flag = pf.step(node, situation=99)
        seen.append(node)
        flags.add(flag)
    return seen, flags


def test_pheromone_trail_explores_where_no_field_exists():
    pf, _ = field(RING_SEGS, [0, 1], RING)
    seen, flags = _explore(pf, 5)
    assert flags == {EXPLORE}
    assert sorted(seen[:6]) == list(range(6))  # around the ring, never back
    pf_no_trail, _ = field(RING_SEGS, [0, 1], RING, FieldParams(deposit=0.0))
    seen, _ = _explore(pf_no_trail, 5)
    assert len(set(seen)) == 2  # without a trail ties always pick the same pair


def test_pheromone_evaporates_linearly_and_is_laid_on_the_node_left():
    p = FieldParams(deposit=1.0, evaporation=0.25, diffusion=0.4)
    pf, _ = field(RING_SEGS, [0, 1], RING, p)
    pf.step(0, 0)
    assert pf.pheromone_[0] == pytest.approx(1.0)
    pf.step(1, 0)
    assert pf.pheromone_[0] == pytest.approx(1.0 - 0.4 * 0.25)
    assert pf.pheromone_[1] == pytest.approx(1.0)


def test_unknown_situation_uses_the_nearest_situation_prototype():
    sits = pl.DataFrame({"map": ["m"] * 4, "situation": [0, 1, 2, 3],
                         "vector": [[100.0, 0.0], [100.0, 100.0], [100.0, 90.0], [0.0, 0.0]]})
    pf, _ = field(T_SEGMENTS, T_SITUATIONS, T_XY, sit_table=sits)
    # situation 3 has no pattern; its nearest prototype with a field is 0 (same x offset, y 0)
    assert pf.step(2, 1) == (5, OK)
    pf.reset()
    node, flag = pf.step(2, 3)
    assert flag == SITUATION_FALLBACK and pf.situation_index(3)[0] == pf.situation_index(0)[0]
    assert node == 3
    assert pf.step(2, 12345).flag == EXPLORE  # not a prototype at all


def test_dead_ends_step_back_and_bad_nodes_never_raise():
    pf, _ = field([[0, 1, 2]], [0], [(0, 0), (100, 0), (200, 0)])
    assert pf.step(2, 0) == (1, DEAD_END)   # 2 was never left: back the way it was entered
    assert pf.step(-1, 0) == (-1, DEAD_END)  # unknown nodes stay put
    assert pf.step(10**6, 0).flag == DEAD_END


def test_a_dead_end_side_room_is_left_again_towards_the_goal():
    # corridor 0-1-2-3-4 with a side room 5 off node 1 that a player once died in
    xy = [(0, 0), (100, 0), (200, 0), (300, 0), (400, 0), (100, 100)]
    segs = [[0, 1, 2, 3, 4], [4, 3, 2, 1, 0], [0, 1, 5]]
    pf, _ = field(segs, [0, 1, 2], xy)
    ok, path = pf.run_to_goal(5, 0, 4, 20)  # situation 0's field, started in the room
    assert ok and path[:2] == [5, 1] and path[-1] == 4


def test_arrays_round_trip():
    pf, _ = field(T_SEGMENTS, T_SITUATIONS, T_XY)
    back = PotentialField.from_arrays(pf.to_arrays(), pf.to_meta())
    for k in PotentialField.ARRAYS:
        assert np.array_equal(getattr(back, k), getattr(pf, k)), k
    assert back.run_to_goal(0, 1, 6, 20) == pf.run_to_goal(0, 1, 6, 20)


def test_a_lazy_field_fits_only_the_situations_stepped_in_and_the_same_forces():
    t = build_tables(assignments(T_SEGMENTS, T_SITUATIONS), waypoints(T_XY), states(T_XY))
    eager = PotentialField().fit(t["edges"], t["nodes"], t["patterns"])
    lazy = PotentialField(lazy=True).fit(t["edges"], t["nodes"], t["patterns"])
    assert not lazy.forces_.any()  # nothing fitted yet
    assert lazy.step(2, 1) == eager.step(2, 1) == (5, OK)
    s1, _ = lazy.situation_index(1)
    fitted = np.flatnonzero(np.abs(lazy.forces_).sum(axis=1))
    assert fitted.tolist() == [s1]
    np.testing.assert_allclose(lazy.forces_[s1], eager.forces_[s1], rtol=1e-12, atol=1e-12)
    lazy.fit_all()  # the artifact path: every situation, the same numbers
    np.testing.assert_allclose(lazy.potentials_, eager.potentials_, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lazy.fit_error_, eager.fit_error_, rtol=1e-9, atol=1e-12)


def test_a_refitted_field_steps_by_its_new_fit_not_what_it_kept_of_the_old():
    # the same object fitted on the T junction with the situations swapped: situation 0
    # now heads down, and a step keeps no row or scale of the first fit
    pf, _ = field(T_SEGMENTS, T_SITUATIONS, T_XY)
    assert pf.step(2, 0) == (3, OK)
    t = build_tables(assignments(T_SEGMENTS, [1, 0, 2, 2]), waypoints(T_XY), states(T_XY))
    pf.fit(t["edges"], t["nodes"], t["patterns"])
    assert pf.step(2, 0) == (5, OK)
    assert pf.situation_index(7) == (-1, EXPLORE)


def test_a_field_with_other_patterns_is_a_fit_of_them_and_leaves_the_first_as_it_was():
    # the paper protocol's one field per task on one graph: the swapped situations' field
    # from ``with_patterns`` equals a fresh fit of them, array for array and step for step
    pf, t = field(T_SEGMENTS, T_SITUATIONS, T_XY)
    swapped = build_tables(assignments(T_SEGMENTS, [1, 0, 2, 2]), waypoints(T_XY), states(T_XY))
    other = pf.with_patterns(swapped["patterns"])
    fresh = PotentialField().fit(swapped["edges"], swapped["nodes"], swapped["patterns"])
    for k in PotentialField.ARRAYS:
        assert np.array_equal(getattr(other, k), getattr(fresh, k)), k
    assert other.step(2, 0) == fresh.step(2, 0) == (5, OK)
    assert pf.step(2, 0) == (3, OK)  # the first field still heads up
    assert other.dn_ is pf.dn_  # the distances are shared, not computed again


# A node 14 qu from the goal (0.14 of an edge) and linked to it: by eq. 1 it would feel the
# goal's source at 1 / 0.14^2 = 51 x F, the goal itself at 1 / 0.5^2 = 4 x F.
NEAR_XY = [(0, 0), (100, 0), (200, 0), (300, 0), (400, 0), (390, 10)]
NEAR_SEGS = [[0, 1, 2, 3, 4], [4, 5, 3, 2, 1, 0], [3, 5, 4]]


@pytest.mark.parametrize("min_distance, peak", [(1.0, 4), (0.0, 5)])
def test_no_node_feels_a_source_nearer_than_one_edge(min_distance, peak):
    pf, _ = field(NEAR_SEGS, [0, 1, 2], NEAR_XY, FieldParams(min_distance=min_distance))
    s0, _ = pf.situation_index(0)
    assert int(np.argmax(pf.potentials_[s0])) == peak  # without the floor the peak leaves the goal


def delaunay_map(seed: int, n: int = 300, size: float = 3000.0):
    """A random planar map (Delaunay links under 400 qu, walked both ways in situation 1) and
    one short pattern of situation 0 that ends at the node nearest the far corner."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import shortest_path
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, size, (n, 2))
    links = {(min(a, b), max(a, b)) for s in Delaunay(pts).simplices
             for a, b in ((s[0], s[1]), (s[1], s[2]), (s[2], s[0]))
             if np.linalg.norm(pts[a] - pts[b]) < 400}
    src, dst = np.array([a for a, b in links]), np.array([b for a, b in links])
    hop = csr_matrix((np.ones(2 * len(src)), (np.r_[src, dst], np.r_[dst, src])), shape=(n, n))
    goal = int(np.argmin(((pts - size) ** 2).sum(1)))
    hops, pred = shortest_path(hop, unweighted=True, indices=goal, return_predecessors=True)
    node = int(np.argsort(((pts - pts[goal]) ** 2).sum(1))[3])
    pattern = [node]
    while node != goal:
        node = int(pred[node])
        pattern.append(node)
    segs = [[int(a), int(b)] for a, b in links] + [[int(b), int(a)] for a, b in links] + [pattern]
    far = [int(i) for i in np.argsort(-np.where(np.isfinite(hops), hops, -1))[:10]]
    return segs, [1] * (len(segs) - 1) + [0], [tuple(p) for p in pts], goal, far, hops


@pytest.mark.parametrize("seed", [1, 4])
def test_far_from_every_pattern_the_trail_does_not_drown_the_field(seed):
    # 16-20 hops from the only pattern, eq. 1's potentials are ~1e-3 of their peak but still
    # rise towards it; a trail weighed by the peak outweighs them and the agent wanders.
    segs, sits, xy, goal, far, hops = delaunay_map(seed)
    solved = {}
    for mode in ("local", "global"):
        pf, _ = field(segs, sits, xy, FieldParams(trail_scale=mode))
        solved[mode] = sum(pf.run_to_goal(s, 0, goal, int(4 * hops[s]))[0] for s in far)
    assert solved["local"] == len(far)
    assert solved["global"] <= len(far) // 2
