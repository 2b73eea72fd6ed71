"""Table 1 of the arena's paper protocol: outcomes read from a demo, the table, the report,
the task bots' situation and their goals on the map."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import polars as pl

from stages.client.bot import JUMP_SPLIT, BotParams
from stages.client.knowledge import Knowledge
from stages.client.mappoints import MapEntity
from stages.client.paper_table import STAND_IN, demo_outcome, render, table1_rows
from stages.client.paperbot import (FLAT_TO_PEAK, TaskBot, TaskKnowledge, goal_entities,
                                     task_knowledge)
from stages.client.table1 import Task
from stages.learn.potential_field import Step


def _item(cls, x, y, z=0.0):
    return MapEntity(cls, float(x), float(y), float(z), 0.0, 0)


SHELLS, RAIL = _item("ammo_shells", 0, 0), _item("weapon_railgun", 1000, 0)


def _demo(picks):
    """A demo's frames (the player walks +x 10 qu a frame from x=0, frame 10 at 1.0 s) and its
    pickup events ``[(frame, item)]``."""
    n = 200
    frames = pl.DataFrame({"frame": np.arange(10, 10 + n), "time_s": np.arange(10, 10 + n) * 0.1,
                           "origin_x": np.arange(n) * 10.0, "origin_y": np.zeros(n),
                           "origin_z": np.zeros(n)})
    events = pl.DataFrame({"frame": [f for f, _ in picks], "kind": ["pickup"] * len(picks),
                           "item": [i for _, i in picks]},
                          schema={"frame": pl.Int64, "kind": pl.String, "item": pl.String})
    return frames, events


def test_demo_outcome_in_order_at_the_goals_within_the_limit():
    # Railgun first (out of order: no goal yet), Shells at x=20 (near), Railgun at x=1000
    frames, events = _demo([(11, "Railgun"), (12, "Shells"), (110, "Railgun")])
    out = demo_outcome(frames, events, (SHELLS, RAIL), limit_s=60)
    assert out == {"solved": True, "goals_reached": 2, "time_s": 10.0}  # frame 110 - frame 10
    assert demo_outcome(frames, events, (SHELLS, RAIL), limit_s=9.9)["solved"] is False
    # a Shells picked up 300 qu from the goal's entity is another box: no goal
    frames2, events2 = _demo([(40, "Shells"), (110, "Railgun")])
    out2 = demo_outcome(frames2, events2, (SHELLS, RAIL), limit_s=60)
    assert out2 == {"solved": False, "goals_reached": 0, "time_s": None}
    assert demo_outcome(frames.head(0), events, (SHELLS,), 60)["goals_reached"] == 0


def _runs(rows):
    return pl.DataFrame(rows, schema={"map": pl.String, "run": pl.Int32, "task": pl.Int32,
                                      "spawn": pl.Int32, "solved": pl.Boolean, "time_s": pl.Float64,
                                      "nav_frames": pl.Int32, "model_frames": pl.Int32,
                                      "ended": pl.String, "reached_graph": pl.Boolean,
                                      "reason": pl.String}, orient="row")


def test_table1_rows_one_per_task_times_where_solved():
    tasks = {"m": [Task(0, "demonstrator", (SHELLS, RAIL), 12.0, (10.0, 14.0, 12.0), 3),
                   Task(1, "demonstrator", (RAIL,), 5.0, (5.0,), 4)]}
    runs = _runs([("m", 0, 0, 2, True, 11.0, 5, 95, "solved", True, ""),
                  ("m", 1, 1, 2, False, 120.0, 40, 60, "stuck", False, "stuck on geometry"),
                  ("m", 2, 0, 5, True, 13.0, 0, 100, "solved", True, ""),
                  ("m", 3, 0, 1, False, 120.0, 0, 1200, "time limit", True, "time limit")])
    rows = table1_rows(runs, tasks, n_spawns=4)
    assert [r["task"] for r in rows] == [0, 1]
    a, b = rows
    assert a["spawns"] == [2, 5, 1] and a["times_s"] == [11.0, 13.0, None]
    assert (a["runs"], a["solved"], a["mean_s"]) == (3, 2, 12.0)
    assert a["goal_items"] == ["Shells", "Railgun"] and a["paper_task"] == 3
    assert a["demo_mean_s"] == 12.0 and a["held_out_s"] == 12.0
    assert (b["runs"], b["solved"], b["mean_s"], b["times_s"]) == (1, 0, None, [None])

    hum = pl.DataFrame({"map": ["m"], "reference": ["demonstrator"], "metric": ["speed"],
                        "ks": [0.25], "w1": [12.0], "n_bot": [10], "n_human": [20]})
    md = render(rows, runs, hum, 4, "paper", [])
    assert "## m" in md and "Runs solved: 2 / 4 (0.50)" in md and STAND_IN in md
    row = "| 0 | Shells > Railgun | 11.0 | 13.0 | - | not run | 2 / 3 | 10.0, 14.0, 12.0 | 12.0 |"
    assert row in md
    assert "by the model: 1455" in md and "of them ended stuck on geometry: 1" in md
    assert "| speed | 0.250 |" in md and "against the human demos (guides): no such demos" in md
    assert "- 1 x stuck on geometry" in md


def test_goal_entities_nearest_of_the_name_near_the_spot():
    other = _item("ammo_shells", 2000, 0)
    found = goal_entities(("Shells", "Railgun", "Cells"),
                          np.array([[1950.0, 0, 0], [1000, 50, 0], [0, 0, 0]]),
                          [SHELLS, other, RAIL])
    assert found[0].entity == other and found[1].entity == RAIL
    assert found[2].entity is None and "no Cells" in found[2].note
    assert goal_entities(("Shells",), np.array([[900.0, 0, 0]]), [SHELLS, other])[0].entity is None


class _Field:
    coords_ = np.array([[0.0, 0, 0], [100.0, 0, 0]])

    def reset(self):
        pass


def test_task_bot_situation_is_its_progress_on_the_task():
    base = Knowledge(SimpleNamespace(potential_field=_Field(), policy=None), "m", _Field.coords_)
    k = task_knowledge(base, _Field(), None, 3, {"map": "m"})
    assert isinstance(k, TaskKnowledge) and k.waypoints.shape == (2, 3)
    bot = TaskBot(k)
    bot.reset(["a", "b", "c"])
    assert k.situation(100, 0, set()) == 0
    bot.goals = ["b", "c"]  # the player popped the first goal: its pickup at the goal
    assert k.situation(100, 0, {"Railgun"}) == 1
    bot.goals = []
    assert k.situation(5, 0, set()) == 2  # the last phase's field until the run ends


def test_task_bot_stuck_near_its_goal_routes_to_the_item_not_the_waypoint():
    from stages.client.bot import Goal
    from stages.client.navigate import Navigator

    from test_bot import LineField, _me

    field_ = LineField()
    base = Knowledge(SimpleNamespace(potential_field=field_, policy=None), "line", field_.coords_)
    k = task_knowledge(base, field_, None, 1, {})
    # the Railgun lies on a ledge beside waypoint 1 (100, 0): the map's graph jumps up to it
    pts = np.array([[0.0, 0, 0], [100, 0, 0], [150, 60, 64], [200, 0, 0]])
    k.nav = Navigator(pts, np.array([0, 1, 1, 3]), np.array([1, 2, 3, 1]),
                      np.array([100.0, 100, 100, 100]), ["walk", "jump", "walk", "walk"])
    bot = TaskBot(k, BotParams(motion="direct", replan_frames=3))
    bot.reset([Goal("Railgun", (150.0, 60.0, 64.0))])
    bot.observe(_me(60, 0, 0.0))
    for _ in range(5):  # no progress: stuck 90 qu from the goal
        bot.command()
        bot.observe(_me(60, 0, 0.0))
    assert bot.log.flags.get("goal_route", 0) >= 1 and bot.driving
    # the route is the leg driver's (the demonstrator's moves), to the item, with the jump
    route = bot.driver.route
    assert route.points[-1].tolist() == [150, 60, 64] and "jump" in route.kinds
    assert bot.driver._kind() == "jump"  # the leg 1 -> 2 onto the ledge
    assert bot.command().split == JUMP_SPLIT  # a jump as the graph's: 25-ms usercmds
    assert bot.log.nav_frames >= 1
    kf = task_knowledge(base, LineField(), None, 1, {})
    kf.nav = k.nav  # before the bot: its leg driver is made from the knowledge's navigator
    far = TaskBot(kf, BotParams(motion="direct", replan_frames=3))
    assert far.driver is not None
    far.reset([Goal("Railgun", (1500.0, 60.0, 64.0))])  # far beyond GOAL_ROUTE_QU: the waypoint
    far.observe(_me(60, 0, 0.0))
    for _ in range(5):
        far.command()
        far.observe(_me(60, 0, 0.0))
    assert "goal_route" not in far.log.flags


def _ledge_bot(failed=None):
    """A task bot on the line field whose navigation jumps 1 -> 2 onto a ledge (the Railgun's)."""
    from stages.client.navigate import Navigator

    from test_bot import LineField

    field_ = LineField()
    base = Knowledge(SimpleNamespace(potential_field=field_, policy=None), "line", field_.coords_)
    base.nav = Navigator(np.array([[0.0, 0, 0], [100, 0, 0], [150, 60, 64], [200, 0, 0]]),
                         np.array([0, 1, 1, 3]), np.array([1, 2, 3, 1]),
                         np.array([100.0, 100, 100, 100]), ["walk", "jump", "walk", "walk"])
    k = task_knowledge(base, field_, None, 1, {}, failed=failed)
    return TaskBot(k, BotParams(motion="direct")), k


def test_task_bot_failed_moves_reach_the_maps_list_after_its_life_once_each():
    from stages.client.bot import Goal

    from test_bot import _me

    shared = [(3, 1)]  # an earlier life's failure
    bot, k = _ledge_bot(shared)
    bot.reset([Goal("Railgun", (150.0, 60.0, 64.0))])
    me = _me(60, 0, 0.0)
    assert bot._drive(me, np.array([150.0, 60, 64]))
    assert (3, 1) in bot.driver.failed_edges  # priced out from the start of the life
    assert bot.driver.leg()["kind"] == "jump"  # on the jump 1 -> 2
    bot.driver._failed(me, "no progress")
    assert bot._drive(me, np.array([150.0, 60, 64]))  # a new route: the life's failure stays
    assert (1, 2) in bot.driver.failed_edges
    assert bot.driver.leg()["dst"] == 2
    bot.driver._failed(me, "no progress")  # the same move failed again
    assert shared == [(3, 1)]  # the map's list is untouched during the life
    bot.life_over()
    assert shared == [(3, 1), (1, 2)] and k.failed is shared  # merged once each
    bot.life_over()
    assert shared == [(3, 1), (1, 2)]
    nxt, _ = _ledge_bot(shared)
    nxt.reset([])
    assert nxt._life_failed == shared and nxt._life_failed is not shared


def test_task_bot_hands_back_to_the_model_after_drive_fails_failed_moves():
    from stages.client.bot import Goal
    from stages.client.paperbot import DRIVE_FAILS

    from test_bot import _me

    bot, k = _ledge_bot()
    bot.reset([Goal("Railgun", (150.0, 60.0, 64.0))])
    me = _me(60, 0, 0.0)
    bot.situation = k.situation(me.health, me.armor, set())
    assert bot._drive(me, np.array([150.0, 60, 64]))
    # each frame the leg driver fails its move (and keeps its route): the only way left
    bot.driver.observe = lambda p: bot.driver.failures.append({"kind": "jump"})
    for _ in range(DRIVE_FAILS - 1):
        bot.observe(me)
        assert bot.driving and bot.driver.route is not None
    bot.observe(me)
    assert not bot.driving and bot.log.flags["failed_jump"] == DRIVE_FAILS
    assert bot.node == k.nearest_waypoint(me.origin)  # the model steers from where it is


def test_task_bot_drives_a_ladder_leg_facing_into_the_ladder():
    from stages.client.navigate import Navigator

    from test_bot import LineField, _me

    field_ = LineField()
    base = Knowledge(SimpleNamespace(potential_field=field_, policy=None), "line", field_.coords_)
    base.nav = Navigator(np.array([[0.0, 0, 0], [20, 50, 300]]), np.array([0]), np.array([1]),
                         np.array([300.0]), ["ladder"])
    ladder = np.array([[[100.0, -32, 0], [108, 32, 300]]])  # a ladder face at x = 100
    bot = TaskBot(task_knowledge(base, field_, None, 1, {}, ladders=ladder),
                  BotParams(motion="direct"))
    bot.reset([])
    bot.view = (0.0, 0.0)
    assert bot._drive(_me(80, 10, 0.0, z=100), np.array([20.0, 50, 300]))
    cmd = bot.command()
    # the route point lies behind (yaw 146); the ladder's brush straight ahead (yaw 0)
    assert abs(cmd.yaw) < 1e-9 and cmd.forward > 0 and cmd.up > 0
    plain = TaskBot(task_knowledge(base, field_, None, 1, {}), BotParams(motion="direct"))
    plain.reset([])
    plain.view = (0.0, 0.0)
    assert plain._drive(_me(80, 10, 0.0, z=100), np.array([20.0, 50, 300]))
    assert plain.command().yaw == 45.0  # no ladder brush: at the point, 45 degrees a frame


class _FlatField:
    """A field on a corridor 0-1-2-3 rising to its peak at 3, and a flat branch 4-5 off 0
    (potentials equal there): its own step from 4 goes on to 5 (the first exit)."""

    coords_ = np.array([[0.0, 0, 0], [100, 0, 0], [200, 0, 0], [300, 0, 0],
                        [0, 100, 0], [0, 200, 0]])
    exits = {0: [1, 4], 1: [0, 2], 2: [1, 3], 3: [2], 4: [5, 0], 5: [4]}

    def __init__(self):
        self.potentials_ = np.array([[0.5, 2.0, 3.0, 4.0, 0.5, 0.5]])
        hops = {0: 3, 1: 2, 2: 1, 3: 0, 4: 4, 5: 5}  # edges to the peak
        self.dn_ = np.tile(np.array([float(hops[i]) for i in range(6)])[:, None], (1, 6))

    def reset(self):
        pass

    def potentials(self, s):
        return self.potentials_[s]

    def neighbours(self, node):
        return np.array(self.exits[node])

    def situation_index(self, situation):
        return 0, ""

    def step(self, node, situation):
        return Step(int(self.exits[node][0]), "")


def _field_bot(f, **knowledge) -> TaskBot:
    """A one-goal task bot on the fake field ``f`` (its waypoints ``f.coords_``), moved directly;
    ``knowledge``: more of ``task_knowledge``'s arguments (the map's ladders...)."""
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    return TaskBot(task_knowledge(base, f, None, 1, {}, **knowledge), BotParams(motion="direct"))


def test_task_bot_on_a_flat_field_steps_towards_the_fields_peak():
    from test_bot import _me

    f = _FlatField()
    bot = _field_bot(f)
    bot.reset([])
    bot.observe(_me(0, 100, 0.0))  # on node 4: no exit rises; the field's own step says 5
    assert bot.node == 4 and bot.target == 0 and bot.log.flags[FLAT_TO_PEAK] == 1
    bot.node = 1
    bot._step(0)  # on the corridor the field rises (to 2): its own step stands
    assert bot.target == 0 and bot.log.flags[FLAT_TO_PEAK] == 1  # exits[1][0]: the field's
    bot.node = 2
    bot._step(0)
    assert bot.target == 1 and bot.log.flags[FLAT_TO_PEAK] == 1


def test_the_task_bots_map_moves_are_read_from_the_real_maps_bsp(maps_dir):
    """urbanjungle's guide is a ladder guide: its BSP has ladder brushes, boxes lo < hi; a jump
    onto a ledge 80 qu up is one a client cannot make (priced out), a walk is never judged."""
    from stages.arena_paper import map_moves, unmakeable
    from stages.client.navigate import Navigator

    moves = map_moves((maps_dir / "urbanjungle.bsp").read_bytes())
    assert len(moves.ladders) > 0 and (moves.ladders[:, 0] < moves.ladders[:, 1]).all()
    assert moves.clear is not None
    nav = Navigator(np.array([[0.0, 0, 0], [10, 0, 0], [20, 0, 80]]), np.array([0, 1]),
                    np.array([1, 2]), np.array([10.0, 82.0]), ["walk", "jump"])
    assert unmakeable(moves, nav) == [(1, 2)]
    # run-up room (the hull's test): beside spawn 3 (3872, 1376, -456), a wall 32 qu east; a
    # flat 100-qu jump west has that wall where its 40-qu run-up (RUN_UP_QU) would be, one
    # north has open floor behind; a 40-qu hop west is short enough to need none
    from stages.client.demonstrator import STANDING_JUMP_QU
    from stages.client.humanlike import RUN_UP_QU
    from stages.maps.collision import box_trace

    a = np.array([3880.0, 1376.0, -456.0])
    east, south = box_trace(moves.hull, np.stack([a, a]), np.stack([a + [RUN_UP_QU, 0, 0],
                                                                    a - [0, RUN_UP_QU, 0]])).fraction
    assert east < 1.0 and south == 1.0  # the premise: walled behind the west jump, open north's
    assert 40.0 <= STANDING_JUMP_QU < 100.0
    nav = Navigator(np.array([a, a - [100, 0, 0], a + [0, 100, 0], a - [40, 0, 0]]),
                    np.array([0, 0, 0]), np.array([1, 2, 3]), np.array([100.0, 100, 40]),
                    ["jump"] * 3)
    assert unmakeable(moves, nav) == [(0, 1)]
    # the demonstrator's graph judged the same: its walks kept, the same jump out
    from stages.client.demonstrator import makeable_jumps
    from stages.maps.navmoves import JUMP, WALK

    g = SimpleNamespace(xyz=nav.xyz, src=np.array([0, 0, 0, 0]), dst=np.array([1, 2, 3, 1]),
                        kind=np.array([JUMP, JUMP, JUMP, WALK]))
    assert makeable_jumps(moves.hull, g).tolist() == [False, True, True, True]


def test_graph_reached_is_the_first_frame_near_a_waypoint_as_the_dense_check():
    from stages.client.play import Life
    from stages.client.table1 import graph_reached

    rng = np.random.default_rng(3)
    wp = rng.uniform(-500, 500, (300, 3)) * [1, 1, 0.3]
    for _ in range(5):
        path = rng.uniform(-600, 600, (400, 3)) * [1, 1, 0.3]
        life = Life(np.zeros(3), 0, path=[(0.1 * i, *q, 0.0, 0.0) for i, q in enumerate(path)])
        d = path[:, None, :] - wp[None]
        dense = np.flatnonzero(((np.hypot(d[..., 0], d[..., 1]) < 48.0)
                                & (np.abs(d[..., 2]) < 56.0)).any(axis=1))
        assert graph_reached(life, wp, 48.0) == (int(dense[0]) if len(dense) else -1)
    # 40 qu off horizontally and 60 qu below: not on the graph; 50 qu below: on it
    life = Life(np.zeros(3), 0, path=[(0.0, 40.0, 0.0, -60.0, 0.0, 0.0),
                                      (0.1, 40.0, 0.0, -50.0, 0.0, 0.0)])
    assert graph_reached(life, np.zeros((1, 3)), 48.0) == 1
    assert graph_reached(Life(np.zeros(3), 0), np.zeros((1, 3)), 48.0) == -1


def test_task_bot_routes_keep_off_the_items_that_would_take_a_goal_out_of_order():
    from stages.client.bot import Goal
    from stages.client.navigate import Navigator

    from test_bot import LineField, _me

    field_ = LineField()
    base = Knowledge(SimpleNamespace(potential_field=field_, policy=None), "line", field_.coords_)
    # two ways from 0 to 2: straight over node 1, or round by node 3 (longer)
    base.nav = Navigator(np.array([[0.0, 0, 0], [100, 0, 0], [200, 0, 0], [100, 150, 0]]),
                         np.array([0, 1, 0, 3]), np.array([1, 2, 3, 2]),
                         np.array([100.0, 100, 180, 180]), ["walk"] * 4)
    shotgun_here, shotgun_there = _item("weapon_shotgun", 200, 0), _item("weapon_shotgun", 100, 0)
    rail = _item("weapon_railgun", 100, 10)
    for items, way in (([], [0, 1, 2]), ([shotgun_here, shotgun_there], [0, 3, 2]),
                       ([shotgun_here, rail], [0, 3, 2])):
        k = task_knowledge(base, field_, None, 2, {}, items=items)
        bot = TaskBot(k, BotParams(motion="direct"))
        bot.reset([Goal("Shotgun", (200.0, 0.0, 0.0)), Goal("Railgun", (100.0, 10.0, 0.0))])
        bot.view = (0.0, 0.0)
        assert bot._drive(_me(0, 0, 0.0), np.array([200.0, 0, 0]))
        # another Shotgun (weapons stay: holding one, the goal's is refused) and the later
        # goal's Railgun lie on node 1: the route goes round
        assert bot.driver.route.nodes.tolist() == way, items


class _ClimbField(_FlatField):
    """A ladder's waypoints: 1 at its foot, 2 and 3 up it, 4 on the floor above, 5 beyond
    and below (a drop): the field rises 0 < 1 < ... < 5."""

    coords_ = np.array([[0.0, 0, 0], [50, 0, 0], [60, 0, 100], [60, 0, 200], [100, 0, 200],
                        [200, 0, 0]])
    exits = {0: [1], 1: [2], 2: [3], 3: [4], 4: [5], 5: [4]}

    def __init__(self):
        self.potentials_ = np.array([[0.0, 1.0, 2.0, 3.0, 4.0, 5.0]])
        self.dn_ = np.zeros((6, 6))


def test_task_bot_climbs_a_target_above_its_floor_by_navigation_to_the_top():
    from stages.client.navigate import Navigator

    from test_bot import _me

    f = _ClimbField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    base.nav = Navigator(np.array([[0.0, 0, 0], [50, 0, 0], [100, 0, 200]]), np.array([0, 1]),
                         np.array([1, 2]), np.array([50.0, 200.0]), ["walk", "ladder"])
    bot = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    assert bot.climb_top(2) == 4  # up the ladder to the floor above, not down the drop to 5
    bot.reset([])
    bot.observe(_me(45, 0, 0.0))  # at the ladder's foot: the field's target 2 is 100 qu up
    assert bot.target == 2 and bot.driving and bot.log.flags["climb_route"] == 1
    assert bot.driver.route.kinds[-1] == "ladder"
    assert bot.driver.route.points[-1].tolist() == [100, 0, 200]
    before = bot.log.nav_frames
    bot.command()
    assert bot.log.nav_frames == before + 1  # a navigation frame, not the model's


def test_task_bot_climbs_to_the_ladders_top_not_a_ledge_across_from_its_rung():
    """Urbanjungle's pit: the field's target is a waypoint partway up a ladder (the demos'
    rungs); with other floors' distance doubled, the nav node nearest it lies on a ledge
    across the pit, reached the long way round. The climb goes to the ladder's top. A
    waypoint in the air away from any ladder (a drop's) keeps its nearest node."""
    from stages.client.navigate import Navigator

    from test_bot import _me

    f = _ClimbField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    # 0 and 1 on the floor; 2 the ladder's top, 140 qu above rung 2's waypoint (60, 0, 100);
    # 3 a ledge 100 qu across at the rung's height, reached by a walk round through 4
    xyz = np.array([[0.0, 0, 0], [50, 0, 0], [60, 0, 240], [60, 100, 95], [-400, 0, 95]])
    base.nav = Navigator(xyz, np.array([0, 1, 1, 0, 4]), np.array([1, 0, 2, 4, 3]),
                         np.array([50.0, 50, 240, 410, 500]),
                         ["walk", "walk", "ladder", "walk", "walk"])
    assert base.nav.nearest([60.0, 0, 100]) == 3  # the ledge, by the weighted distance
    ladder = np.array([[[70.0, -16, -10], [78, 16, 216]]])  # its brush, the top floor at 216
    f.exits = {**f.exits, 2: [1]}  # the rung's ascent ends at it: the climb's point is rung 2
    bot = TaskBot(task_knowledge(base, f, None, 1, {}, ladders=ladder),
                  BotParams(motion="direct"))
    assert bot.climb_top(2) == 2
    bot.reset([])
    bot.observe(_me(45, 0, 0.0))
    assert bot.target == 2 and bot.driving and bot.log.flags["climb_route"] == 1
    assert bot.driver.route.nodes.tolist() == [1, 2]  # up the ladder, not round to the ledge
    assert bot._climb_end(np.array([50.0, 0, 10])).tolist() == [50, 0, 10]  # its nearest
    far = TaskBot(task_knowledge(base, f, None, 1, {}, ladders=ladder + [300, 0, 0]),
                  BotParams(motion="direct"))
    assert far._climb_end(np.array([60.0, 0, 100])).tolist() == [60, 0, 100]  # no ladder near
    low = TaskBot(task_knowledge(base, f, None, 1, {}, ladders=ladder - [0, 0, 150]),
                  BotParams(motion="direct"))
    assert low._climb_end(np.array([60.0, 0, 100])).tolist() == [60, 0, 100]  # above its top


class _PadField(_FlatField):
    """A spawn pad above the floor (urbanjungle's at (-224, 2192), 62 qu up): the demos left
    it (2) for the floor (1), so the field rises from 1 to it; the way on (3) lies on the
    floor. The map has a drop off the pad and no way up onto it."""

    coords_ = np.array([[0.0, 0, 0], [50, 0, 0], [60, 0, 100], [150, 0, 0]])
    exits = {0: [1], 1: [2, 3], 2: [1], 3: [1]}

    def __init__(self):
        self.potentials_ = np.array([[0.0, 1.0, 3.0, 2.0]])
        self.dn_ = np.zeros((4, 4))


def test_task_bot_steps_round_a_target_above_that_navigation_has_no_way_up_to():
    """Urbanjungle's Rocket Launcher > Machinegun > Railgun: the field's step from the ladder's
    top went to the pad's waypoint; no route went up, and the model's walk wedged the bot under
    the pad for the rest of the run (4 of 4 runs stuck, arena 10). The step goes round it."""
    from stages.client.navigate import Navigator
    from stages.client.paperbot import DRIVE_FAILS

    from test_bot import _me

    f = _PadField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    base.nav = Navigator(np.array([[0.0, 0, 0], [50, 0, 0], [60, 0, 100], [150, 0, 0]]),
                         np.array([0, 1, 2, 1, 3]), np.array([1, 0, 1, 3, 1]),
                         np.array([50.0, 50, 100, 100, 100]), ["walk", "walk", "drop", "walk", "walk"])
    bot = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    bot.reset([])
    bot.observe(_me(45, 0, 0.0))  # the field's step from 1 rises to the pad (2), 100 qu up
    assert bot.target == 3 and not bot.driving and bot.log.flags["no_way_up"] == 1
    assert "climb_route" not in bot.log.flags
    bot._step(bot.situation)  # its next step from 1 goes round the pad too
    assert bot.target == 3 and bot.log.flags["no_way_up"] == 2
    wet = TaskBot(task_knowledge(base, f, None, 1, {}, liquid=lambda o: True),
                  BotParams(motion="direct"))
    wet.reset([])
    wet.observe(_me(45, 0, 0.0))  # in water: the graph has no swimming moves, so no proof
    assert wet.target == 2 and "no_way_up" not in wet.log.flags
    bot.reset([])  # a new life forgets it: from elsewhere there may be a way
    bot.node = 1
    bot._step(None)
    assert bot.target == 2
    # with a way up (a ladder), the bot climbs to the pad as before
    base.nav = Navigator(np.array([[0.0, 0, 0], [50, 0, 0], [60, 0, 100], [150, 0, 0]]),
                         np.array([0, 1, 1]), np.array([1, 2, 3]), np.array([50.0, 100, 100]),
                         ["walk", "ladder", "walk"])
    bot = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    bot.reset([])
    bot.observe(_me(45, 0, 0.0))
    assert bot.target == 2 and bot.driving and bot.log.flags["climb_route"] == 1
    assert "no_way_up" not in bot.log.flags
    # the climb's moves keep failing: the model steers again, to the pad still (a failed
    # climb is no proof of no way up: marked so, 3 of city's runs ran out of time)
    bot.driver.observe = lambda p: bot.driver.failures.append({"kind": "ladder"})
    for _ in range(DRIVE_FAILS):
        bot.observe(_me(45, 0, 0.0))
    assert not bot.driving and bot.target == 2 and "no_way_up" not in bot.log.flags


class _DropField(_FlatField):
    """A ledge 240 qu below the floor the bot walks (urbanjungle's Machinegun): waypoints
    0 and 1 on the floor, 2 on the ledge below and out from its edge; the field rises."""

    coords_ = np.array([[0.0, 0, 0], [50, 0, 0], [80, 0, -240]])
    exits = {0: [1], 1: [2], 2: [1]}

    def __init__(self):
        self.potentials_ = np.array([[0.0, 1.0, 2.0]])
        self.dn_ = np.zeros((3, 3))


def test_task_bot_walks_off_to_a_waypoint_far_below_slowly_and_steers_onto_it():
    from stages.client.bot import Perception

    from test_bot import _me

    f = _DropField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    bot = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    bot.reset([])
    bot.observe(_me(45, 0, 0.0))  # by the edge: the field's target 2 lies 240 qu down
    assert bot.target == 2
    cmd = bot.command()  # 35 qu to go in the fall's 0.77 s: 45 qu/s, walked at 60
    assert math.hypot(cmd.forward, cmd.side) == pytest.approx(60.0)
    assert bot.log.flags["drop_steer"] == 1
    # off the edge at full speed, 10 qu short of the ledge's waypoint: brake in the air
    bot.observe(Perception(2, np.array([70.0, 0, -100]), np.array([300.0, 0, 0]), 0.0, 0.0,
                           (0, 0, 0), 0, 100, 0, None, False))
    cmd = bot.command()
    move_x = cmd.forward * math.cos(math.radians(cmd.yaw)) \
        + cmd.side * math.sin(math.radians(cmd.yaw))
    assert move_x == pytest.approx(-300.0)
    g = _DropField()
    g.coords_ = np.array([[0.0, 0, 0], [50, 0, 0], [150, 0, -40]])  # a slope down: run on
    walk = TaskBot(task_knowledge(base, g, None, 1, {}), BotParams(motion="direct"))
    walk.reset([])
    walk.observe(_me(45, 0, 0.0))
    assert walk.target == 2 and walk.command().forward > 250.0
    assert "drop_steer" not in walk.log.flags


class _PoleField(_FlatField):
    """City's pole ladder at (-1596, -452): an 8-qu ladder brush from z 0 to 384 beside a
    floor at 408; the demos climbed down it (waypoints 0 on the floor, 1 and 2 on the rungs,
    3 at its foot); the field rises downwards."""

    coords_ = np.array([[-1592.0, -440, 408], [-1592, -472, 229], [-1592, -471, 127],
                        [-1552, -471, 28]])
    exits = {0: [1], 1: [2], 2: [3], 3: [2]}

    def __init__(self):
        self.potentials_ = np.array([[0.0, 1.0, 2.0, 3.0]])
        self.dn_ = np.zeros((4, 4))


def test_task_bot_climbs_down_a_ladder_by_crouching_where_a_level_view_would_hang():
    from stages.client.bot import Perception
    from stages.client.paperbot import CROUCH, LADDER_DOWN

    bot = _field_bot(_PoleField(), ladders=np.array([[[-1600.0, -456, 0], [-1592, -448, 384]]]))
    bot.reset([])

    def hanging(z, on_ground=False, y=-472.0, x=-1590.0):
        return Perception(2, np.array([x, y, z]), np.zeros(3), 0.0, 90.0, (0, 0, 0), 0,
                          100, 0, None, on_ground)

    bot.observe(hanging(229.0))  # on the rungs, 16 qu from the pole: the target 2 is 102 below
    assert bot.target == 2 and bot.command().up == CROUCH and bot.log.flags[LADDER_DOWN] == 1
    bot.node, bot.target = 0, 1  # on the floor above: a walk to the rungs, not a crouch
    bot.last = hanging(408.0, on_ground=True, y=-440.0)
    assert bot.command().up != CROUCH
    bot.node, bot.target = 2, 3  # at the foot, the target level: no crouch either
    bot.last = hanging(40.0)
    assert bot.command().up != CROUCH
    bot.node, bot.target = 1, 2
    bot.last = hanging(229.0, x=-1400.0)  # in the air, 190 qu from any ladder: a fall
    assert bot.command().up != CROUCH and bot.log.flags[LADDER_DOWN] == 1


class _DeadEndField(_FlatField):
    """A room the demonstrations only ended in (node 5: no exit, entered from 4 by a drop),
    beside a corridor 0-1-2-3 to the peak 3; node 4 has an exit but no way to the peak."""

    exits = {0: [1], 1: [2], 2: [3], 3: [2], 4: [5], 5: []}

    def __init__(self):
        self.potentials_ = np.array([[1.0, 2.0, 3.0, 4.0, 0.5, 0.5]])
        inf = np.inf
        self.dn_ = np.array([[0.5, 1, 2, 3, inf, inf], [1, 0.5, 1, 2, inf, inf],
                             [2, 1, 0.5, 1, inf, inf], [3, 2, 1, 0.5, inf, inf],
                             [inf, inf, inf, inf, 0.5, 1], [inf] * 5 + [0.5]])
        self.indptr_ = np.array([0, 1, 2, 3, 4, 5, 5])

    def step(self, node, situation):
        return Step(4 if node == 5 else int(self.exits[node][0]), "dead_end" if node == 5 else "")


def test_task_bot_at_a_dead_end_rejoins_the_nearest_waypoint_with_a_way_to_the_peak():
    from stages.client.navigate import Navigator

    from test_bot import _me

    f = _DeadEndField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    # the map's graph walks out of the room (0, 200) to the corridor's start (0, 0)
    base.nav = Navigator(np.array([[0.0, 200, 0], [0, 100, 0], [0.0, 0, 0]]), np.array([0, 1]),
                         np.array([1, 2]), np.array([100.0, 100.0]), ["walk", "walk"])
    bot = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    bot.reset([])
    bot.observe(_me(0, 200, 0.0))  # in the room: the field would step back up the drop to 4
    # 4 is nearer, but no way to the peak leads from it: the corridor's 0 is the target
    assert bot.node == 5 and bot.target == 0 and bot.log.flags["dead_end_rejoin"] == 1
    assert bot.driving and bot.driver.route.points[-1].tolist() == [0, 0, 0]
    assert bot._rejoin_to == -1  # the route to it started: nothing left pending
    # a rejoin whose target another drive has already taken is not driven again later
    bot.driving, bot.route = False, None
    bot._rejoin(5, 3)
    assert bot._rejoin_to == 0
    assert bot._drive(_me(0, 200, 0.0), f.coords_[0])  # e.g. the far-target route
    routes = bot.log.nav_routes
    bot.driving = False  # that route ended; the model steers to another target
    bot.target = 2
    bot._climb_if_above(_me(0, 0, 0.0))
    assert bot.log.nav_routes == routes and not bot.driving


class _IslandField(_DeadEndField):
    """Two waypoints whose only exits are each other (4 and 5, potentials equal): an island
    of the learned graph with no way to the peak (urbanjungle's pool, where a run swam
    between two such waypoints for 90 s, arena 11)."""

    exits = {0: [1], 1: [2], 2: [3], 3: [2], 4: [5], 5: [4]}

    def __init__(self):
        super().__init__()
        self.dn_[5, 4] = 1.0
        self.indptr_ = np.array([0, 1, 2, 3, 4, 5, 6])

    step = _FlatField.step  # the plain step: node 5 is no dead end here


def test_task_bot_on_an_island_of_the_learned_graph_rejoins_the_way_to_the_peak():
    from test_bot import _me

    f = _IslandField()
    bot = _field_bot(f)
    bot.reset([])
    bot.observe(_me(0, 100, 0.0))  # on 4: the field's own step goes to 5, and back again
    assert bot.node == 4 and bot.target == 0 and bot.log.flags["dead_end_rejoin"] == 1
    bot.node = 5
    bot._step(0)
    assert bot.target == 0 and bot.log.flags["dead_end_rejoin"] == 2


def test_task_bot_reads_a_lazy_fields_potentials_fitted_on_first_ask():
    """The task's field is lazy (``paper.task_field``): the bot's rules read a situation's
    potentials through ``PotentialField.potentials``, which fits the situation first; the
    raw ``potentials_`` row of a pending situation is zeros (every node flat)."""
    import pyarrow as pa

    from stages.learn.graph_tables import build_tables
    from stages.learn.potential_field import PotentialField

    xy = [(100.0 * i, 0.0) for i in range(6)]
    rows = [{"demo_id": "d", "client": 0, "frame": i, "map": "m", "segment": 0, "waypoint": i,
             "situation": 0, "state": i, "primitive": 0} for i in range(6)]
    pts = {"map": ["m"] * 6, "x": [p[0] for p in xy], "y": [p[1] for p in xy], "z": [0.0] * 6,
           "wins": [1] * 6}
    t = build_tables(pa.Table.from_pylist(rows), pa.table({**pts, "waypoint": list(range(6))}),
                     pa.table({**pts, "state": list(range(6)), "has_weapon": [0.0] * 6,
                               "armor": [0.0] * 6}))
    f = PotentialField(lazy=True).fit(t["edges"], t["nodes"], t["patterns"])
    bot = _field_bot(f)
    s, _ = f.situation_index(0)
    assert not f.potentials_[s].any()  # task_knowledge fitted nothing
    bot.reset([])
    bot.situation = 0
    assert bot.climb_top(0) == 5  # the ascent 0 -> 5 along the demo's corridor, fitted on ask
    assert np.all(np.diff(f.potentials(s)) > 0) and f.potentials_[s].any()


def test_failure_reason_names_the_failed_moves_and_the_flat_field_step():
    from stages.client.table1 import failure_reason

    task = Task(0, "demonstrator", (SHELLS, RAIL), 12.0, (12.0,), 3)
    k = SimpleNamespace(waypoints=np.array([[0.0, 0, 0], [1000.0, 0, 0]]))

    def life(ended, flags, off=0.0):
        return SimpleNamespace(solved=False, goals_reached=1, ended=ended,
                               log=SimpleNamespace(flags=flags, off_graph_qu=off))

    flags = {"failed_jump": 2, "failed_walk": 1, "flat_to_peak": 1}
    assert failure_reason(life("stuck", flags), task, k, 64.0, on_graph=-1) == (
        "stuck on geometry before reaching the graph; navigation failed jump x2, walk x1")
    assert failure_reason(life("time limit", flags), task, k, 64.0) == (
        "time limit; the field has no gradient towards the goal (it stepped to its peak)")
    assert failure_reason(life("time limit", {}, off=300.0), task, k, 64.0) == (
        "time limit; spawned 300 qu from the nearest waypoint; "
        "the field has no gradient towards the goal")
    rejoined = {"dead_end_rejoin": 2, "climb_route": 1, "flat_to_peak": 3}
    assert failure_reason(life("time limit", rejoined), task, k, 64.0) == (
        "time limit; navigation took dead-end rejoin x2, climb x1; "
        "the field has no gradient towards the goal (it stepped to its peak)")
    padded = {"climb_route": 1, "no_way_up": 4}
    assert failure_reason(life("time limit", padded), task, k, 64.0) == (
        "time limit; navigation took climb x1; stepped round targets above with no way up x4; "
        "the field has no gradient towards the goal")
    stuck = {"goal_drop": 1, "goal_round": 2, "gave_up": 2, "stuck_round": 3}
    assert failure_reason(life("time limit", stuck), task, k, 64.0) == (
        "time limit; navigation took drop to goal x1, round to goal x2; "
        "gave up targets it was stuck on x2 "
        "(stepped round them x3); the field has no gradient towards the goal")
    solved = SimpleNamespace(solved=True)
    assert failure_reason(solved, task, k, 64.0) == ""


def test_city_grenades_rest_on_the_floor_the_demonstrators_took_them_from(maps_dir):
    """City's Grenades of the Grenades task: the mapper's origin (1856, -1536, 336) is 56 qu
    above the floor the item drops to; the demonstrator's three demos took it standing at
    z 280.125 on that floor, at (1838, -1549), so a player there stands at about z 280."""
    from stages.arena_paper import item_rests, map_moves

    moves = map_moves((maps_dir / "city.bsp").read_bytes())
    grenades = _item("ammo_grenades", 1856, -1536, 336)
    rest = item_rests(moves, [grenades, _item("ammo_grenades", -224, -192, 40)])
    x, y, z = rest[grenades.origin]
    assert (x, y) == (1856.0, -1536.0) and abs(z - 280.125) < 1.0  # (droptofloor: 280.03)
    assert abs(rest[(-224.0, -192.0, 40.0)][2] - 24.125) < 1.0  # 16 qu down, as on its floor
    assert item_rests(type(moves)(), [grenades]) == {}  # no hull: no rests, origins stand


def test_task_bot_walks_to_a_goal_item_dropped_to_its_floor_not_climbing_to_the_field_peak():
    """The Grenades task on city: the goal's waypoint (the field's peak) sits on the floor
    above the item, and the item's origin 56 qu above the bot's floor; the item lies on the
    bot's floor (``rest``). Near it the bot walks to it, and climbs no ladder to the peak."""
    from stages.client.bot import Goal
    from stages.client.navigate import Navigator

    from test_bot import _me

    f = _ClimbField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    base.nav = Navigator(np.array([[0.0, 0, 0], [50, 0, 0], [100, 0, 200]]), np.array([0, 1]),
                         np.array([1, 2]), np.array([50.0, 200.0]), ["walk", "ladder"])
    grenades = Goal("Grenades", (90.0, 30.0, 56.0))
    k = task_knowledge(base, f, None, 1, {}, rest={grenades.origin: (90.0, 30.0, 0.0)})
    bot = TaskBot(k, BotParams(motion="direct"))
    bot.reset([grenades])
    bot.observe(_me(45, 0, 0.0))  # the field's target 2 is 100 qu up the ladder
    assert bot.target == 2 and not bot.driving and "climb_route" not in bot.log.flags
    assert bot.goal_point(_me(45, 0, 0.0)).tolist() == [90, 30, 0]
    before = bot.log.approach_frames
    cmd = bot.command()
    assert bot.log.approach_frames == before + 1 and cmd.yaw > 0  # turning to the item (+y)
    # without the rest place, the origin 56 qu up is "another floor": the old climb
    old = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    old.reset([grenades])
    old.observe(_me(45, 0, 0.0))
    assert old.driving and old.log.flags["climb_route"] == 1


def _shown(i, goal, phase):
    """A demonstration (``evaluation.tasks.Task``) of one BFG10K goal, walking ``phase``."""
    from stages.evaluation.tasks import Task as Shown

    return Shown(i, f"d{i}", 0, 0, phase[0], (0.0, 0.0, 0.0), {}, (goal,), ("weapon_bfg",),
                 10.0, tuple(phase), (tuple(phase),))


def test_a_tasks_field_learns_only_from_the_demonstrations_at_its_own_item_spots():
    """Two demonstrated tasks of one name (urbanjungle's two BFG10Ks) are one paper task
    (grouped by items' names). On a corridor 0-9 from a start at 3, two demonstrations took
    the BFG at 0 (near), the held-out one and one more the BFG at 9. Fitted on all three,
    the field from 3 climbs towards 0: its desired potential at 2 is 5 (two steps before the
    end of a 4-node pattern, counted back from K = 7, the longest) against 2 at 4; fitted on
    the demonstrations of 9 alone (``own_spots``), 2 is on no pattern and the step is to 4."""
    from stages.arena_paper import own_spots
    from stages.evaluation.paper import PaperTask, task_patterns
    from stages.learn.potential_field import FieldParams, PotentialField

    near = [_shown(i, 0, [3, 2, 1, 0]) for i in (0, 1)]
    far, held = _shown(2, 9, list(range(3, 10))), _shown(3, 9, list(range(3, 10)))
    pt = PaperTask(0, (9,), ("weapon_bfg",), held, (*near, far))
    mine = own_spots(pt)
    assert mine.train == (far,) and mine.goals == pt.goals and mine.held_out is held
    n = 10
    src = [i for i in range(n - 1)] + [i + 1 for i in range(n - 1)]
    dst = [i + 1 for i in range(n - 1)] + [i for i in range(n - 1)]
    edges = pl.DataFrame({"src": src, "dst": dst, "length": [100.0] * len(src)})
    nodes = pl.DataFrame({"waypoint": list(range(n)), "x": [100.0 * i for i in range(n)],
                          "y": [0.0] * n, "z": [0.0] * n})
    params = FieldParams(desired="max", trail_scale="slope")
    steps = {}
    for name, task in (("all", pt), ("own", mine)):
        f = PotentialField(params).fit(edges, nodes, task_patterns(task, "m"))
        steps[name] = (f.step(3, 0).node, int(np.argmax(f.potentials(0))))
    assert steps["all"][0] == 2 and steps["own"] == (4, 9)
    # every demonstration at the held-out's spots: the task as it was; none: in sample
    assert own_spots(PaperTask(0, (9,), ("weapon_bfg",), held, (far,))).train == (far,)
    alone = own_spots(PaperTask(0, (9,), ("weapon_bfg",), held, tuple(near)))
    assert alone.train == (held,) and alone.in_sample


class _StuckField(_FlatField):
    """Urbanjungle's pool under a ledge: from waypoint 1 the learned graph's way to the peak
    (4) goes by 2 (a ledge over the water that a swimmer cannot climb: the bot makes no
    progress towards it), a longer way by 3; the field is flat off the demonstrations."""

    coords_ = np.array([[0.0, 0, 0], [100, 0, 0], [100, 100, 0], [200, 0, 0], [300, 100, 0]])
    exits = {0: [1], 1: [2, 3], 2: [4], 3: [4], 4: [3]}

    def __init__(self):
        self.potentials_ = np.array([[1.0, 1.0, 1.0, 1.0, 2.0]])
        hops = [3.0, 2.0, 1.0, 2.0, 0.0]  # edges to the peak, by 2 the shorter way
        self.dn_ = np.tile(np.array(hops)[:, None], (1, 5))


def test_task_bot_gives_up_a_target_it_was_stuck_on_twice_and_steps_round_it():
    """Railgun > Shotgun > Machinegun from urbanjungle's spawn 1 (arena 15): the step to the
    peak led from the pool to a ledge 160 qu over the water, every stuck replan stepped to it
    again, and the run swam under it for 77 s of its 120. The second time it is given up; with
    no other exit left, the bot rejoins the graph as at a dead end."""
    from stages.client.paperbot import DEAD_END_REJOIN, STUCK_ROUND, STUCK_TRIES

    from test_bot import _me

    f = _StuckField()
    bot = TaskBot(task_knowledge(Knowledge(SimpleNamespace(potential_field=f, policy=None),
                                           "m", f.coords_), f, None, 1, {}),
                  BotParams(motion="direct", replan_frames=3))
    bot.reset([])
    bot.observe(_me(60, 0, 0.0))  # nearest waypoint 1: the flat field's step goes by 2
    assert bot.node == 1 and bot.target == 2
    targets = []
    for _ in range(40):  # held where it is: no progress towards 2
        bot.command()
        bot.observe(_me(60, 0, 0.0))
        targets.append((bot.log.replans, bot.target))
        if STUCK_ROUND in bot.log.flags:
            break
    assert bot.log.flags.get(STUCK_ROUND) == 1 and bot.log.replans == STUCK_TRIES
    assert {t for n, t in targets if n < STUCK_TRIES} == {2}  # the replans before: 2 again
    assert bot.target == 3  # round it, the other way to the peak
    bot._step(bot.situation)  # later steps from 1 go round it too, for the rest of the life:
    assert bot.target == 3 and bot.log.flags[STUCK_ROUND] == 1  # the peak's way without 2
    assert bot.log.flags[FLAT_TO_PEAK] >= 2
    bot._given_up.add(3)  # both ways on given up: the nearest waypoint with a way on, the
    bot._step(bot.situation)  # peak itself here (0's way on goes by 1)
    assert bot.target == 4 and bot.log.flags[DEAD_END_REJOIN] == 1
    bot.reset([])  # a new life may come at it from elsewhere
    bot.observe(_me(60, 0, 0.0))
    assert bot.target == 2


class _PoolField(_FlatField):
    """Urbanjungle's north side: the learned graph's way from 0 on to the peak (4) is a chain
    1 -> 2 across a pool (a jump the bot falls short of), the one exit of 1; 0 has another way
    round, 5 -> 6, longer. The field is flat off the demonstrations."""

    coords_ = np.array([[0.0, 0, 0], [100, 0, 0], [200, 0, 0], [0, -300, 0], [300, 0, 0],
                        [0, -100, 0], [150, -200, 0]])
    exits = {0: [1, 5], 1: [2], 2: [4], 3: [4], 4: [2], 5: [6], 6: [4]}

    def __init__(self):
        self.potentials_ = np.array([[1.0, 1.0, 1.0, 1.0, 2.0, 1.0, 1.0]])
        hops = [2.0, 2.0, 1.0, 1.0, 0.0, 2.0, 1.0]  # by the chain, 0 is 2 steps from 4
        self.dn_ = np.tile(np.array(hops)[:, None], (1, 7))


def test_task_bot_steps_round_a_given_up_waypoint_on_the_way_to_the_peak():
    """Given up (the jump across the pool), the chain's waypoint before it has no way on: it
    rejoins the nearest waypoint with a way to the peak that does not go by it (0), and the
    step from there goes the long way round (5), not back onto the chain (arena 16 before
    this: 912 -> 594 -> back, 74 times in one run)."""
    from stages.client.paperbot import DEAD_END_REJOIN

    f = _PoolField()
    bot = _field_bot(f)
    bot.reset([])
    bot.node = 0
    bot._step(0)
    assert bot.target == 1  # the chain: the learned graph's shortest way
    bot._given_up.add(2)
    bot.node = 1
    bot._step(0)
    assert bot.target == 0 and bot.log.flags[DEAD_END_REJOIN] == 1
    bot.node = 0
    bot._step(0)
    assert bot.target == 5
    bot.node = 5
    bot._step(0)
    assert bot.target == 6


def test_task_bot_gives_up_a_target_whose_routes_kept_failing():
    """A route to the target whose moves keep failing (``DRIVE_FAILS``) hands back to the
    model; the ``STUCK_TRIES``-th such route to one target gives it up, as stuck replans do."""
    from stages.client.navigate import Navigator
    from stages.client.paperbot import DRIVE_FAILS, STUCK_TRIES

    from test_bot import _me

    f = _StuckField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    base.nav = Navigator(f.coords_.copy(), np.array([0, 1, 1, 2, 3]), np.array([1, 2, 3, 4, 4]),
                         np.array([100.0, 100, 100, 100, 100]), ["walk"] * 5)
    bot = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    bot.reset([])
    bot.observe(_me(60, 0, 0.0))
    assert bot.target == 2
    for n in range(STUCK_TRIES):
        bot.driver.__dict__.pop("observe", None)  # the leg driver's own, to plan the route
        assert bot._drive(bot.last, bot.k.waypoints[bot.target]) and bot.target == 2
        bot.driver.observe = lambda p: bot.driver.failures.append({"kind": "walk"})
        for _ in range(DRIVE_FAILS):
            bot.observe(_me(60, 0, 0.0))
        assert not bot.driving  # handed back; the step from 1 goes by 2 until the last
        assert bot.target == (3 if n == STUCK_TRIES - 1 else 2)
    assert bot._given_up == {2}


def test_task_bot_drops_onto_a_goal_item_below_by_navigation():
    """Urbanjungle's Machinegun lies on a ledge 32 qu deep, 240 qu below the floor: the model's
    walk ran off the edge at its waypoints' pace and fell past it into the pit (two of the
    five runs one arena-15 draw lost there). Within approach_qu across, navigation makes
    that drop."""
    from stages.client.bot import Goal
    from stages.client.navigate import Navigator
    from stages.client.paperbot import GOAL_DROP, GOAL_DROP_TRIES

    from test_bot import _me

    f = _DropField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    base.nav = Navigator(np.array([[0.0, 0, 0], [50, 0, 0], [80, 0, -240]]),
                         np.array([0, 1, 1]), np.array([1, 0, 2]), np.array([50.0, 50, 240]),
                         ["walk", "walk", "drop"])
    gun = Goal("Machinegun", (80.0, 0.0, -240.0))
    bot = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    bot.reset([gun])
    bot.observe(_me(10, 0, 0.0))  # 70 qu across, 240 below: the drop is navigation's
    assert bot.driving and bot.log.flags[GOAL_DROP] == 1
    route = bot.driver.route
    assert route.points[-1].tolist() == [80, 0, -240] and route.kinds[-1] == "drop"
    for n in range(GOAL_DROP_TRIES + 1):  # the drop missed: tried again, then left to the model
        bot.driving = False
        bot.observe(_me(10, 0, 0.0))
    assert bot.log.flags[GOAL_DROP] == GOAL_DROP_TRIES
    air = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    air.reset([gun])
    air.observe(_in_air(10, 0, 0))  # already falling: no route from the air
    assert not air.driving and GOAL_DROP not in air.log.flags
    far = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    far.reset([Goal("Machinegun", (400.0, 0.0, -240.0))])  # beyond approach_qu across
    far.observe(_me(10, 0, 0.0))
    assert GOAL_DROP not in far.log.flags
    level = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    level.reset([Goal("Machinegun", (80.0, 0.0, -30.0))])  # a step down: walked to
    level.observe(_me(10, 0, 0.0))
    assert GOAL_DROP not in level.log.flags


def test_task_bot_leaves_a_route_by_a_goal_items_ledge_for_the_drop_onto_it():
    """A navigation route to another target that passes within approach_qu of the goal item
    below is left for the drop onto it, once: routes to waypoints beyond urbanjungle's pit
    ran by the Machinegun ledge's edge and fell into the pit, and the rule, made only off a
    route, never saw the bot there (arena 17's first draw)."""
    from stages.client.bot import Goal
    from stages.client.navigate import Navigator
    from stages.client.paperbot import GOAL_DROP

    from test_bot import _me

    f = _DropField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    base.nav = Navigator(np.array([[0.0, 0, 0], [50, 0, 0], [80, 0, -240]]),
                         np.array([0, 1, 1]), np.array([1, 0, 2]), np.array([50.0, 50, 240]),
                         ["walk", "walk", "drop"])
    bot = TaskBot(task_knowledge(base, f, None, 1, {}), BotParams(motion="direct"))
    bot.reset([Goal("Machinegun", (80.0, 0.0, -240.0))])
    assert bot._drive(_me(10, 0, 0.0), np.array([50.0, 0.0, 0.0]))  # a route elsewhere
    assert GOAL_DROP not in bot.log.flags
    bot.observe(_me(12, 0, 0.0))
    assert bot.driving and bot.log.flags[GOAL_DROP] == 1
    assert bot.driver.route.points[-1].tolist() == [80, 0, -240]
    bot.observe(_me(14, 0, 0.0))  # on the drop's route: not started again
    assert bot.log.flags[GOAL_DROP] == 1


def test_task_bot_goes_round_to_a_close_goal_item_with_no_straight_walk_to_it():
    """Urbanjungle's eastern Rocket Launcher lies in a corridor beyond a 92-qu block: bots on
    the block's other side, the item close on their floor, ran at the block until the stuck
    rule ended the run. With no straight walk (``clear``), navigation goes round, counted
    apart from the drops; with one, the model's walk goes straight on as before."""
    from stages.client.bot import Goal
    from stages.client.navigate import Navigator
    from stages.client.paperbot import GOAL_DROP, GOAL_ROUND

    from test_bot import _me

    f = _DropField()
    base = Knowledge(SimpleNamespace(potential_field=f, policy=None), "m", f.coords_)
    base.nav = Navigator(np.array([[0.0, 0, 0], [50, 60, 0], [90, 0, 0]]),
                         np.array([0, 1, 1, 2]), np.array([1, 0, 2, 1]),
                         np.array([78.0, 78, 72, 72]), ["walk"] * 4)
    rocket = Goal("Rocket Launcher", (90.0, 0.0, 0.0))
    for walkable, drives in ((lambda a, b: False, True), (lambda a, b: True, False)):
        bot = TaskBot(task_knowledge(base, f, None, 1, {}, clear=walkable),
                      BotParams(motion="direct"))
        bot.reset([rocket])
        bot.observe(_me(5, 0, 0.0))
        assert bot.driving == drives
        assert bot.log.flags.get(GOAL_ROUND, 0) == int(drives) and GOAL_DROP not in bot.log.flags
        if drives:
            assert [int(n) for n in bot.driver.route.nodes] == [0, 1, 2]


def _in_air(x, y, z):
    """A perception of a player falling (off the ground) at (x, y, z)."""
    from stages.client.bot import Perception

    return Perception(1, np.array([float(x), float(y), float(z)]), np.zeros(3), 0.0, 0.0,
                      (0, 0, 0), 0, 100, 0, None, False)
