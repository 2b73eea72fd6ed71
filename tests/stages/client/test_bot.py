"""The bot: perception of a decoded frame, the field's plan, the primitive it moves by."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from stages.client.bot import JUMP_UP, Bot, BotParams, Perception, perceive
from stages.client.knowledge import Knowledge
from stages.demo.delta import P, PLAYER_ZERO, STATS0
from stages.demo.protocol import CS_MODELS, MAX_CONFIGSTRINGS, STAT_ARMOR, STAT_HEALTH
from stages.demo.state import Frame
from stages.learn.bayes_policy import Choice
from stages.learn.potential_field import Step

PRIMS = np.array([[0.0, 0, 300, 0, 0],     # run straight
                  [30.0, 0, 100, 0, 0],    # turn left while walking
                  [-30.0, 0, 100, 0, 0],   # turn right
                  [0.0, 0, 0, 0, 0]])      # stand


class LineField:
    """A field on a line of waypoints 0..n-1, 100 qu apart: always the next one."""

    def __init__(self, n=5):
        self.coords_ = np.array([[100.0 * i, 0, 0] for i in range(n)])
        self.calls = []

    def reset(self):
        self.calls.clear()

    def step(self, node, situation):
        self.calls.append((node, situation))
        return Step(min(node + 1, len(self.coords_) - 1), "")


class StandPolicy:
    """A policy whose eq. 4 all but forbids every primitive but the last (stand)."""

    def next_state(self, state):
        return Choice(0, False)

    def action_probs(self, state, next_state, prev_action=None):
        return np.array([1e-6, 1e-6, 1e-6, 1.0]), False


def _bot(motion="primitives", prims=PRIMS, policy=None, **params):
    field = LineField()
    model = SimpleNamespace(potential_field=field, policy=policy)
    k = Knowledge(model, "line", field.coords_, primitives=prims,
                  situation_ids=np.array([0, 1, 2]), situation_items=["Quad Damage"],
                  situation_vectors=np.array([[1.0, 0.0, 0.0], [0.3, 0.0, 0.0], [1.0, 0.0, 1.0]]),
                  state_ids=np.array([0]), state_coords=np.zeros((1, 5)), state_scale=np.ones(5))
    return Bot(k, BotParams(motion=motion, **params)), field


def _me(x, y, yaw, health=100, frame=1, z=0.0):
    return Perception(frame, np.array([x, y, z]), np.zeros(3), 0.0, yaw, (0, 0, 0), 0, health, 0, None)


def test_perceive_reads_a_decoded_frame_in_world_units():
    p = list(PLAYER_ZERO)
    p[P["origin_x"]], p[P["origin_y"]], p[P["origin_z"]] = 800, -160, 196  # 1/8 qu
    p[P["yaw"]], p[P["pitch"]] = 49152, 1820  # 270 degrees = -90; 10 degrees
    p[P["gunindex"]], p[STATS0 + STAT_HEALTH], p[STATS0 + STAT_ARMOR] = 3, 87, 50
    cs = [""] * MAX_CONFIGSTRINGS
    cs[CS_MODELS + 3] = "models/weapons/v_rail/tris.md2"
    me = perceive(Frame(42, True, tuple(p), {}), cs)
    assert me.serverframe == 42 and me.origin.tolist() == [100.0, -20.0, 24.5]
    assert me.yaw == -90.0 and me.pitch == pytest.approx(10.0, abs=0.01)
    assert me.weapon == "Railgun" and (me.health, me.armor) == (87, 50) and me.alive
    p[STATS0 + STAT_HEALTH] = 0
    assert not perceive(Frame(43, True, tuple(p), {}), cs).alive


def test_bot_params_refuse_an_unknown_motion():
    with pytest.raises(ValueError, match="motion"):
        BotParams(motion="teleport")


def test_bot_follows_the_field_with_the_nearest_primitive_and_replans_on_damage():
    bot, field = _bot()
    bot.observe(_me(0, 0, yaw=0))  # on waypoint 0, facing waypoint 1
    assert bot.target == 1 and bot.situation == 0
    cmd = bot.command()
    assert cmd.primitive == 0 and cmd.forward == 300 and cmd.yaw == 0
    bot.observe(_me(10, 100, yaw=0))  # the target is to the right (the bot keeps its own view)
    assert bot.command().primitive == 2
    n = len(field.calls)
    bot.observe(_me(20, 0, yaw=0, health=30))  # damage: another situation, a new step at once
    assert bot.situation == 1 and len(field.calls) == n + 1 and field.calls[-1][1] == 1


def test_a_reached_waypoint_steps_on_and_no_progress_relocates():
    bot, field = _bot(replan_frames=3)
    bot.observe(_me(0, 0, yaw=0))
    bot.observe(_me(60, 0, yaw=0))  # 40 qu from waypoint 1: reached, the field steps from it
    assert (bot.node, bot.target) == (1, 2) and field.calls[-1] == (1, 0)
    for _ in range(3):  # pushed aside: the first frame sets the distance to beat, then
        bot.observe(_me(310, 300, yaw=0))  # no nearer to waypoint 2 ...
    assert bot.log.replans == 0
    bot.observe(_me(310, 300, yaw=0))  # ... for replan_frames frames: re-locate and step
    assert bot.log.replans == 1 and (bot.node, bot.target) == (3, 4)


def test_a_held_item_changes_the_situation_a_consumable_does_not():
    bot, field = _bot()
    bot.observe(_me(0, 0, yaw=0))
    bot.picked("Shells")
    bot.observe(_me(1, 0, yaw=0))
    assert bot.situation == 0 and bot.inventory == set()
    bot.picked("quad damage")  # any spelling: the baseq2 name joins the inventory
    bot.observe(_me(2, 0, yaw=0))
    assert bot.inventory == {"Quad Damage"} and bot.situation == 2 and field.calls[-1][1] == 2


def test_a_near_goal_on_the_same_floor_is_walked_to_directly():
    from stages.client.bot import Goal

    bot, _ = _bot("direct")
    bot.reset([Goal("Shells", (0.0, 120.0, 0.0))])  # left of the bot, waypoint 1 ahead
    bot.observe(_me(0, 0, yaw=0))
    cmd = bot.command()
    assert bot.log.approach_frames == 1 and cmd.yaw == 45.0  # turning left, at most 45 a frame
    bot.reset([Goal("Shells", (0.0, 120.0, 100.0))])  # the same spot a floor up: the field leads
    bot.observe(_me(0, 0, yaw=0))
    assert bot.command().yaw == 0.0 and bot.log.approach_frames == 0


def test_eq4_weighs_the_primitive_choice_by_the_policy():
    steer, _ = _bot("primitives", policy=StandPolicy())
    eq4, _ = _bot("eq4", policy=StandPolicy())
    for bot in (steer, eq4):
        bot.observe(_me(0, 0, yaw=0))
    assert steer.command().primitive == 0  # steering alone: run at the waypoint ahead
    assert eq4.command().primitive == 3 and eq4.prev_primitive == 3  # the policy's stand


def test_without_primitives_the_bot_steers_directly():
    bot, _ = _bot("primitives", prims=None)
    bot.observe(_me(0, 0, yaw=0))
    cmd = bot.command()
    assert cmd.primitive == -1 and cmd.forward == 300 and cmd.pitch == 0.0


def test_bot_jumps_when_it_does_not_move():
    bot, _ = _bot("direct")
    ups = []
    for i in range(6):
        bot.observe(_me(5, 0, yaw=0, frame=i))
        ups.append(bot.command().up)
    assert max(ups) == JUMP_UP and bot.log.jumps >= 1
