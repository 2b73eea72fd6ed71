"""Swimming up where pmove swims a player (``stages.client.swim``): the water test on the
real urbanjungle.bsp, and up held by the leg driver and by the task bot's model walk."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from stages.client.bot import BotParams, Goal
from stages.client.humanlike import HumanLike, HumanParams
from stages.client.knowledge import Knowledge
from stages.client.navigate import Navigator
from stages.client.paperbot import TaskBot, task_knowledge
from stages.client.swim import SWIM_UP, in_water

from test_bot import LineField, _me

STILL = HumanParams(pause_per_s=0.0, pause_after_pickup=0.0, start_s=(0.0, 0.0))


def test_in_water_reads_urbanjungles_pool_where_the_bots_drowned(maps_dir):
    """The pool at (150-406, 1800-1976): its floor at z -928 (a player's origin -904), an
    underwater step at -896 (origin -872, where a bot stood with its head under), the next
    step's floor at -841.6 (origin -817.6) and the surface between z -832 and -824 (the
    world's leaf contents, read in 8-qu steps). The railgun's platform (origin -760) and
    the floor beside the pool (origin -791.97) are dry."""
    from stages.arena_paper import map_moves

    wet = map_moves((maps_dir / "urbanjungle.bsp").read_bytes()).liquid
    assert wet(np.array([200.0, 1900, -904])) and wet(np.array([272.0, 1952, -872]))
    assert not wet(np.array([288.0, 1952, -817.6]))  # origin-1 above the surface: walking
    assert not wet(np.array([1568.0, 1760, -760])) and not wet(np.array([224.0, 2016, -792]))


def _driver(liquid):
    """A leg driver on the pool's steps: a walk from the floor (0, 0, 0) to a step 54 qu up."""
    nav = Navigator(np.array([[0.0, 0, 0], [100.0, 0, 54]]), np.array([0]), np.array([1]),
                    np.array([110.0]), ["walk"])
    h = HumanLike(nav, np.random.default_rng(0), params=STILL, liquid=liquid)
    h.reset([Goal("route", (100.0, 0.0, 54.0))])
    return h


def test_the_leg_driver_holds_up_in_water_below_its_route_point():
    """Standing on the pool's floor (on the ground: never 'afloat') with the step 54 qu up:
    up held every frame, not pressed and released; dry, or the point not above, no up."""
    wet = _driver(lambda o: True)
    ups = []
    for _ in range(4):
        wet.observe(_me(60.0, 0.0, 0.0))
        ups.append(wet.command().up)
    assert min(ups) >= SWIM_UP  # (the 4th frame still: the stuck jump's 400, held too)
    dry = _driver(lambda o: False)
    dry.observe(_me(60.0, 0.0, 0.0))
    assert dry.command().up == 0.0
    unknown = _driver(None)  # the demonstrator's (no water test): as before
    unknown.observe(_me(60.0, 0.0, 0.0))
    assert unknown.command().up == 0.0
    level = _driver(lambda o: True)
    level.observe(_me(60.0, 0.0, 0.0, z=50.0))  # the step's height: nothing to swim up to
    assert level.command().up == 0.0


def test_the_task_bots_model_walk_swims_up_to_a_waypoint_above():
    """The model's walk (no route driven) in water towards a waypoint 54 qu up holds up;
    towards one level with it, or dry, it does not."""
    field_ = LineField()
    field_.coords_[1, 2] = 54.0  # waypoint 1 on the step above the pool's floor
    base = Knowledge(SimpleNamespace(potential_field=field_, policy=None), "pool", field_.coords_)
    for liquid, z, up in ((lambda o: True, 0.0, SWIM_UP), (lambda o: False, 0.0, 0.0),
                          (lambda o: True, 50.0, 0.0)):
        bot = TaskBot(task_knowledge(base, field_, None, 1, {}, liquid=liquid),
                      BotParams(motion="direct"))
        bot.reset([])
        bot.observe(_me(0.0, 0.0, 0.0, z=z))
        assert bot.target == 1 and not bot.driving
        assert bot.command().up == up, (z, up)


def _pool(clear=True, floor="walk"):
    """A pool 10 qu deep under the origin's height (a liquid below z 10): its floor node 0 at
    (10, 0, -100), node 1 on its floor at (60, 0, -100), and a bank node 2 at (100, 0, 40)
    reached by a swim from node 1."""
    xyz = np.array([[10.0, 0, -100], [60.0, 0, -100], [100.0, 0, 40]])
    nav = Navigator(xyz, np.array([0, 1]), np.array([1, 2]), np.array([50.0, 150.0]),
                    [floor, "swim"])
    h = HumanLike(nav, np.random.default_rng(0), params=STILL, liquid=lambda o: o[2] < 10.0,
                  clear=(lambda a, b: clear))
    return h


def test_a_swimmer_starts_its_route_under_the_water_and_passes_its_floor_above():
    """Riding the surface (0, 0, 0) beside a bank 40 qu up: the bank is no start (no walk
    onto it), the floor node under the water is; the walk along the floor 100 qu below is
    passed above, and the swim out is made with up held. A player on dry ground (the same
    place, no liquid) starts nowhere there, as before."""
    h = _pool()
    assert h._start_node(np.array([0.0, 0, 0])) == 0
    h.reset([Goal("bank", (100.0, 0.0, 40.0))])
    h.observe(_me(0.0, 0.0, 0.0))
    assert h.route is not None and list(h.route.nodes) == [0, 1, 2]
    assert h.command() is not None and h._kind() == "walk"  # along the floor, far below
    h.observe(_me(58.0, 0.0, 0.0))  # over node 1: passed 100 qu above it
    cmd = h.command()
    assert h._kind() == "swim" and cmd.up >= SWIM_UP and cmd.forward > 0
    dry = HumanLike(h.nav, np.random.default_rng(0), params=STILL, liquid=lambda o: False,
                    clear=lambda a, b: True)
    assert dry._start_node(np.array([0.0, 0, 0])) is None
    assert _pool(clear=False)._start_node(np.array([0.0, 0, 0])) is None  # no floor under it
    sunk = _pool(floor="drop")  # a drop under water is passed above too: a swimmer holding a
    sunk.reset([Goal("bank", (100.0, 0.0, 40.0))])  # move does not sink
    sunk.observe(_me(0.0, 0.0, 0.0))
    sunk.observe(_me(58.0, 0.0, 0.0))
    sunk.command()
    assert sunk._kind() == "swim"


@pytest.mark.slow
@pytest.mark.maps
def test_swims_out_of_urbanjungles_pools_reach_their_banks_on_q2ded(q2ded, urbanjungle_plan):
    """The graph's swims (``navswim``) made by the leg driver on q2ded: up to the surface,
    pressed at the bank's wall, out by pmove's water jump. Measured 2026-12-25: 12 of 12
    sampled swims (seed 0) reached their bank nodes. A swimmer at the surface of the deep
    pool, under its 72-qu west bank, starts its route on the pool's floor (the bank above
    was its nearest node, and no walk leads onto it)."""
    from stages.client.legcheck import check_legs

    plan = urbanjungle_plan
    h = HumanLike(plan.nav, np.random.default_rng(0), params=STILL, liquid=plan.liquid,
                  clear=plan.clear)
    start = h._start_node(np.array([1580.0, 1900.0, -950.0]))
    assert start is not None and plan.nav.xyz[start, 2] < -1000.0
    runs = check_legs(plan, "swim", n=6, seed=0)
    placed = [r for r in runs if r.placed]
    assert len(placed) >= 5
    assert sum(r.reached for r in placed) >= len(placed) - 1, [
        (r.edge, r.miss_qu, r.failures) for r in runs]
