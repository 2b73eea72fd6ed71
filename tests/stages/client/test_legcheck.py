"""legcheck: the run-up node is the walk into the jump most in line with it; (q2ded) jumps
onto terminal's ledges, made by the demonstrator's controller from a run-up, land on them;
city's pole ladders are climbed to the floors beside them."""

from __future__ import annotations

import numpy as np
import pytest

from stages.client.legcheck import run_up_node
from stages.client.navigate import Navigator


def test_the_run_up_is_the_walk_into_the_start_most_in_line_with_the_jump():
    # node 1 is the jump's start, the jump goes +x to node 2; walks come in from 0 (behind,
    # in line), 3 (from the side) and 4 (from ahead, beyond the start)
    xyz = np.array([[0.0, 0, 0], [32, 0, 0], [96, 0, 40], [32, 32, 0], [64, 0, 0]])
    src, dst = np.array([0, 3, 4, 1]), np.array([1, 1, 1, 2])
    nav = Navigator(xyz, src, dst, np.ones(4), ["walk", "walk", "walk", "jump"])
    assert run_up_node(nav, 1, 2) == 0
    nav = Navigator(xyz, src[1:], dst[1:], np.ones(3), ["walk", "walk", "jump"])
    assert run_up_node(nav, 1, 2) == 3  # from the side beats from ahead
    assert run_up_node(nav, 0, 1) is None  # nothing walks into node 0


@pytest.mark.slow
@pytest.mark.maps
def test_jumps_onto_terminal_ledges_land_on_them_on_q2ded(q2ded, maps_dir):
    from stages.client.demonstrator import MAX_RISE_QU, load_map
    from stages.client.legcheck import check_legs

    plan = load_map(maps_dir / "terminal.bsp")
    runs = check_legs(plan, "jump", n=8, seed=0, min_rise_qu=24.0)
    placed = [r for r in runs if r.placed]
    assert len(placed) >= 6
    for r in placed:  # each rises 24-48 qu: a ledge the box must get over, not a gap
        a, b = plan.nav.xyz[list(r.edge)]
        assert 24.0 <= b[2] - a[2] <= MAX_RISE_QU
    # a single leg, its run-up and no re-route: 7 of 8 and 6 of 8 landed on the two
    # graphs measured (2026-12-24; the misses: a 48-qu rise, the most a jump clears, and an
    # overshoot into the pit beside); the demonstrator's re-routes make up the rest of its goals
    assert sum(r.reached for r in placed) >= 0.75 * len(placed)


@pytest.mark.slow
@pytest.mark.maps
def test_the_running_jump_onto_city_shells_ledge_lands_on_q2ded(q2ded, maps_dir):
    """City's Shells ledge (z 88) is reached only by a 96-qu jump off a sloped step (z 52-59,
    40 qu deep, a wall behind) over the floor at z 24. The step leaves 16 qu of run-up, and
    running down its slope pmove lifts the player off at once: the take-off must come from a
    stop on the step's back, at the speed the jump needs (not 210), the press held on until
    the box touches the step. Measured 2026-12-24 on seven routes up (10 tries each): 0 of
    70 before, 69 of 70 after (these three 10 of 10 each); the bar is 3 of 4 per route."""
    from types import SimpleNamespace

    from stages.client.demonstrator import walkable
    from stages.client.legcheck import check_routes
    from stages.maps.bsp import open_bsp, parse_entities
    from stages.maps.collision import load_hull
    from stages.maps.mesh import build_mesh
    from stages.maps.navgraph import build_navgraph, ladder_boxes
    from stages.maps.navmoves import KINDS

    bsp = maps_dir / "city.bsp"
    data = open_bsp(bsp.read_bytes(), str(bsp))
    hull = load_hull(data)
    g = build_navgraph(hull, build_mesh(data, parse_entities(data)[0], False))
    nav = Navigator(g.xyz, g.src, g.dst, g.length, [KINDS[k] for k in g.kind])

    def node(x, y, z):  # the world graph's node at a place (its grid is 32 qu)
        i = nav.nearest([x, y, z])
        assert np.abs(nav.xyz[i] - [x, y, z]).max() <= 8.0
        return i

    step, ledge, far = node(2144, -672, 56), node(2144, -576, 88), node(2176, -544, 88)
    assert nav.kind_of(step, ledge) == "jump" and nav.kind_of(step, far) == "jump"
    side, pit = node(2176, -672, 56), node(2144, -640, 24)  # along the step; below it
    east = node(2216, -672, 24)  # the floor beside it: the task bots' shortest way up
    assert nav.kind_of(side, step) == "walk" and nav.kind_of(pit, step) == "jump"
    assert list(nav.route(nav.xyz[east], nav.xyz[far]).nodes) == [east, step, far]
    plan = SimpleNamespace(nav=nav, bsp=bsp, ladders=ladder_boxes(hull), clear=walkable(hull))
    routes = [[side, step, ledge], [pit, step, ledge], [east, step, far]]
    runs = check_routes(plan, routes, tries=4)
    for k, nodes in enumerate(routes):
        mine = runs[k::len(routes)]
        assert all(r.placed for r in mine)
        assert sum(r.reached for r in mine) >= 3, (nodes, [r.miss_qu for r in mine])


@pytest.mark.slow
@pytest.mark.maps
def test_city_pole_ladders_are_left_at_the_floor_beside_them_on_q2ded(q2ded, maps_dir):
    """City's three poles by its Grenades rise from z 24 to 384, with floors beside them at
    176: the graph's ladder legs end there. Climbed on to the pole's top, the player passed
    the floor by 230 qu and never stood on it (26 and 20 failed legs in a demonstration run
    of city; the Grenades at (1104, 104) and (1472, -736) were reached from no spawn).
    Measured 2026-12-24 on q2ded: 3 of 3 legs made, 0 of 3 before; of all 104 upward ladder
    legs of city 98 made with the graph's climbing spots too (74 before)."""
    from stages.client.demonstrator import load_map
    from stages.client.legcheck import check_legs

    plan = load_map(maps_dir / "city.bsp")
    nav = plan.nav
    legs = [(nav.nearest(a), nav.nearest(b)) for a, b in (
        ((1632, -672, 24), (1632, -704, 176)), ((800, 544, 24), (800, 512, 176)),
        ((1120, -544, 24), (1088, -544, 176)))]
    for a, b in legs:
        assert nav.kind_of(a, b) == "ladder" and abs(nav.xyz[b, 2] - 176.0) < 1.0
    runs = check_legs(plan, "ladder", legs=legs)
    assert all(r.placed for r in runs)
    assert sum(r.reached for r in runs) >= 2, [(r.edge, r.miss_qu, r.failures) for r in runs]


@pytest.mark.slow
@pytest.mark.maps
def test_urbanjungle_machinegun_drops_and_the_bank_out_of_its_stream_on_q2ded(q2ded,
                                                                           urbanjungle_plan):
    """Urbanjungle's Machinegun (1440, 512) lies on a ledge 242 qu below the floor above and
    32 qu out from it: run off the edge at full speed, the player landed 245-260 qu from it
    into the pit (two demonstrator runs died so). The jump up the bank out of the stream at
    (1400, 1952) starts in water, where the player swims and never took off. Measured
    2026-12-24 on q2ded, two tries each: the drops 0 of 4 before (walked off slowly and
    steered onto the ledge now: 4 of 4); the bank 0 of 3 before, 3 of 3 holding up."""
    from stages.client.legcheck import check_legs

    plan = urbanjungle_plan
    nav = plan.nav
    drops = [(nav.nearest(a), nav.nearest(b)) for a, b in (
        ((1408, 512, -432), (1408, 480, -674.4)), ((1248, 512, -445.9), (1248, 480, -688.3)))]
    bank = (nav.nearest((1400, 1952, -904)), nav.nearest((1424, 1952, -865.6)))
    assert [nav.kind_of(a, b) for a, b in drops] == ["drop", "drop"]
    assert nav.kind_of(*bank) == "jump" and plan.liquid(nav.xyz[bank[0]])
    runs = check_legs(plan, "drop", legs=drops + [bank])
    assert runs[0].placed and runs[1].placed  # (in the stream the player drifts off its spot)
    made = [r.reached for r in runs]
    assert made[:2] == [True, True] and made[2], [(r.edge, r.miss_qu, r.failures) for r in runs]


@pytest.mark.slow
@pytest.mark.maps
def test_urbanjungle_jumps_down_onto_the_machinegun_ledge_land_on_it_on_q2ded(q2ded,
                                                                            urbanjungle_plan):
    """The graph's six jumps off the upper floor at (1216-1376, 512, -440) onto the
    Machinegun ledge 240 qu below, 32 qu deep (a hop over the floor's lip, checked at
    38 qu/s), made by the leg driver (``HumanLike._down_jump``). Measured 2026-12-25 on q2ded
    (``check_legs`` with these legs and 29 other jumps down more than 64 qu, seed 0): run at
    300 qu/s it landed in the pit beyond the ledge from all six, and 20 of the 35 jumps
    reached their nodes; at the arc's speed and steered in the air, six of six and 34 of
    35."""
    from stages.client.legcheck import check_legs

    nav = urbanjungle_plan.nav
    legs = sorted((u, v) for (u, v), k in nav.moves().items() if k == "jump"
                  and 1200 < nav.xyz[u, 0] < 1450 and 470 < nav.xyz[u, 1] < 530
                  and nav.xyz[u, 2] > -460 and nav.xyz[v, 2] < nav.xyz[u, 2] - 200)
    assert len(legs) == 6
    runs = check_legs(urbanjungle_plan, "jump", legs=legs)
    assert all(r.placed for r in runs)
    assert sum(r.reached for r in runs) >= 5, [(r.edge, r.miss_qu, r.path[-1]) for r in runs]
