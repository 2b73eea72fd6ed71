"""The bot: a map model driving a player, one server frame at a time.

Each frame (``Bot.observe`` then ``Bot.command``):

1. **where am I**: the nearest waypoint of the model's graph (the potential
   field's node coordinates) to the player's origin;
2. **what to do**: the 2004 potential field with its pheromone trail
   (``potential_field.step(node, situation)``) picks the next waypoint when the
   current one is reached, and again at once when the situation changes (a
   pickup, damage: the situation is the nearest situation prototype to
   health, armor and the held items, as ``cluster`` built them); when stuck
   (no progress for ``replan_frames``) it re-locates and steps again, the trail
   steering it elsewhere. A goal item closer than ``approach_qu`` (same
   floor) is walked to directly: the last step onto the item;
3. **how to move**: the wished motion towards the target (yaw change, forward
   and side speed) picks the nearest *movement primitive* (extract's k-means
   centroids of the humans' yaw/pitch change and view-frame velocities), and
   the bot executes that primitive: its view turns and its speed is what
   the humans did, not a straight line at full speed. With ``motion="eq4"``
   the choice is weighted by the 2005 policy's P(a | s, s', a_prev)
   (``policy.action_probs``), s the nearest state prototype and s' the
   policy's next state; ``motion="direct"`` steers without primitives (the
   control). A player that does not move while it wants to jumps.

With a navigation graph (``Knowledge.nav``, from the ``world`` stage) the
*how* of a move far from the learned graph is the map's: when the target
waypoint is farther than ``nav_join_qu`` (just spawned) or the bot is stuck,
it follows a :class:`~stages.client.navigate.Navigator` route to the target
(jumping and climbing where the route's moves say) and then hands back to the
model. ``BotLog`` counts the frames of each (``nav_frames``, ``model_frames``).

The bot only uses the models' public calls (``step``, ``reset``,
``decide``-family ``action_probs`` / ``next_state``), so improved models drop in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..demo.delta import P, STATS0
from ..demo.netprotocol import MOVE_MAX
from ..demo.protocol import CS_MODELS, PM_NORMAL, PMF_ON_GROUND, STAT_ARMOR, STAT_HEALTH
from ..learn.angles import wrap180
from ..learn.inventory import CONSUMABLES, WEAPON_MODELS, canonical_name
from .knowledge import Knowledge

MOTIONS = ("primitives", "eq4", "direct")
JUMP_UP = 400  # usercmd upmove of a jump
JUMP_PRIMITIVE_UP = 150.0  # a primitive whose up velocity exceeds this is a jump (qu/s)
RUN = 300.0  # pm_maxspeed
JUMP_SPLIT = 4  # a navigation jump goes as 25-ms usercmds (stages.maps.navmoves.COMMAND_S)


@dataclass(frozen=True)
class BotParams:
    """How the bot follows its model (see the module docstring)."""

    motion: str = "primitives"
    reach_qu: float = 48.0  # a waypoint within this (horizontally, 56 qu in height) is reached
    approach_qu: float = 160.0  # a goal item this close on the same floor is walked to directly
    replan_frames: int = 30  # no progress towards the target this long: re-locate and step
    stuck_frames: int = 4  # not moving this long while wanting to: jump
    max_turn_deg: float = 45.0  # wished yaw change per frame
    eq4_weight: float = 1.0  # weight of -log P(a | s, s', a_prev) against the steering distance
    pitch_pull: float = 0.2  # share of the pitch error (to level view) wished back per frame
    nav_join_qu: float = 160.0  # a target this far (with a navigation graph): route to it
    nav_reach_qu: float = 20.0  # a route point this close (horizontally) is passed

    def __post_init__(self) -> None:
        if self.motion not in MOTIONS:
            raise ValueError(f"motion must be one of {MOTIONS}, not {self.motion!r}")


@dataclass
class Perception:
    """What one frame tells the bot about itself (world units)."""

    serverframe: int
    origin: np.ndarray
    velocity: np.ndarray
    pitch: float
    yaw: float
    delta_angles: tuple[int, int, int]
    pm_type: int
    health: int
    armor: int
    weapon: str | None
    on_ground: bool = True  # pm_flags' PMF_ON_GROUND (a jump takes off only from the ground)

    @property
    def alive(self) -> bool:
        return self.pm_type == PM_NORMAL and self.health > 0


def perceive(frame, configstrings) -> Perception:
    """A decoded frame (``demo.state.Frame``) as the bot's :class:`Perception`."""
    p = frame.player
    model = configstrings[CS_MODELS + p[P["gunindex"]]] if p[P["gunindex"]] else None
    folder = model.split("/")[2] if model and model.count("/") >= 3 else None
    return Perception(
        serverframe=frame.serverframe,
        origin=np.array([p[P["origin_x"]], p[P["origin_y"]], p[P["origin_z"]]]) / 8.0,
        velocity=np.array([p[P["velocity_x"]], p[P["velocity_y"]], p[P["velocity_z"]]]) / 8.0,
        pitch=wrap180(p[P["pitch"]] * 360.0 / 65536.0), yaw=wrap180(p[P["yaw"]] * 360.0 / 65536.0),
        delta_angles=(p[P["delta_pitch"]], p[P["delta_yaw"]], p[P["delta_roll"]]),
        pm_type=p[P["pm_type"]], health=p[STATS0 + STAT_HEALTH], armor=p[STATS0 + STAT_ARMOR],
        weapon=WEAPON_MODELS.get(folder) if folder else None,
        on_ground=bool(p[P["pm_flags"]] & PMF_ON_GROUND))


@dataclass
class Command:
    """The bot's wish for one frame: view angles (world degrees) and moves."""

    pitch: float
    yaw: float
    forward: float = 0.0
    side: float = 0.0
    up: float = 0.0
    primitive: int = -1
    split: int = 1  # send as this many shorter usercmds (a navigation jump: JUMP_SPLIT)


@dataclass
class Goal:
    """An item to pick up: its pickup name and position."""

    name: str
    origin: tuple[float, float, float]


@dataclass
class BotLog:
    """Counters of one life, for the arena's failure reasons."""

    steps: int = 0
    flags: dict[str, int] = field(default_factory=dict)
    replans: int = 0
    jumps: int = 0
    approach_frames: int = 0
    off_graph_qu: float = float("nan")
    nav_routes: int = 0     # routes followed (joining the graph or unsticking)
    nav_frames: int = 0     # frames steered along a navigation route
    model_frames: int = 0   # frames steered by the model (waypoints, primitives)


class Bot:
    """Drives one player from a :class:`Knowledge` (see the module docstring)."""

    def __init__(self, knowledge: Knowledge, params: BotParams = BotParams()) -> None:
        self.k = knowledge
        self.params = params
        self.field = knowledge.model.potential_field
        self.policy = knowledge.model.policy
        self.reset()

    # -- life ---------------------------------------------------------------------
    def reset(self, goals: list[Goal] | None = None) -> None:
        """A new life: clear the trail, the inventory and the plan."""
        self.field.reset()
        self.goals = list(goals or [])
        self.inventory: set[str] = set()
        self.node = self.target = -1
        self.situation = None
        self.last: Perception | None = None
        self.view = None  # (pitch, yaw) the bot looks at
        self.prev_primitive: int | None = None
        self.best_dist = math.inf
        self.since_progress = 0
        self.still = 0
        self.route = None
        self.route_i = 0
        self.avoid: list[int] = []  # nav nodes a route got stuck before, this life
        self.log = BotLog()

    def picked(self, name: str) -> None:
        """A pickup event: holdable items join the inventory (the situation changes)."""
        name = canonical_name(name)
        if name.lower() not in CONSUMABLES:
            self.inventory.add(name)

    # -- perception -> plan ---------------------------------------------------------
    def observe(self, p: Perception) -> None:
        if self.view is None:
            self.view = (p.pitch, p.yaw)
        sit = self._situation_of(p)
        if self.node < 0:
            self.node = self.k.nearest_waypoint(p.origin)
            self.log.off_graph_qu = float(np.linalg.norm(self.k.waypoints[self.node] - p.origin))
            self._step(sit)
            self._route_if_far(p)
        elif sit != self.situation:
            self._step(sit)  # a pickup or damage: re-plan now
        self.situation = sit
        self._advance(p)
        self._track(p)

    def _situation_of(self, p: Perception) -> int | None:
        """The situation ``p`` puts the bot in: its vitals, its items and the weapon held."""
        items = set(self.inventory) | ({p.weapon} if p.weapon else set())
        return self.k.situation(p.health, p.armor, items)

    def _track(self, p: Perception) -> None:
        """Frames without moving (``still``) and the last perception, after each observe."""
        moved = np.linalg.norm((p.origin - self.last.origin)[:2]) if self.last is not None else 0.0
        self.still = self.still + 1 if moved < 2.0 else 0
        self.last = p

    def _step(self, sit: int | None) -> None:
        step = self.field.step(self.node, -1 if sit is None else sit)
        self.target = step.node
        self.log.steps += 1
        self.log.flags[step.flag or "field"] = self.log.flags.get(step.flag or "field", 0) + 1
        self.best_dist, self.since_progress = math.inf, 0

    def _advance(self, p: Perception) -> None:
        """Reached the target: next waypoint; no progress for long: re-locate and step."""
        d = self._target_point() - p.origin
        flat = float(np.hypot(d[0], d[1]))
        if flat < self.params.reach_qu and abs(d[2]) < 56.0:
            self.node = self.target
            self._step(self.situation)
            return
        if flat < self.best_dist - 8.0:
            self.best_dist, self.since_progress = flat, 0
        else:
            self.since_progress += 1
        if self.since_progress >= self.params.replan_frames:
            self.node = self.k.nearest_waypoint(p.origin)
            self.log.replans += 1
            self._step(self.situation)
            self._route_if_far(p, stuck=True)

    # -- navigation routes -------------------------------------------------------------
    def _route_if_far(self, p: Perception, stuck: bool = False) -> None:
        """Follow the map's navigation to the target when it is far (or the bot is stuck: a
        route it was stuck on avoids the node it could not reach, next time)."""
        nav = getattr(self.k, "nav", None)
        old, self.route = self.route, None
        if nav is None or self.target < 0:
            return
        far = np.linalg.norm((self._target_point() - p.origin)[:2]) > self.params.nav_join_qu
        if stuck and old is not None and old.nodes is not None:
            self.avoid.append(int(old.nodes[min(self.route_i, len(old.nodes) - 1)]))
        if far or stuck:
            self.route = nav.route(p.origin, self._target_point(), self.avoid)
            self.route_i = 1 if self.route is not None and len(self.route.points) > 1 else 0
            self.log.nav_routes += self.route is not None

    def _route_point(self, p: Perception) -> tuple[np.ndarray, str] | None:
        """The route point to head for (passing those reached), None once the route is done."""
        r = self.route
        while r is not None and self.route_i < len(r.points):
            d = r.points[self.route_i] - p.origin
            if np.hypot(d[0], d[1]) > self.params.nav_reach_qu or abs(d[2]) > 40.0:
                return r.points[self.route_i], r.kinds[self.route_i]
            self.route_i += 1
            self.best_dist, self.since_progress = math.inf, 0  # passing route points is progress
        self.route = None
        return None

    def goal_point(self, p: Perception) -> np.ndarray | None:
        """The next goal item when it is close enough on the same floor to walk to."""
        if not self.goals:
            return None
        g = np.asarray(self.goals[0].origin, float)
        d = g - p.origin
        if np.hypot(d[0], d[1]) < self.params.approach_qu and abs(d[2]) < 40.0:
            return g
        return None

    def _target_point(self) -> np.ndarray:
        return self.k.waypoints[self.target]

    # -- plan -> command -------------------------------------------------------------
    def command(self) -> Command:
        p = self.last
        leg = self._route_point(p) if self.route is not None else None
        if leg is not None:
            return self._nav_command(p, *leg)
        self.log.model_frames += 1
        goal = self.goal_point(p)
        aim = goal if goal is not None else self._target_point()
        if goal is not None:
            self.log.approach_frames += 1
        d = aim - p.origin
        err = wrap180(math.degrees(math.atan2(d[1], d[0])) - self.view[1])
        turn = max(-self.params.max_turn_deg, min(self.params.max_turn_deg, err))
        fwd = RUN * max(math.cos(math.radians(err)), 0.0) if abs(err) < 90 else 0.0
        if self.params.motion == "direct" or self.k.primitives is None:
            cmd = Command(pitch=0.0, yaw=self.view[1] + turn, forward=fwd)
        else:
            cmd = self._primitive(p, turn, fwd, -math.sin(math.radians(err)) * RUN * 0.3)
        if self.still >= self.params.stuck_frames and (cmd.forward > 50 or abs(cmd.side) > 50):
            cmd.up, self.still = JUMP_UP, 0
            cmd.forward = max(cmd.forward, RUN)
            self.log.jumps += 1
        self.view = (cmd.pitch, cmd.yaw)
        return cmd

    def _nav_command(self, p: Perception, point: np.ndarray, kind: str) -> Command:
        """Straight at the next route point, jumping or climbing as its move says."""
        self.log.nav_frames += 1
        d = point - p.origin
        err = wrap180(math.degrees(math.atan2(d[1], d[0])) - self.view[1])
        turn = max(-self.params.max_turn_deg, min(self.params.max_turn_deg, err))
        cmd = Command(pitch=0.0, yaw=self.view[1] + turn, forward=RUN if abs(err) < 60 else 0.0)
        if kind == "jump":
            cmd.split = JUMP_SPLIT  # the arc the graph's jumps were checked for
            cmd.up = JUMP_UP if abs(err) < 30 else 0.0
        elif kind == "ladder" and d[2] > 8:
            cmd.up = 200.0
        elif self.still >= self.params.stuck_frames:
            cmd.up, self.still = JUMP_UP, 0
            self.log.jumps += 1
        self.view = (cmd.pitch, cmd.yaw)
        return cmd

    def _primitive(self, p: Perception, turn: float, fwd: float, side: float) -> Command:
        """The primitive nearest to the wished (turn, pitch back to level, forward, side),
        eq. 4-weighted on request."""
        prim, scale = self.k.primitives, self.k.primitive_scale
        wish = np.array([turn, -self.params.pitch_pull * self.view[0], fwd, side])
        cost = (((prim[:, :4] - wish) / scale) ** 2).sum(axis=1)
        if self.params.motion == "eq4":
            s = self.k.nearest_state(p.origin, "Railgun" in self.inventory, p.armor)
            nxt = self.policy.next_state(s).value
            probs, _ = self.policy.action_probs(s, nxt, self.prev_primitive)
            if len(probs) == len(cost):
                cost = cost - 2.0 * self.params.eq4_weight * np.log(probs + 1e-9)
        a = int(np.argmin(cost))
        self.prev_primitive = a
        yaw_c, pitch_c, f, s_, up = prim[a]
        pitch = max(-60.0, min(60.0, self.view[0] + pitch_c))
        return Command(pitch=pitch, yaw=self.view[1] + yaw_c,
                       forward=float(np.clip(f, -MOVE_MAX, MOVE_MAX)),
                       side=float(np.clip(s_, -MOVE_MAX, MOVE_MAX)),
                       up=JUMP_UP if up > JUMP_PRIMITIVE_UP else 0.0, primitive=a)
