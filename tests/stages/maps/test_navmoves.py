"""navmoves and navgraph on planted boxes (expected kinds worked out by hand from pmove's
numbers: 18-qu steps, a 42.25-qu jump apex for 25-ms commands, falls up to 256 qu), and the
graph of a shared map: every node fits, stands on a floor and the build repeats."""

from __future__ import annotations

import numpy as np
import pytest

from stages.maps.bsp import open_bsp, parse_entities
from stages.maps.collision import DIST_EPSILON, Hull, box_trace, load_hull
from stages.maps.formats import Contents
from stages.maps.mesh import build_mesh
from stages.maps.navgraph import build_navgraph, ladder_boxes, standing
from stages.maps.navmoves import DROP, FAIL, JUMP, JUMP_APEX_QU, STEP, WALK, move_kinds

STAND = 24 + DIST_EPSILON  # a player's origin over the floor it stands on


def boxes_hull(boxes, contents=None) -> Hull:
    """Axis-aligned brushes in one leaf under a root split far away."""
    normals, dists, types, sides = [], [], [], []
    for lo, hi in boxes:
        for j in range(3):
            for sign, d in ((1, hi[j]), (-1, -lo[j])):
                n = [0.0, 0.0, 0.0]
                n[j] = sign
                sides.append(len(normals))
                normals.append(n)
                dists.append(d)
                types.append(j)
    normals.append([1.0, 0.0, 0.0])
    dists.append(8000.0)
    types.append(0)
    k = len(boxes)
    i = lambda v: np.asarray(v, np.int32)  # noqa: E731
    solid = int(Contents.SOLID)
    return Hull(np.array(normals), np.array(dists), i(types), i([len(normals) - 1]),
                i([[-2, -2]]), i([solid, solid]), i([-1, 0]), i([0, 0]), i([0, 0]), i([0, k]),
                i(range(k)), i(range(0, 6 * k, 6)), i([6] * k),
                i(contents if contents is not None else [solid] * k), i(sides), 0)


FLOOR = ((-512, -512, -64), (512, 512, 0))


def _kind(boxes, a, b, jump=True):
    return int(move_kinds(boxes_hull(boxes), np.array([a], float), np.array([b], float),
                          np.array([jump]))[0])


def test_walk_step_and_a_wall_too_high_to_step():
    a, b = (0, 0, STAND), (96, 0, STAND)
    assert _kind([FLOOR], a, b) == WALK
    stair = ((64, -512, 0), (512, 512, 16))
    assert _kind([FLOOR, stair], a, (96, 0, 16 + STAND)) == STEP
    wall40 = ((64, -512, 0), (512, 512, 40))
    assert _kind([FLOOR, wall40], a, (96, 0, 40 + STAND), jump=False) == FAIL


def test_jumps_reach_ledges_up_to_the_apex_plus_a_step_and_cross_gaps():
    # 13 commands of 25 ms climb: 0.025 * (270 * 13 - 20 * (1 + ... + 13)) qu
    assert JUMP_APEX_QU == pytest.approx(0.025 * (270 * 13 - 20 * 91))
    a = (0, 0, STAND)
    for height, want in ((40, JUMP), (54, JUMP), (60, FAIL)):
        ledge = ((64, -512, 0), (512, 512, height))
        assert _kind([FLOOR, ledge], a, (96, 0, height + STAND)) == want, height
    left, right = ((-512, -512, -64), (-32, 512, 0)), ((32, -512, -64), (512, 512, 0))
    pit = ((-32, -512, -700), (32, 512, -680))
    ends = (-48, 0, STAND), (48, 0, STAND)
    assert _kind([left, right, pit], *ends, jump=False) == FAIL  # falls 680 qu into the pit
    assert _kind([left, right, pit], *ends) == JUMP
    wide = ((-512, -512, -64), (-160, 512, 0)), ((160, -512, -64), (512, 512, 0))
    assert _kind([*wide, pit], (-176, 0, STAND), (176, 0, STAND)) == FAIL  # 352 qu: too far


def test_drops_are_one_way():
    ledge = ((64, -512, 0), (512, 512, 120))
    top, low = (96, 0, 120 + STAND), (16, 0, STAND)
    assert _kind([FLOOR, ledge], top, low) == DROP
    assert _kind([FLOOR, ledge], low, top) == FAIL


def test_standing_on_floors_pads_and_item_drops():
    hull = boxes_hull([FLOOR])
    got = standing(hull, [[0, 0, 40], [0, 0, 24]])
    np.testing.assert_allclose(got[:, 2], [40 - 16 + STAND, 24 - 16 + STAND])  # on the pads
    np.testing.assert_allclose(standing(hull, [[0, 0, 40]], pad=False)[:, 2], [STAND])
    item = standing(hull, [[0, 0, 100]], item=True)  # the 30-qu item box falls onto the floor
    np.testing.assert_allclose(item[0], [0, 0, 15 + DIST_EPSILON - 15 + 24])


@pytest.fixture(scope="module")
def icity(maps_dir):
    bsp = open_bsp((maps_dir / "icity.bsp").read_bytes(), "icity")
    ents, _ = parse_entities(bsp)
    hull = load_hull(bsp)
    return hull, build_mesh(bsp, ents, False), build_navgraph(hull, build_mesh(bsp, ents, False))


@pytest.mark.maps
def test_every_node_fits_and_stands_on_a_floor(icity):
    hull, _, g = icity
    here = box_trace(hull, g.xyz, g.xyz)
    assert not here.startsolid.any()
    down = box_trace(hull, g.xyz, g.xyz - [0, 0, 1])
    assert (down.fraction < 1).all() and (down.normal[:, 2] >= 0.7).all()
    sizes = np.bincount(g.component)
    assert (np.diff(sizes) <= 0).all() and sizes[0] > 0.5 * len(g.xyz)
    # icity's 8 ladder brushes, stacked in pairs: 4 ladders, each climbed whole
    assert len(ladder_boxes(hull)) == 4 and (g.kind == 5).any()


@pytest.mark.maps
def test_the_graph_repeats(icity):
    hull, mesh, g = icity
    again = build_navgraph(hull, mesh)
    assert np.array_equal(again.xyz, g.xyz) and np.array_equal(again.src, g.src)
    assert np.array_equal(again.kind, g.kind)


def test_jump_speed_is_the_arc_the_jump_was_checked_with():
    from stages.maps.navmoves import RUN_SPEED, jump_speed
    # back to the take-off height after n commands: 270 n - 10 n (n + 1) <= 0 -> n = 26 (0.65 s)
    assert jump_speed(96.0, 0.0) == pytest.approx(96 / 0.65)
    assert jump_speed(96.0, 0.0, run_up_s=0.0625) == pytest.approx(96 / 0.7125)
    assert jump_speed(400.0, 0.0) == RUN_SPEED            # too far for the arc: at most a run
    assert jump_speed(64.0, 50.0) == RUN_SPEED            # onto a ledge: up, then across
    assert jump_speed(64.0, -38.0) < jump_speed(64.0, 0.0)  # a longer fall: slower across


@pytest.mark.maps
def test_a_climb_starts_where_the_graph_traced_it_not_nearest_its_start(maps_dir):
    """City's pole at (760-768, 512-520), z 0-384, has landings beside it at 176 and 304 and
    its top floor at 408. From the landing at (800, 512, 304) the side nearest the start is
    +x, where the floor above overhangs: a box climbing there stops under it, at 336. The graph's
    climb to (800, 512, 408) was traced from the +y corner, and ``climb_spot`` gives that
    spot, the first of the graph's order (sides nearest the start, then the end) whose box
    traces go; a client climbing from there reaches the top."""
    from stages.maps.navgraph import climb_spot

    hull = load_hull(open_bsp((maps_dir / "city.bsp").read_bytes(), "city"))
    boxes = ladder_boxes(hull)
    k = int(np.argmin(np.abs(boxes[:, 0, :2] - [760.0, 512.0]).sum(axis=1)))
    pole = boxes[k]
    assert pole[0].tolist() == [760.0, 512.0, 0.0] and pole[1].tolist() == [768.0, 520.0, 384.0]
    a, b = np.array([800.0, 512.0, 304.03125]), np.array([800.0, 512.0, 408.03125])
    spot = climb_spot(hull, pole, a, b)
    assert spot is not None and spot.tolist() == [784.5, 536.5]
    nearest = np.array([784.5, 512.0])  # the start's side
    up = box_trace(hull, np.array([[*nearest, a[2]], [*spot, a[2]]]),
                   np.array([[*nearest, b[2] + 1], [*spot, b[2] + 1]]))
    assert up.endpos[0, 2] < 340.0 and up.fraction[1] == 1.0  # blocked at 336 there, clear here
    assert climb_spot(hull, pole, a, np.array([800.0, 512.0, 5000.0])) is None  # no such climb
