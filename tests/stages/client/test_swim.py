"""Swimming up where pmove swims a player (``stages.client.swim``): the water test on the
real urbanjungle.bsp, and up held by the leg driver and by the task bot's model walk."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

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
