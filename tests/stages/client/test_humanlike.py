"""humanlike: a scripted player on an L-shaped route, moved as its commands wish (no game):
it reaches the goal, curves through the corner instead of passing it on a straight line,
slows there, turns its view with a lag (capped per frame) while the moves keep the heading,
pauses when asked to, repeats itself for one seed and not for another."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stages.client.bot import JUMP_SPLIT, JUMP_UP, RUN, Goal, Perception
from stages.client.humanlike import HumanLike, HumanParams
from stages.client.navigate import Navigator

STEP = 32.0
LEG = 20  # nodes per leg: (0, 0) -> (640, 0) -> (640, 640)
CORNER = np.array([LEG * STEP, 0.0, 0.0])


def _route_nodes() -> np.ndarray:
    xs = [[i * STEP, 0.0, 0.0] for i in range(LEG + 1)]
    ys = [[LEG * STEP, j * STEP, 0.0] for j in range(1, LEG + 1)]
    return np.array(xs + ys)


def _nav(kinds=lambda i: "walk") -> Navigator:
    xyz = _route_nodes()
    n = len(xyz)
    src = [i for i in range(n - 1)] + [i + 1 for i in range(n - 1)]
    dst = [i + 1 for i in range(n - 1)] + [i for i in range(n - 1)]
    length = np.linalg.norm(xyz[dst] - xyz[src], axis=1)
    return Navigator(xyz, np.array(src), np.array(dst), length, [kinds(i) for i in src])


def _me(xyz, yaw, frame) -> Perception:
    return Perception(frame, np.asarray(xyz, float), np.zeros(3), 0.0, yaw, (0, 0, 0), 0, 100, 0,
                      None)


def _drive(seed=0, params=HumanParams(), frames=400):
    """Frames of (origin, command) with the player moved exactly as each command wishes."""
    goal = Goal("Shells", tuple(_route_nodes()[-1]))
    h = HumanLike(_nav(), np.random.default_rng(seed), [goal], params)
    h.reset([goal])
    pos, yaw, out = np.zeros(3), 0.0, []
    for f in range(frames):
        h.observe(_me(pos, yaw, f))
        cmd = h.command()
        yaw = cmd.yaw
        y = math.radians(yaw)
        wish = (cmd.forward * np.array([math.cos(y), math.sin(y), 0.0])
                + cmd.side * np.array([math.sin(y), -math.cos(y), 0.0]))
        out.append((pos.copy(), cmd, wish))
        pos = pos + wish * 0.1
        if np.hypot(*(pos - goal.origin)[:2]) < 16:
            break
    return out


def test_it_reaches_the_goal_through_a_curve_not_the_corner():
    run = _drive()
    end = run[-1][0] + run[-1][2] * 0.1
    assert np.hypot(*(end - _route_nodes()[-1])[:2]) < 16
    pts = np.array([p for p, _, _ in run])
    # the route's polyline: y = 0 up to the corner, then x = 640; the path keeps within a grid
    # step of it, and cuts the corner (it never reaches the corner node itself)
    before = np.abs(pts[:, 1]) + (pts[:, 0] > CORNER[0]) * 1e9  # off the first leg
    off = np.minimum(before, np.abs(pts[:, 0] - CORNER[0]))
    assert off.max() < STEP
    assert np.hypot(*(pts - CORNER)[:, :2].T).min() > 4.0


def test_it_slows_for_the_corner_and_runs_on_the_straight():
    p = HumanParams(run_share=1.0, pause_per_s=0.0, start_s=(0.0, 0.0))
    run = _drive(params=p)
    speed = np.array([np.hypot(*w[:2]) for _, _, w in run])
    dist = np.array([np.hypot(*(pos - CORNER)[:2]) for pos, _, _ in run])
    straight = speed[(dist > 200) & (np.arange(len(run)) > 5)]
    assert np.allclose(straight, RUN)
    assert speed[dist < 60].min() < RUN - 40  # 90 deg corner: 300 - 140 * 40/130 = 257 at most


def test_the_view_lags_the_motion_and_turns_at_most_max_turn():
    p = HumanParams(pause_per_s=0.0, start_s=(0.0, 0.0))
    run = _drive(params=p)
    yaws = np.array([c.yaw for _, c, _ in run])
    assert np.abs(np.diff(yaws)).max() <= p.max_turn + 1e-9
    lag = []
    for (_, c, w) in run:
        if np.hypot(*w[:2]) > 1:
            heading = math.degrees(math.atan2(w[1], w[0]))
            lag.append(abs((c.yaw - heading + 180) % 360 - 180))
    assert max(lag) > 10.0  # through the corner the view trails where it goes


def test_pauses_stop_it_and_none_when_not_asked():
    calm = HumanParams(pause_per_s=0.0, pause_after_pickup=0.0, start_s=(0.0, 0.0))
    moving = [np.hypot(*w[:2]) for _, _, w in _drive(params=calm)]
    assert min(moving[1:]) > 50
    busy = HumanParams(pause_per_s=2.0, start_s=(0.0, 0.0))
    stopped = [np.hypot(*w[:2]) < 1e-9 for _, _, w in _drive(params=busy)]
    assert sum(stopped) >= 4  # a pause is 0.4 s at least


def test_the_same_seed_gives_the_same_commands():
    def cmds(seed):
        return [(c.yaw, c.pitch, c.forward, c.side) for _, c, _ in _drive(seed)]

    assert cmds(3) == cmds(3)
    assert cmds(3) != cmds(4)


def test_a_jump_leg_is_made_as_the_graph_checked_it():
    nav = _nav(lambda i: "jump" if i == 2 else "walk")  # the move 2 -> 3 is a jump
    goal = Goal("Shells", tuple(_route_nodes()[-1]))
    h = HumanLike(nav, np.random.default_rng(0), [goal], HumanParams(start_s=(0.0, 0.0)))
    h.reset([goal])
    h.observe(_on([2 * STEP + 1, 0, 0], 0))  # on node 2, running along the jump's line
    cmd = h.command()
    assert (cmd.split, cmd.up, cmd.forward, cmd.side) == (JUMP_SPLIT, JUMP_UP, RUN, 0.0)


def test_a_ladder_is_faced_into_its_brush_until_above_its_top():
    ladder = np.array([[[100.0, -32, 0], [108, 32, 300]]])  # a ladder face at x = 100
    h = HumanLike(_nav(), np.random.default_rng(0), [], ladders=ladder)
    d = np.array([-60.0, 40.0, 200.0])  # the route's top node: behind and aside, above
    h.last = _me([80, 10, 100], 0.0, 0)
    assert h._onto_ladder(d)[:2].tolist() == [20.0, 0.0]  # straight into the brush
    h.last = _me([104, 10, 296], 0.0, 0)  # over its top: on to the route point
    assert h._onto_ladder(d).tolist() == d.tolist()
    h.last = _me([300, 10, 100], 0.0, 0)  # no ladder near
    assert h._onto_ladder(d).tolist() == d.tolist()


def _on(xyz, frame, ground=True, speed=300.0):
    return Perception(frame, np.asarray(xyz, float), np.array([speed, 0.0, 0.0]), 0.0, 0.0,
                      (0, 0, 0), 0, 100, 0, None, ground)


def _jumper():
    nav = _nav(lambda i: "jump" if i == 2 else "walk")  # the move 2 -> 3 is a jump
    goal = Goal("Shells", tuple(_route_nodes()[-1]))
    h = HumanLike(nav, np.random.default_rng(0), [goal], HumanParams(start_s=(0.0, 0.0)))
    h.reset([goal])
    return h


def test_a_jump_takes_off_at_its_start_node_not_before():
    h = _jumper()
    h.observe(_on([STEP + 4, 0, 0], 0))  # heading for node 2, the jump's start: run up
    cmd = h.command()
    assert (cmd.up, cmd.forward, h.speed) == (0.0, RUN, RUN)
    h.observe(_on([2 * STEP - 18, 0, 0], 1))  # node 2 passed (20 qu), 18 qu short of it
    assert h._kind() == "jump" and h.command().up == 0.0
    h.observe(_on([2 * STEP - 10, 0, 0], 2))  # within half a frame's run of it: take off
    assert h.command().up == JUMP_UP


def test_a_failed_take_off_is_released_then_pressed_again():
    h = _jumper()
    ups = []
    for f in range(5):  # it stays at the ledge's foot on the ground: the jump did not carry it
        h.observe(_on([2 * STEP + 2, 0, 0], f, speed=0.0))
        ups.append(h.command().up)
    # stopped two frames: it takes off; pmove jumps again only after a release
    assert ups == [0.0, 0.0, JUMP_UP, 0.0, JUMP_UP]
    h.observe(_on([2 * STEP + 20, 0, 30], 5, ground=False))  # in the air: nothing to press
    assert h.command().up == 0.0


def test_a_jump_is_run_up_to_along_its_line_and_not_taken_off_slow():
    h = _jumper()
    h.clear = lambda a, b: True  # room everywhere
    h.observe(_on([2 * STEP - 47, 10, 0], 0, speed=0.0))  # behind the start, off the line
    assert h._point().tolist() == [2 * STEP - 40, 0.0, 0.0]  # first back onto the line
    h.observe(_on([2 * STEP - 36, 2, 0], 1))
    assert h._point().tolist() == [2 * STEP, 0.0, 0.0]  # on the line: run at the start
    h.observe(_on([2 * STEP - 10, 0, 0], 2, speed=120.0))  # at the start, but slow
    assert h._kind() == "jump" and h.command().up == 0.0
    h.observe(_on([2 * STEP + 2, 0, 0], 3))
    assert h.command().up == JUMP_UP


def test_a_run_up_ends_where_the_floor_behind_the_jump_still_holds_a_box():
    # city's jump off the top of the pole ladder at (764, 516): the floor ends 32-40 qu
    # behind its start, and a run-up 40 qu back lay in the air over the ladder's foot
    h = _jumper()
    start = 2 * STEP
    # walkable's sense: no wall on the way, floor under the middle (here: 34 qu back at most)
    h.clear = lambda a, b: (a[0] + b[0]) / 2 >= start - 34.0
    h.observe(_on([start - 20, 12, 0], 0, speed=0.0))
    assert h._point().tolist() == [start - 32, 0.0, 0.0]  # not start - 40: no floor there
    assert h.run_up_short and h.run_up_stop


def test_a_run_up_come_at_across_the_jumps_line_is_stopped_on_first():
    # urbanjungle's Machinegun jump: its run-up point lies 32 qu across the line from the
    # node before, on a ramp's crest; a run at it carried the player on over the crest
    h = _jumper()
    h.clear = lambda a, b: True
    h.observe(_on([2 * STEP - 30, 24, 0], 0, speed=0.0))  # beside the start, off the line
    assert h._point().tolist() == [2 * STEP - 40, 0.0, 0.0]
    h.observe(_on([2 * STEP - 36, 2, 0], 1))  # at the run-up point, but running
    assert h._point().tolist() == [2 * STEP - 40, 0.0, 0.0]  # stop on it first
    assert h.command().forward < 0.1 * RUN  # coming to a stop (4 x 4.5 qu: 18 qu/s)
    h.observe(_on([2 * STEP - 38, 1, 0], 2, speed=20.0))  # stopped on it
    assert h._point().tolist() == [2 * STEP, 0.0, 0.0]  # now run at the start


def test_a_deep_drop_is_walked_off_slowly_and_steered_onto_its_node():
    # urbanjungle's Machinegun ledge, 242 qu below the floor above and 32 qu out: a run off
    # the edge landed 260 qu from it; pmove's air control brakes only 300 qu/s a second
    xyz = np.array([[0.0, 0, 0], [32, 0, 0], [64, 0, -242]])
    nav = Navigator(xyz, np.array([0, 1]), np.array([1, 2]), np.array([32.0, 244]),
                    ["walk", "drop"])
    goal = Goal("Machinegun", tuple(xyz[-1]))
    h = HumanLike(nav, np.random.default_rng(0), [goal], HumanParams(start_s=(0.0, 0.0)))
    h.reset([goal])
    h.observe(_on([36, 0, 0], 0))  # past node 1, running at 300 qu/s on to the edge
    assert h._kind() == "drop"
    cmd = h.command()  # 28 qu to go in the 0.78 s of the fall: 60 qu/s at least
    assert math.hypot(cmd.forward, cmd.side) == pytest.approx(60.0)
    h.observe(_on([60, 0, -100], 1, ground=False))  # falling at 300 qu/s, 4 qu short
    cmd = h.command()  # full air control against the run: the move points backwards
    yaw = math.radians(cmd.yaw)
    move_x = cmd.forward * math.cos(yaw) + cmd.side * math.sin(yaw)
    assert move_x == pytest.approx(-RUN)
    # over the node already, still up on a pad: on along the leg, off the pad's edge
    h.observe(_on([64, 0, 0], 2, speed=0.0))
    cmd = h.command()
    assert cmd.forward * math.cos(math.radians(cmd.yaw)) > 0


def test_a_ladder_top_is_passed_only_at_its_height():
    xyz = np.array([[0.0, 0, 0], [8, 0, 200], [40, 0, 200]])
    nav = Navigator(xyz, np.array([0, 1]), np.array([1, 2]), np.array([200.0, 32]),
                    ["ladder", "walk"])
    goal = Goal("Shells", (40.0, 0.0, 200.0))
    h = HumanLike(nav, np.random.default_rng(0), [goal], HumanParams(start_s=(0.0, 0.0)))
    h.reset([goal])
    h.observe(_on([0, 0, 0], 0))  # at the ladder's foot
    h.command()
    h.observe(_on([4, 0, 170], 1))  # 30 qu below the top node, right under it
    assert h._kind() == "ladder" and h.command().up > 0  # still climbing
    h.observe(_on([6, 0, 195], 2))
    assert h._kind() == "walk"  # off the top, on to the next node


def test_a_failed_leg_is_noted_and_the_next_route_goes_another_way():
    # a square: 1 -> 3 by a jump, or back 1 -> 0 -> 2 -> 3 by longer walks
    xyz = np.array([[0.0, 0, 0], [64, 0, 0], [0, 96, 0], [64, 96, 0]])
    src, dst = np.array([0, 1, 1, 0, 2]), np.array([1, 0, 3, 2, 3])
    length = np.linalg.norm(xyz[dst] - xyz[src], axis=1) * [1, 1, 1, 2, 2]
    nav = Navigator(xyz, src, dst, length, ["walk", "walk", "jump", "walk", "walk"])
    goal = Goal("Shells", tuple(xyz[3]))
    p = HumanParams(start_s=(0.0, 0.0), avoid_qu=1.0)
    h = HumanLike(nav, np.random.default_rng(0), [goal], p)
    h.reset([goal])
    h.observe(_on([64, 0, 0], 0, speed=0.0))
    assert h.route.nodes.tolist() == [1, 3]
    for f in range(1, p.replan_frames + 1):  # it gets nowhere on the jump
        h.observe(_on([64, 0, 0], f, speed=0.0))
        h.command()
    assert [(x["kind"], x["src"], x["dst"], x["why"]) for x in h.failures] == \
        [("jump", 1, 3, "no progress")]
    assert h.route.nodes.tolist() == [1, 0, 2, 3]  # the failed jump priced out


def test_a_leg_that_takes_too_long_times_out():
    p = HumanParams(start_s=(0.0, 0.0), pause_per_s=0.0, replan_frames=10 ** 6)
    goal = Goal("Shells", tuple(_route_nodes()[-1]))
    h = HumanLike(_nav(), np.random.default_rng(0), [goal], p)
    h.reset([goal])
    budget = None
    for f in range(200):  # it walks to and fro short of node 1: progress, then lost again
        x = 2.0 + 6.0 * (f % 2)
        h.observe(_on([x, 0, 0], f, speed=0.0))
        budget = budget or h._leg_budget()
        h.command()
        if h.failures:
            break
    assert h.failures and h.failures[0]["why"] == "timeout" and f == budget + 1


def test_a_pole_is_climbed_from_the_side_the_graph_checked_facing_into_it():
    pole = np.array([[[100.0, 0, 0], [108, 8, 384]]])  # an 8 x 8 qu pole
    xyz = np.array([[104.0, 48, 24], [104, -24, 408]])  # foot on its +y side, top beyond it
    nav = Navigator(xyz, np.array([0]), np.array([1]), np.array([390.0]), ["ladder"])
    goal = Goal("Shells", tuple(xyz[1]))
    h = HumanLike(nav, np.random.default_rng(0), [goal], HumanParams(start_s=(0.0, 0.0)),
                  ladders=pole)
    h.reset([goal])
    h.observe(_on([130, 40, 24], 0))  # beside the foot, off the touching spot (104, 24.5)
    cmd = h.command()
    assert cmd.up == 0.0 and cmd.forward ** 2 + cmd.side ** 2 > 0  # walks to the spot first
    for f, x in enumerate([104.0, 106.0, 102.0], start=1):  # at the spot, drifting sideways
        h.observe(_on([x, 24.5, 100], f))
        cmd = h.command()
        assert cmd.up > 0 and cmd.forward > 0  # up held, pressing into the pole (-y)
        assert abs(wrap(cmd.yaw + 90.0)) < 46.0 * f  # turning to face -y
        y = math.radians(cmd.yaw)
        right = np.array([math.sin(y), -math.cos(y)])
        sideways = (cmd.side * right)[0]  # the side move's x part pulls it back to x = 104
        assert np.sign(sideways) == np.sign(104.0 - x) or x == 104.0
    h.observe(_on([104, 24.5, 390], 4))  # above the pole's top: on to the top node
    assert h._climb() is None


def test_a_climb_to_a_floor_beside_a_pole_stops_over_that_floor_not_at_the_pole_top():
    """City's poles rise to z 384 with floors beside them at 176 and 304; the graph steps
    off at the lowest floor a leg reaches. Up to ``CLIMB_OVER_QU`` over the leg's end
    (``climb_top``) the climb holds up into the pole; over it, the leg falls onto the end:
    the moves push towards it whatever the view (pmove's ladder and air control are too
    weak to turn first), the view turns to it, and a fall below that height is not
    climbed again until the player lands. A leg to the top is climbed to the pole's top,
    and a leg down is not cut."""
    from stages.client.humanlike import CLIMB_OVER_QU, climb_top

    pole = np.array([[[100.0, 0, 0], [108, 8, 384]]])
    foot, floor = np.array([104.0, 48, 24]), np.array([104.0, 48, 176])
    top = 176.0 + CLIMB_OVER_QU
    assert climb_top(foot, floor, 384.0) == top
    assert climb_top(foot, np.array([104.0, -24, 408]), 384.0) == 376.0
    assert climb_top(np.array([104.0, -24, 408]), foot, 384.0) == 376.0  # down: as before
    nav = Navigator(np.array([foot, floor]), np.array([0]), np.array([1]), np.array([152.0]),
                    ["ladder"])
    goal = Goal("Grenades", tuple(floor))
    h = HumanLike(nav, np.random.default_rng(0), [goal], HumanParams(start_s=(0.0, 0.0)),
                  ladders=pole)
    h.reset([goal])
    h.observe(_on([104, 24.5, 24], 0, speed=0.0))  # on the touching spot, stopped
    h.command()
    for f, z in enumerate([120.0, top - 10.0], start=1):  # below the height: up into the pole
        h.observe(_on([104, 24.5, z], f, ground=False, speed=0.0))
        assert h._climb() is not None and h.command().up > 0

    def towards_floor(cmd):  # the wish's part along +y, from the floor's side of the pole
        y = math.radians(cmd.yaw)
        return cmd.forward * math.sin(y) - cmd.side * math.cos(y)

    h.view = [0.0, -90.0]  # facing the pole (-y)
    h.observe(_on([104, 24.5, top + 5.0], 3, ground=False, speed=0.0))  # over it: off
    assert h._climb() is None
    cmd = h.command()
    assert cmd.up == 0.0 and towards_floor(cmd) > 100.0  # pushing for the floor while
    assert abs(abs(wrap(cmd.yaw + 90.0)) - 45.0) < 1.0  # the view turning from the pole,
    #                                                    45 degrees a frame
    for f, z in enumerate([top - 2.0, 195.0, 185.0, 178.0], start=4):  # falling, under it
        h.observe(_on([104, 26, z], f, ground=False, speed=0.0))
        assert h._climb() is None  # not back to the pole
        cmd = h.command()
        assert cmd.up == 0.0 and towards_floor(cmd) > 0.0
    assert abs(wrap(cmd.yaw - 90.0)) < 1.0  # facing the floor (+y)
    h.observe(_on([104, 24.5, 24], 8, speed=0.0))  # missed it: back at the foot,
    h.observe(_on([104, 24.5, 40], 9, ground=False, speed=0.0))  # it climbs again
    assert h._climb() is not None and h.command().up > 0


def wrap(deg):
    return (deg + 180.0) % 360.0 - 180.0


def _down_jumper(drop_qu=240.0):
    """A route that runs 0 -> 1 -> 2 along x and jumps off node 2 onto node 3, 46 qu on and
    ``drop_qu`` below (urbanjungle's jumps onto the Machinegun ledge: 45 across, 240 down)."""
    xyz = np.array([[0.0, 0, 0], [32, 0, 0], [64, 0, 0], [110, 0, -drop_qu]])
    src, dst = np.array([0, 1, 2]), np.array([1, 2, 3])
    nav = Navigator(xyz, src, dst, np.linalg.norm(xyz[dst] - xyz[src], axis=1),
                    ["walk", "walk", "jump"])
    goal = Goal("Machinegun", tuple(xyz[-1]))
    h = HumanLike(nav, np.random.default_rng(0), [goal], HumanParams(start_s=(0.0, 0.0)))
    h.reset([goal])
    return h


def _moving(xyz, frame, velocity, ground=True):
    return Perception(frame, np.asarray(xyz, float), np.asarray(velocity, float), 0.0, 0.0,
                      (0, 0, 0), 0, 100, 0, None, ground)


def test_a_jump_far_down_is_made_at_its_arcs_speed_and_steered_onto_its_landing():
    """The graph checked the hop 46 qu across and 240 down at 38 qu/s (``jump_speed``): it is
    run at and taken off at 80 (``MIN_TAKE_OFF_SPEED``, above 1.2 x 38), not at a jump's 300,
    which lands 350 qu on; in the air the moves brake towards the velocity whose fall lands on
    the node. A jump to a floor 40 qu down is made at full speed, as before."""
    from stages.client.humanlike import MIN_TAKE_OFF_SPEED, drop_velocity
    from stages.maps.navmoves import jump_speed

    assert jump_speed(46.0, -240.0) < MIN_TAKE_OFF_SPEED / 1.2
    h = _down_jumper()
    h.observe(_moving([36, 0, 0], 0, [80, 0, 0]))  # past node 1: the run-up to the jump
    h.command()
    assert h._kind(1) == "jump" and h.speed == MIN_TAKE_OFF_SPEED
    h.observe(_moving([60, 0, 0], 1, [80, 0, 0]))  # at the jump's start, at that speed
    cmd = h.command()
    assert h._kind() == "jump" and cmd.up == JUMP_UP
    assert math.hypot(cmd.forward, cmd.side) == pytest.approx(MIN_TAKE_OFF_SPEED)
    h.observe(_moving([90, 0, -100], 2, [150, 0, -200], ground=False))  # falling too fast
    cmd = h.command()
    want = drop_velocity(np.array([20.0, 0, -140]), -200.0)
    assert want[0] < 150 and cmd.forward < 0 and cmd.up == 0.0  # braked in the air
    shallow = _down_jumper(drop_qu=40.0)
    shallow.observe(_moving([60, 0, 0], 0, [300, 0, 0]))
    cmd = shallow.command()
    assert (cmd.up, cmd.forward) == (JUMP_UP, RUN)
