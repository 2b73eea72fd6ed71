"""A scripted player that walks navigation routes to goal items the way a person would.

The demonstrator's stand-in for the paper's human demonstrators: it follows
the shortest route on the map's navigation graph
(:class:`~stages.client.navigate.Navigator`) to each goal item in turn, but a
recording of straight lines at full speed would teach the models nothing a
human does, so the motion is varied, seeded (the same ``rng`` seed gives the
same commands for the same frames):

* **speed**: a cruise speed drawn every few seconds (mostly running, sometimes
  slower), eased towards each frame; slower before a sharp corner of the route;
* **turning**: the view turns towards where it goes with a lag (a share of the
  error per frame, capped) and a slow wander, while the moves (forward and side
  in the view's frame) keep the motion on the route; a look-ahead point along
  the route's walks cuts the graph's grid corners into curves;
* **care**: the look-ahead only cuts where a player's box passes (``clear``: a
  box trace through the map); after a few frames without progress it walks
  (``careful_speed``) straight at the route point, as the graph's moves were
  checked, until it passes one (narrow doorways);
* **pauses**: now and then, and sometimes after a pickup, it stops for a moment
  and looks around; it also waits a moment before leaving the spawn.

Jumps and ladders are made as the graph checked them: a jump run up to along its
line and taken off at its start only when running along it (pmove takes off with
the last frame's velocity), pressed again after a release when it did not carry,
sent as ``JUMP_SPLIT`` usercmds (a jump down far, at the speed its arc was checked with and
steered onto its landing in the air, ``_down_jump``); a ladder climbed from a stop on the spot the graph
checked, facing into it, held there (an 8-qu pole is lost by drifting), until above
its top. A leg without progress, or slower than ``leg_speed``, has failed: it is
noted (``failures``) and the re-route prices out that move and the nodes around the
place (a door, which the graph of the world's brushes does not see), starting from
the nearest node it can walk to; a player that does not move while it wants to
jumps (as the bot does). It
drives a :class:`~stages.client.play.Player` through the bot's calls
(``reset``, ``observe``, ``command``, ``picked``, ``goals``, ``log``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..learn.angles import wrap180
from ..maps.navmoves import jump_speed
from .bot import JUMP_SPLIT, JUMP_UP, RUN, BotLog, Command, Goal, Perception
from .navigate import Navigator, Route
from .swim import swim_up

STRAIGHT_KINDS = ("jump", "ladder", "swim")  # made exactly as the graph checked them
CLIMB_KINDS = ("ladder", "swim")  # their progress is upwards too: measured in 3-d
FLOWING_KINDS = ("walk", "step")     # the look-ahead point may run along these
WAIT_KINDS = ("door", "plat")  # a closed door opens when pushed, a plat comes: press on, wait
LADDER_NEAR_QU = 48.0  # a ladder brush this near (horizontally) is the one to climb
TOUCH_QU = 16.5  # the player box's half width and a little: where it touches a ladder
LADDER_PUSH = 60.0  # qu/s into the ladder while climbing (pmove climbs on up alone)
TAKE_OFF_QU = 15.0  # a jump takes off within half a frame's run (30 qu) of its start node
RUN_UP_QU = 40.0  # ... after running at it along the jump's line from this far behind
RISE_QU = 8.0  # the run-up's floor may rise this much behind the start
RUN_UPS_QU = (RUN_UP_QU, 32.0, 24.0, 16.0)  # ... or as far as the floor behind goes: pmove
#   runs up to 236 qu/s in 16 qu from a standstill (25-ms usercmds, accelerate 10, friction 6)
TAKE_OFF_SPEED = 210.0  # ... at this speed along the line at least (pmove jumps before it
#                         accelerates: the take-off keeps the last frame's velocity)
JUMP_SPEED, GRAVITY = 270.0, 800.0  # pmove's jump (qu/s up) and sv_gravity's default
AIR_ACCEL = 300.0  # qu/s² towards the moves while in the air (accelerate 1 x 300 qu/s)
JUMP_RISE_QU = 44.0  # the highest a jump lifts the box (270² / 1600 = 45.6), with a margin
LAND_IN_QU = 24.0  # a take-off speed aims this far past the landing floor's edge (box middle
#   16 qu past it; take_off_speed takes the 16 off again)
MIN_TAKE_OFF_SPEED = 80.0  # slower is a standing jump: taken only when stopped (_take_off)
TAKE_OFF_MARGIN = 1.2  # take off at this much of the least speed that lands (take_off_speed)
RUN_UP_TURN_DEG = 60.0  # a run-up point come at more than this off the jump's line is
#   stopped on first: a run at it carries on across the line (urbanjungle's Machinegun
#   jump takes off at the crest of a ramp; the run at its run-up went over the crest)
DROP_AIMED_QU = 40.0  # a drop deeper than this is aimed at its landing node (_drop)
DROP_MIN_SPEED = 60.0  # ... and walked off no slower than this
SWIM_FRAMES = 10  # off the ground a second: swimming, not falling (up swims up)
START_NODES = 8  # a route starts at the nearest of these nodes the player can walk to
FEET_QU = 22.0  # a point this far below the origin (and the 1 qu of swim.in_water): the feet
SWIM_START_NODES = 32  # ... or, swimming, at the nearest of these under the water it swims in
LADDER_TOP_QU = 12.0  # a ladder's end is passed only this near its height (not 40 below)
CLIMB_OVER_QU = 40.0  # a climb to a floor beside the ladder holds up to this above the floor
#   (city's pole at (1668, -700): stopped 18 qu over its floor the box fell short of it, 29 over
#   it stepped on; at (764, 516), from its corner, 24 over landed 0.5 qu inside the ledge's edge
#   even falling onto it (_fall_onto), 40 over 9 qu inside)
JUMP_Z_QU = 18.0  # a jump's ends too: beside a ledge, or below the box it starts on, is not on it
DOWN_JUMP_QU = 64.0  # a jump landing this far below its start is made at its arc's speed (_down_jump)


@dataclass(frozen=True)
class HumanParams:
    """How the motion varies (see the module docstring); speeds in qu/s, angles in degrees."""

    run_share: float = 0.65          # cruise spells at full speed; the others slower
    slow_speed: tuple[float, float] = (170.0, 260.0)
    cruise_s: tuple[float, float] = (1.5, 4.0)
    accel: float = 90.0              # commanded speed change per frame
    corner_deg: float = 50.0         # a route corner sharper than this slows it
    corner_speed: float = 160.0      # ... down to this at a U-turn
    turn_gain: tuple[float, float] = (0.35, 0.55)  # share of the view error turned per frame
    max_turn: float = 30.0           # per frame
    wander_deg: float = 5.0          # the view's slow wander around its heading
    pitch_deg: float = 4.0           # the pitch's wander around level
    lookahead_qu: float = 56.0
    pause_per_s: float = 0.06        # pauses per second of walking
    pause_after_pickup: float = 0.35
    pause_s: tuple[float, float] = (0.4, 1.4)
    start_s: tuple[float, float] = (0.2, 0.7)
    look_deg: tuple[float, float] = (25.0, 80.0)   # how far it looks aside in a pause
    reach_qu: float = 20.0           # a route point this close (horizontally) is passed
    item_qu: float = 16.0            # close enough to the item to have touched it
    replan_frames: int = 20          # no progress this long: re-route
    stuck_frames: int = 4            # not moving this long while wanting to: jump
    avoid_qu: float = 64.0           # re-routes price out the nodes this near the stuck place
    careful_frames: int = 5          # no progress this long: walk straight at the route point
    careful_speed: float = 150.0
    door_wait_frames: int = 30       # a door leg (a graph that has them) waits this much longer
    leg_speed: float = 120.0         # a leg taking longer than at this speed, plus
    leg_slack_frames: int = 20       # ... these frames, has failed: re-route without it
    keep_off_qu: float = 48.0        # routes avoid items of later goals' names (touching one
    #                                  early would take it out of order, or refuse it later)


class HumanLike:
    """Drives one player to its goals along navigation routes (module docstring)."""

    def __init__(self, nav: Navigator, rng: np.random.Generator, items: list[Goal] = (),
                 params: HumanParams = HumanParams(),
                 clear: Callable[[np.ndarray, np.ndarray], bool] | None = None,
                 ladders: np.ndarray | None = None,
                 failed_edges: list[tuple[int, int]] | None = None,
                 liquid: Callable[[np.ndarray], bool] | None = None,
                 climb_at: Callable[[np.ndarray, np.ndarray, np.ndarray],
                                    np.ndarray | None] | None = None) -> None:
        self.nav = nav
        self.climb_at = climb_at  # (a, b, ladder box) -> the graph's touching spot (or None)
        self.spots: dict[tuple, np.ndarray | None] = {}  # climb_at's, per leg
        self.liquid = liquid  # whether a player swims at an origin (swim.in_water; None: unknown)
        self.known_failed = failed_edges if failed_edges is not None else []  # earlier lives'
        self.ladders = np.zeros((0, 2, 3)) if ladders is None else np.asarray(ladders, float)
        self.clear = clear  # whether a player walks from a to b unblocked (None: assume so)
        self.rng = rng
        self.items = list(items)
        self.params = params
        self.reset([])

    # -- life ---------------------------------------------------------------------
    def reset(self, goals: list[Goal] | None = None) -> None:
        p, rng = self.params, self.rng
        self.goals = list(goals or [])
        self.log = BotLog()
        self.route: Route | None = None
        self.route_i = 0
        self.routed_to: Goal | None = None
        self.avoid: list[int] = []
        self.last: Perception | None = None
        self.view: list[float] | None = None
        self.gain = float(rng.uniform(*p.turn_gain))
        self.speed = 0.0
        self.cruise, self.cruise_left = RUN, 0
        self.wander = self.pitch_wander = 0.0
        self.pause_left = int(round(rng.uniform(*p.start_s) / 0.1))
        self.look_at: float | None = None  # where a pause looks (None: straight on)
        self.best, self.since_progress, self.still = math.inf, 0, 0
        self.careful = False
        self.failures: list[dict] = []  # the legs it failed: kind, nodes, where, why
        self.failed_edges: list[tuple[int, int]] = list(self.known_failed)
        self.run_up_for: tuple | None = None  # the jump leg the run-up point is for
        self.run_up_at: np.ndarray | None = None  # None: reached, or no room behind
        self.run_up_room = True
        self.run_up_short = False  # the run-up is shorter than RUN_UP_QU: from a stop
        self.run_up_stop = False  # come to a stop on the run-up point (short, or come at
        #                           across the jump's line: RUN_UP_TURN_DEG)
        self.short_jumps: set[tuple] = set()  # (plan, route index) of jumps run up to so
        self.depths: dict[tuple, float] = {}  # _landing_depth's, per plan and landing
        self.leg_key: tuple | None = None
        self.leg_frames = 0
        self.plan_no = 0  # routes planned: keys a leg (an id() of a freed route can recur)
        self.afloat = 0  # frames off the ground (falling, or swimming)
        self.aim: np.ndarray | None = None  # the point the last command headed for
        self.jumped = False  # the last command pressed jump (pmove jumps again only after
        #                      a command without it: PMF_JUMP_HELD)
        self.let_go: tuple | None = None  # (plan, route index) of the ladder leg up climbed
        #   to its height and left, falling onto its end: not climbed again before a landing

    def picked(self, name: str) -> None:
        if self.rng.random() < self.params.pause_after_pickup:
            self._pause()

    def _pause(self) -> None:
        p, rng = self.params, self.rng
        self.pause_left = int(round(rng.uniform(*p.pause_s) / 0.1))
        side = float(rng.choice([-1.0, 1.0]) * rng.uniform(*p.look_deg))
        self.look_at = (self.view[1] if self.view is not None else 0.0) + side

    # -- perception -> plan ---------------------------------------------------------
    def observe(self, me: Perception) -> None:
        if self.view is None:
            self.view = [me.pitch, me.yaw]
        if self.goals and self.goals[0] is not self.routed_to:
            self.avoid = []
            self._plan(me)
        moved = np.hypot(*(me.origin - self.last.origin)[:2]) if self.last is not None else 0.0
        self.still = self.still + 1 if moved < 2.0 and self.pause_left <= 0 else 0
        self.afloat = 0 if me.on_ground else self.afloat + 1
        if me.on_ground:  # (a fall that missed its floor climbs again from where it landed)
            self.let_go = None
        self.last = me
        aim = self._point()
        if aim is None:
            return
        d = aim - me.origin
        # a climb's progress is upwards: on a ladder the distance to its top node shrinks
        flat = float(np.linalg.norm(d) if self._kind() in CLIMB_KINDS else np.hypot(*d[:2]))
        if flat < self.best - 8.0:
            self.best, self.since_progress = flat, 0
        elif self.pause_left <= 0:
            self.since_progress += 1
        key = (self.plan_no, self.route_i)
        if key != self.leg_key:
            self.leg_key, self.leg_frames = key, 0
        elif self.pause_left <= 0:
            self.leg_frames += 1
        if self.since_progress >= self.params.careful_frames:
            self.careful = True
        late = self.route is not None and self.leg_frames > self._leg_budget()
        wait = self.params.door_wait_frames if self._kind() in WAIT_KINDS else 0
        if self.since_progress >= self.params.replan_frames + wait or late:
            self.log.replans += 1
            self._failed(me, "timeout" if late else "no progress")
            self.avoid += self._around(me.origin)
            self._plan(me)

    def leg(self) -> dict | None:
        """The route leg it is on: move kind, its nodes and their positions (None off a
        route)."""
        r, i = self.route, self.route_i
        if r is None or r.nodes is None or not 0 < i < len(r.points):
            return None
        return {"kind": r.kinds[i], "src": int(r.nodes[i - 1]), "dst": int(r.nodes[i]),
                "from": np.round(r.points[i - 1], 1).tolist(),
                "to": np.round(r.points[i], 1).tolist()}

    def _leg_budget(self) -> int:
        r, i = self.route, self.route_i
        if r is None or not 0 < i < len(r.points):
            return 10 ** 9
        length = float(np.linalg.norm(r.points[i] - r.points[i - 1]))
        wait = self.params.door_wait_frames if r.kinds[i] in WAIT_KINDS else 0
        return int(10.0 * length / self.params.leg_speed) + self.params.leg_slack_frames + wait

    def _failed(self, me: Perception, why: str) -> None:
        """Note the leg it failed (its kind, where) and price that move out of the next
        routes of this life."""
        leg = self.leg() or {"kind": "approach"}
        self.failures.append({**leg, "goal": self.goals[0].name if self.goals else None,
                              "at": np.round(me.origin, 1).tolist(), "why": why})
        if "src" in leg:
            self.failed_edges.append((leg["src"], leg["dst"]))

    def _around(self, xyz: np.ndarray) -> list[int]:
        """The nodes within ``avoid_qu`` of where it got stuck (a door the graph cannot see
        swings there, or a move failed): the next route goes round them if it can."""
        d = self.nav.xyz - np.asarray(xyz, float)
        near = (np.hypot(d[:, 0], d[:, 1]) < self.params.avoid_qu) & (np.abs(d[:, 2]) < 56.0)
        return np.flatnonzero(near).tolist()

    def _keep_off(self) -> list[int]:
        """Nodes near items bearing a later goal's name (or the current one's, elsewhere)."""
        names = {g.name for g in self.goals}
        spots = [g.origin for g in self.items if g.name in names and g is not self.goals[0]
                 and not np.allclose(g.origin, self.goals[0].origin)]
        if not spots:
            return []
        d = np.linalg.norm(self.nav.xyz[:, None, :2] - np.asarray(spots)[None, :, :2], axis=2)
        dz = np.abs(self.nav.xyz[:, None, 2] - np.asarray(spots)[None, :, 2])
        return np.flatnonzero(((d < self.params.keep_off_qu) & (dz < 56.0)).any(axis=1)).tolist()

    def _plan(self, me: Perception) -> None:
        goal = self.goals[0]
        self.routed_to = goal
        self.plan_no += 1
        self.route = self.nav.route(me.origin, goal.origin, self._keep_off() + self.avoid,
                                    self.failed_edges, start_node=self._start_node(me.origin))
        self.route_i = 1 if self.route is not None and len(self.route.points) > 1 else 0
        self.log.nav_routes += self.route is not None
        self.best, self.since_progress = math.inf, 0

    def _start_node(self, xyz: np.ndarray) -> int | None:
        """The nearest node it can walk to from here (on its floor, a box passing), so a
        player off the graph (fallen short of a jump) does not start at the node above. A
        swimmer starts at a node under the water it swims in, whose swims lead out: the
        nearest node was the bank above, and a bank too high for a water jump cannot be
        walked onto (urbanjungle's pool at (1560, 1888), 72 qu under its west bank)."""
        if self.clear is None or not len(self.nav.xyz):
            return None
        xyz = np.asarray(xyz, float)
        swimming = self._swims(xyz)
        for i in self.nav.near(xyz, SWIM_START_NODES if swimming else START_NODES):
            q = self.nav.xyz[i]
            if abs(q[2] - xyz[2]) <= 24.0 and self.clear(xyz, q):
                return int(i)
            if (swimming and q[2] <= xyz[2] + 24.0 and self.liquid(q)  # its floor runs on
                    and self.clear(q, np.array([xyz[0], xyz[1], q[2]]))):  # under the swimmer
                return int(i)
        return None

    def _swims(self, xyz: np.ndarray) -> bool:
        """In water to the feet (``waterlevel`` 1 or more): a swimmer riding the surface
        bobs up to 12 qu over it, its waist dry."""
        return self.liquid is not None and bool(self.liquid(np.asarray(xyz, float)
                                                            - [0.0, 0.0, FEET_QU]))

    def _run_up(self) -> np.ndarray:
        """Where to run before a jump from route point ``a``: first ``RUN_UP_QU`` behind it
        on the jump's line (when a box passes there and stands at its end: ``clear`` of a
        1-qu step from the spot towards the jump probes the floor under it; a zero-length
        way reads as solid), so that it takes off running along
        the line; then ``a`` itself. A run-up 40 qu behind city's jump off the top of the
        pole ladder at (764, 516) lay in the air over the ladder's foot: the player, at the
        top, turned away from the floor to run at it and fell 380 qu (arena 12, 6 of its 7
        stuck city runs)."""
        r, i, me = self.route, self.route_i, self.last.origin
        a, b = r.points[i], r.points[i + 1]
        u = (b - a)[:2] / max(float(np.hypot(*(b - a)[:2])), 1e-6)
        if self.run_up_for != (self.plan_no, i):
            self.run_up_for = (self.plan_no, i)
            self.run_up_at, self.run_up_room = None, self.clear is None
            for back in RUN_UPS_QU:  # the longest run-up the floor behind gives
                behind = np.array([a[0] - u[0] * back, a[1] - u[1] * back, a[2] + RISE_QU])
                # tried a little up: the floor behind may rise (city's sloped step before
                # the Shells ledge rises 7 qu in 40)
                if (self.clear is not None and self.clear(a + [0.0, 0.0, RISE_QU], behind)
                        and self.clear(behind, behind + [u[0], u[1], 0.0])):
                    self.run_up_at, self.run_up_room = behind + [0.0, 0.0, -RISE_QU], True
                    self.run_up_short = back < RUN_UP_QU
                    if self.run_up_short:
                        self.short_jumps.add(self.run_up_for)
                    self.run_up_stop = self.run_up_short or _across(
                        self.run_up_at - me, u, RUN_UP_TURN_DEG)
                    break
        if self.run_up_at is None:
            return a
        rel = me[:2] - a[:2]
        along, side = float(rel @ u), float(abs(rel[0] * u[1] - rel[1] * u[0]))
        gap = float(np.hypot(*(me[:2] - self.run_up_at[:2])))
        if self.run_up_stop:  # a short run-up, or one come at across the line, starts from
            #                   a stop on its spot, lined up
            there = gap < 8.0 and float(np.hypot(*self.last.velocity[:2])) < 80.0
        else:
            there = gap < 12.0 or (along < -8.0 and side < 8.0)
        if there:
            self.run_up_at = None  # on the line behind a: now run at it
            self.best = math.inf
            return a
        return self.run_up_at

    def _point(self) -> np.ndarray | None:
        """The route point ahead (passing those reached or overtaken), else the goal item."""
        me, r, p = self.last, self.route, self.params
        while r is not None and self.route_i < len(r.points):
            d = r.points[self.route_i] - me.origin
            flat = np.hypot(d[0], d[1])
            ahead = self.route_i + 1
            overtaken = (ahead < len(r.points) and r.kinds[ahead] in FLOWING_KINDS
                         and r.kinds[self.route_i] in FLOWING_KINDS
                         and np.hypot(*(r.points[ahead] - me.origin)[:2]) < flat - 4.0
                         and flat < p.lookahead_qu)
            jumps = r.kinds[self.route_i] == "jump" or self._kind(1) == "jump"
            high = (abs(d[2]) > (JUMP_Z_QU if jumps else 40.0)
                    or (r.kinds[self.route_i] == "ladder" and d[2] > LADDER_TOP_QU))
            if high and d[2] < 0.0 and r.kinds[self.route_i] in FLOWING_KINDS + ("drop",) \
                    and self._swims(me.origin):  # swum over: a route on the floor of the
                high = False  # water it swims in is passed above (the swim out rises anyway;
                #               holding a move, pmove's swimmer does not sink)
            run_up = self._run_up() if self._kind(1) == "jump" else None
            if run_up is not None and self.run_up_at is not None:
                return run_up  # not at the start before the run-up to it
            if (flat > p.reach_qu or high) and not overtaken:
                return r.points[self.route_i] if run_up is None else run_up
            self.route_i += 1
            self.best, self.since_progress = math.inf, 0  # passing route points is progress
            self.careful = False
        if r is not None:
            self.route = None
        return np.asarray(self.goals[0].origin, float) if self.goals else None

    def _kind(self, ahead: int = 0) -> str:
        r, i = self.route, self.route_i + ahead
        return r.kinds[i] if r is not None and i < len(r.points) else "walk"

    def _lookahead(self, point: np.ndarray) -> np.ndarray:
        """A point up to ``lookahead_qu`` ahead along the route's walks (corners cut)."""
        r, me = self.route, self.last
        if r is None or self.careful or self._kind() not in FLOWING_KINDS:
            return point
        aim = point
        for j in range(self.route_i + 1, len(r.points)):
            if r.kinds[j] not in FLOWING_KINDS or abs(r.points[j][2] - me.origin[2]) > 20.0:
                break
            if np.hypot(*(r.points[j] - me.origin)[:2]) > self.params.lookahead_qu:
                break
            if self.clear is not None and not self.clear(me.origin, r.points[j]):
                break
            aim = r.points[j]
        return aim

    def _corner(self) -> float:
        """The sharpest turn of the route within two legs ahead (degrees)."""
        r = self.route
        if r is None:
            return 0.0
        pts = [self.last.origin] + [r.points[j] for j in range(self.route_i, min(self.route_i + 3,
                                                                                 len(r.points)))]
        worst = 0.0
        for a, b, c in zip(pts, pts[1:], pts[2:]):
            u, v = (b - a)[:2], (c - b)[:2]
            if np.hypot(*u) > 1 and np.hypot(*v) > 1:
                worst = max(worst, abs(wrap180(math.degrees(math.atan2(v[1], v[0])
                                                            - math.atan2(u[1], u[0])))))
        return worst

    # -- plan -> command -------------------------------------------------------------
    def command(self) -> Command:
        cmd = self._command()
        if self.last is not None:  # in water, heading up: held up swims (swim.swim_up)
            swim_up(cmd, self.last.origin, self.aim, self.liquid)
        self.jumped = cmd.up >= 10.0  # pmove's PM_CheckJump: upmove < 10 releases the jump
        return cmd

    def _command(self) -> Command:
        me, p, rng = self.last, self.params, self.rng
        point = self.aim = self._point()
        self.wander = 0.9 * self.wander + rng.normal(0.0, p.wander_deg * 0.44)
        self.pitch_wander = 0.9 * self.pitch_wander + rng.normal(0.0, p.pitch_deg * 0.44)
        if point is None:
            return self._turned(me, self.view[1], 0.0, 0.0)
        kind = self._kind()
        d = point - me.origin
        if kind in STRAIGHT_KINDS:
            return self._straight(d, kind)
        if kind == "drop" and -d[2] > DROP_AIMED_QU:
            return self._drop(d)
        run_up = self._kind(1) == "jump"  # a jump wants the run-up it was checked with
        self.log.nav_frames += self.route is not None
        if self.pause_left > 0:
            self.pause_left -= 1
            self.speed = 0.0
            return self._turned(me, self.view[1] if self.look_at is None else self.look_at,
                                0.0, 0.0)
        if (rng.random() < p.pause_per_s * 0.1 and self._kind() == "walk"
                and self.route is not None and not self.careful and not run_up):
            self._pause()
        aim = self._lookahead(point) - me.origin
        heading = math.degrees(math.atan2(aim[1], aim[0]))
        self.cruise_left -= 1
        if self.cruise_left <= 0:
            self.cruise = RUN if rng.random() < p.run_share else float(rng.uniform(*p.slow_speed))
            self.cruise_left = int(round(rng.uniform(*p.cruise_s) / 0.1))
        want = self.cruise
        corner = self._corner()
        if corner > p.corner_deg:
            share = (corner - p.corner_deg) / (180.0 - p.corner_deg)
            want = min(want, RUN - (RUN - p.corner_speed) * share)
        if self.route is None:  # the last steps onto the item
            want = min(want, max(120.0, 3.0 * float(np.hypot(*d[:2]))))
        if self.careful:
            want = min(want, p.careful_speed)
        if run_up:  # at full speed and lined up before the take-off, as a player would be
            self.speed = self._down_jump(self.route_i + 1) or RUN  # (a jump down: its speed)
            if self._standing_start(point):  # no room to line up: come to the start slowly,
                #                              then off it as from a standstill
                self.speed = float(np.clip(3.0 * np.hypot(*d[:2]), 40.0, RUN))
            elif self.run_up_at is not None and self.run_up_stop:  # come to a stop on it
                self.speed = float(np.clip(4.0 * np.hypot(*d[:2]), 0.0, RUN))
            return self._turned(me, heading, heading, self.speed, snap=True)
        self.speed += float(np.clip(want - self.speed, -p.accel, p.accel))
        cmd = self._turned(me, heading + self.wander, heading, self.speed)
        if self.still >= p.stuck_frames and self.speed > 50 and kind not in WAIT_KINDS:
            cmd.up, self.still = JUMP_UP, 0
            self.log.jumps += 1
        elif self.afloat >= SWIM_FRAMES and d[2] > 16.0:  # off the ground this long: in
            cmd.up = 200.0  # water (a fall is over sooner); swim up to the route point
        return cmd

    def _turned(self, me: Perception, look: float, heading: float, speed: float,
                snap: bool = False) -> Command:
        """Turn the view part of the way to ``look`` (``snap``: all of it, up to 45 degrees);
        move at ``speed`` towards ``heading`` whatever the view (forward and side in the view's
        frame), slower when looking away."""
        p = self.params
        err = wrap180(look - self.view[1])
        gain, cap = (1.0, 45.0) if snap else (self.gain, p.max_turn)
        yaw = self.view[1] + float(np.clip(gain * err, -cap, cap))
        off = math.radians(wrap180(heading - yaw))
        speed *= float(np.clip(1.3 * math.cos(off), 0.35, 1.0))
        pitch = float(np.clip(self.pitch_wander, -10.0, 10.0))
        self.view = [pitch, yaw]
        return Command(pitch=pitch, yaw=yaw, forward=speed * math.cos(off),
                       side=-speed * math.sin(off))

    def _onto_ladder(self, d: np.ndarray) -> np.ndarray:
        """Where to face on a ladder leg (:func:`onto_ladder`)."""
        return onto_ladder(self.last.origin, self.ladders, d)

    def _climb(self) -> Command | None:
        """A ladder leg as the graph checked it: to the spot touching the ladder where the
        graph's climb starts (:meth:`_touch`), then facing straight into the brush (forward, up held, sideways
        moves keeping the box on that line: an 8-qu pole is lost by drifting off it) until
        above its top, or, for a leg up to a floor beside the ladder below its top, up to that
        floor's height (:func:`climb_top`). None when no ladder is near the start or the
        player is above that height."""
        r, i, me = self.route, self.route_i, self.last.origin
        if r is None or not 0 < i < len(r.points) or not len(self.ladders):
            return None
        if self.let_go == (self.plan_no, i):  # falling onto the end: climbing again would
            return None  #                        pull the box back to the ladder, off the floor
        a = r.points[i - 1]
        lo, hi = self.ladders[:, 0], self.ladders[:, 1]
        gap = ladder_gaps(a, self.ladders)
        k = int(np.argmin(gap))
        if gap[k] > LADDER_NEAR_QU or me[2] > climb_top(a, r.points[i], hi[k, 2]):
            return None
        touch = self._touch(a, r.points[i], k)
        face = np.clip(touch, lo[k, :2], hi[k, :2]) - touch
        if np.hypot(*face) < 1.0:
            face = (lo[k, :2] + hi[k, :2]) / 2 - touch
        f = face / max(float(np.hypot(*face)), 1e-6)
        off = me[:2] - touch
        gap = float(np.hypot(*off))
        moving = float(np.hypot(*self.last.velocity[:2])) > 60.0
        if me[2] < a[2] + 16.0 and (gap > 6.0 or moving):  # not at the spot, or not stopped
            # there (a climb keeps the way in's speed along the ladder, and slides off it):
            # walk there at 120 qu/s at least (slower, ground friction holds it in place)
            fast = float(np.clip(gap * 10, 120, RUN)) if gap > 6.0 else gap * 10
            wish, up = -off / max(gap, 1e-6) * fast, 0.0
        else:  # a light push into it, the box held on the spot (a hard push at a pole's
            #      corner slides the box round it and off)
            wish, up = f * LADDER_PUSH - np.clip(off * 10.0, -150.0, 150.0), 200.0
        err = wrap180(math.degrees(math.atan2(f[1], f[0])) - self.view[1])
        yaw = self.view[1] + float(np.clip(err, -45.0, 45.0))
        y = math.radians(yaw)
        self.view, self.speed = [0.0, yaw], RUN
        return Command(pitch=0.0, yaw=yaw, forward=float(wish @ [math.cos(y), math.sin(y)]),
                       side=float(wish @ [math.sin(y), -math.cos(y)]), up=up)

    def _touch(self, a: np.ndarray, b: np.ndarray, k: int) -> np.ndarray:
        """Where a climb ``a`` -> ``b`` on ladder ``k`` starts: the spot the graph's box traces
        went from (``climb_at``, ``navgraph.climb_spot``), else the one nearest ``a``."""
        lo, hi = self.ladders[k]
        if self.climb_at is not None:
            key = (k, *np.round(a, 1), *np.round(b, 1))
            if key not in self.spots:
                self.spots[key] = self.climb_at(a, b, self.ladders[k])
            if self.spots[key] is not None:
                return self.spots[key]
        return np.clip(a[:2], lo[:2] - TOUCH_QU, hi[:2] + TOUCH_QU)

    def _off_ladder(self) -> bool:
        """Whether a ladder leg up has climbed to its end's height (:func:`climb_top`):
        then it heads for the end, not into the ladder."""
        r, i = self.route, self.route_i
        if r is None or not 0 < i < len(r.points):
            return False
        a, b = r.points[i - 1], r.points[i]
        return b[2] > a[2] and self.last.origin[2] > climb_top(a, b, math.inf)

    def _standing_start(self, a: np.ndarray) -> bool:
        """Whether the jump from ``a`` must start from (nearly) standing: no room to run up
        along its line and the way in more than 30 degrees off it."""
        r, i = self.route, self.route_i
        if self.run_up_room or r is None or i + 1 >= len(r.points):
            return False
        u, w = (r.points[i + 1] - a)[:2], (a - self.last.origin)[:2]
        nu, nw = float(np.hypot(*u)), float(np.hypot(*w))
        return nu > 1e-6 and nw > 1e-6 and float(u @ w) / (nu * nw) < math.cos(math.radians(30))

    def _take_off(self) -> bool:
        """Whether to press jump now: the jump released since the last one (a failed
        take-off is tried again), and at the jump's start node (where the graph's arc starts;
        within ``TAKE_OFF_QU`` along the move) running fast enough along it
        (``TAKE_OFF_SPEED``; after a short run-up, :func:`take_off_speed`), or already
        stopped (at the ledge's foot: no point running into the wall). Off the ground it
        presses too while still at the start's height and fast enough (running down a
        sloped step pmove lifts off for a frame; a press held on, not released, jumps as
        soon as the box touches the step again: pmove's ``PMF_JUMP_HELD`` is set only by
        a jump made)."""
        me, r, i = self.last, self.route, self.route_i
        if self.jumped and me.on_ground:  # pmove jumps again only after a release
            return False
        if r is None or not 0 < i < len(r.points):
            return me.on_ground and not self.jumped
        a, b = r.points[i - 1], r.points[i]
        if b[2] - a[2] > JUMP_Z_QU and me.origin[2] > b[2] - 8.0:
            return False  # up on the ledge's floor already: only the way to its node is left
        u = (b - a)[:2]
        u = u / max(float(np.hypot(*u)), 1e-6)
        along = float((me.origin - a)[:2] @ u)
        left = float((b - me.origin)[:2] @ u)
        speed = float(me.velocity[:2] @ u)
        need, slow = TAKE_OFF_SPEED, 100.0
        down = self._down_jump(i)
        if down is not None:  # made at its arc's speed (a little under: the run's wobble)
            need, slow = 0.8 * down, 0.5 * down
        elif (self.plan_no, i - 1) in self.short_jumps:  # to the landing floor's near edge
            need = take_off_speed(left - self._landing_depth(a, b, u) + LAND_IN_QU,
                                  float(b[2] - me.origin[2]))
        fast = left > 0.0 and speed >= need
        if not me.on_ground:  # lifted off the start's floor, not yet fallen from it
            return fast and along >= -TAKE_OFF_QU and abs(me.origin[2] - a[2]) <= 8.0 \
                and -200.0 < me.velocity[2] < 100.0  # held on: not rising from a jump made
        stopped = self.leg_frames >= 2 and float(np.hypot(*me.velocity[:2])) < slow
        return (along >= -TAKE_OFF_QU and fast) or stopped

    def _down_jump(self, i: int) -> float | None:
        """The speed (qu/s) to make route leg ``i`` at when it is a jump landing more than
        ``DOWN_JUMP_QU`` below its start (None otherwise): the speed its arc was checked
        with (``navmoves.jump_speed``), with ``TAKE_OFF_MARGIN``, from ``MIN_TAKE_OFF_SPEED``
        to ``RUN``. Such a jump is a hop over a lip and a long fall: at the take-off speed of
        other jumps (``TAKE_OFF_SPEED`` and more) the fall carries the box far past its
        landing. Urbanjungle's jumps off the upper floor onto the Machinegun ledge, 240 qu
        below and 32 qu deep, were checked at 38 qu/s; run at 300, the leg driver landed in
        the pit beyond the ledge from every one of the six (each failed jump priced out
        sent the next route to its neighbour, a 16-s lap round by the ladder at (692, 704)
        each: arena 17's urbanjungle time limits)."""
        r = self.route
        if r is None or not 0 < i < len(r.points) or r.kinds[i] != "jump":
            return None
        a, b = r.points[i - 1], r.points[i]
        if b[2] - a[2] >= -DOWN_JUMP_QU:
            return None
        v = jump_speed(float(np.hypot(*(b - a)[:2])), float(b[2] - a[2]))
        return float(np.clip(TAKE_OFF_MARGIN * v, MIN_TAKE_OFF_SPEED, RUN))

    def _landing_depth(self, a: np.ndarray, b: np.ndarray, u: np.ndarray) -> float:
        """How far back from ``b`` towards ``a`` a box still lands on ``b``'s floor (qu): a
        box test from ``b`` back along the jump (``clear``: floor under the middle) in 8-qu
        steps, halved where it first fails. 0 without a box test."""
        key = (self.plan_no, tuple(np.round(b, 1)))
        if key not in self.depths:
            depth, flat = 0.0, float((b - a)[:2] @ u)
            if self.clear is not None:
                for k in np.arange(8.0, flat, 8.0):
                    p = np.array([b[0] - u[0] * k, b[1] - u[1] * k, b[2]])
                    if not self.clear(b, p):
                        break
                    depth = k / 2.0
            self.depths[key] = depth
        return self.depths[key]

    def _drop(self, d: np.ndarray) -> Command:
        """A drop onto a floor far below, landed on its node as the graph checked it (the
        box falls from the edge): on the ground, go no faster than the fall then carries
        it to the node (a run off a ledge flies past a narrow floor below: urbanjungle's
        Machinegun ledge); in the air, change the velocity towards the one that lands on
        it, with the moves, whatever the view (pmove's air control is a tenth of the
        ground's: :func:`drop_velocity`)."""
        me = self.last
        self.log.nav_frames += 1
        if me.on_ground:  # over the node already but still up (on a spawn's pad): on
            want = drop_velocity(d, 0.0)
            way = d  # along the leg, until the box is off the edge
            r, i = self.route, self.route_i
            if float(np.hypot(*d[:2])) < TOUCH_QU and r is not None and 0 < i < len(r.points):
                way = r.points[i] - r.points[i - 1]
            heading = math.degrees(math.atan2(way[1], way[0]))
            self.speed = float(np.clip(np.hypot(*want), DROP_MIN_SPEED, RUN))
            return self._turned(me, heading, heading, self.speed)
        look = math.degrees(math.atan2(d[1], d[0]))
        err = wrap180(look - self.view[1])
        yaw = self.view[1] + float(np.clip(self.gain * err, -self.params.max_turn,
                                           self.params.max_turn))
        self.view = [self.view[0], yaw]
        forward, side = onto_landing(me.velocity, d, yaw)
        return Command(pitch=self.view[0], yaw=yaw, forward=forward, side=side)

    def _fall_onto(self, d: np.ndarray) -> Command:
        """Off a ladder at its climb's height, onto the floor ``d`` away below: the moves
        change the velocity towards the one whose fall lands there (:func:`drop_velocity`),
        whatever the view, while the view turns to it. pmove caps the moves on a ladder at
        25 qu/s a side (``PM_AddCurrents``), and off it gives a tenth of the ground's
        control: turned to the floor first, then run at, the box fell past the edge of
        city's ledge beside the pole at (764, 516), 2-3 qu short of it."""
        err = wrap180(math.degrees(math.atan2(d[1], d[0])) - self.view[1])
        yaw = self.view[1] + float(np.clip(err, -45.0, 45.0))
        self.view, self.speed = [0.0, yaw], RUN
        forward, side = onto_landing(self.last.velocity, d, yaw)
        return Command(pitch=0.0, yaw=yaw, forward=forward, side=side)

    def _straight(self, d: np.ndarray, kind: str) -> Command:
        """A jump, ladder or swim leg as the bot makes it: at the point, at full speed (a
        ladder faced as :meth:`_onto_ladder` says; a swim holds up while under its end, and
        pmove's water jump lifts the box out where it presses at the bank's wall)."""
        self.log.nav_frames += 1
        climb = self._climb() if kind == "ladder" else None
        if climb is not None:
            return climb
        off = kind == "ladder" and self._off_ladder()
        leg = (self.plan_no, self.route_i)
        if ((off or self.let_go == leg) and d[2] < 0.0
                and not self.last.on_ground):  # over the end's floor: a fall onto it
            self.let_go = leg
            return self._fall_onto(d)
        way = self._onto_ladder(d) if kind == "ladder" and not off else d
        err = wrap180(math.degrees(math.atan2(way[1], way[0])) - self.view[1])
        yaw = self.view[1] + float(np.clip(err, -45.0, 45.0))
        cmd = Command(pitch=0.0, yaw=yaw, forward=RUN if abs(err) < 60 else 0.0)
        if kind == "jump":  # run at the landing whatever the view (forward and side moves):
            #                 turning first would coast on, off the ledge without a jump
            y, h = math.radians(yaw), math.atan2(way[1], way[0])
            run, down = RUN, self._down_jump(self.route_i)
            if (self.run_up_at is not None and self.run_up_stop and self.last.on_ground
                    and abs(d[2]) < JUMP_Z_QU):  # landed by the next jump's short run-up:
                run = float(np.clip(4.0 * np.hypot(*d[:2]), 0.0, RUN))  # come to a stop on it
            elif down is not None:  # a jump down: at its arc's speed
                run = down
            cmd.forward, cmd.side = run * math.cos(h - y), -run * math.sin(h - y)
            if down is not None and not self.last.on_ground:  # in the air: steered onto
                #   the landing as a drop is (_drop)
                cmd.forward, cmd.side = onto_landing(self.last.velocity, d, yaw)
            cmd.split = JUMP_SPLIT
            cmd.up = JUMP_UP if self._take_off() else 0.0  # the moves aim at the landing
            #   whatever the view: a view still turning is no reason to wait (a short run-up
            #   has no frame to spare)
        elif d[2] > 8:
            cmd.up = 200.0
        self.speed = RUN
        self.view = [0.0, yaw]
        return cmd


def drop_velocity(d: np.ndarray, vz: float) -> np.ndarray:
    """The horizontal velocity (qu/s) that carries a falling box over ``d`` (to the
    landing node, which lies ``-d[2]`` below) by the time it has fallen there, from an
    upward velocity ``vz``."""
    fall = max(-float(d[2]), 0.0)
    t = (vz + math.sqrt(vz * vz + 2.0 * GRAVITY * fall)) / GRAVITY
    return np.asarray(d[:2], float) / max(t, 0.1)


def onto_landing(velocity: np.ndarray, d: np.ndarray, yaw_deg: float) -> tuple[float, float]:
    """The air moves (:func:`air_moves`) that steer a box in the air with ``velocity``
    towards the velocity whose fall lands ``d`` away (:func:`drop_velocity`)."""
    want = drop_velocity(d, float(velocity[2]))
    return air_moves(want - np.asarray(velocity, float)[:2], yaw_deg)


def air_moves(dv: np.ndarray, yaw_deg: float) -> tuple[float, float]:
    """The forward and side moves (in the view's frame) that change a falling box's
    horizontal velocity by ``dv`` (qu/s) as fast as pmove's air control allows: a frame
    (0.1 s) at accelerate 1 changes it by a tenth of the wished speed, at most ``RUN``."""
    speed = float(np.clip(10.0 * np.hypot(*dv[:2]), 0.0, RUN))
    h, y = math.atan2(dv[1], dv[0]), math.radians(yaw_deg)
    return speed * math.cos(h - y), -speed * math.sin(h - y)


def _across(v: np.ndarray, u: np.ndarray, deg: float) -> bool:
    """Whether the horizontal way ``v`` is more than ``deg`` off the unit direction ``u``."""
    n = float(np.hypot(*v[:2]))
    return n > 1e-6 and float(v[:2] @ u) / n < math.cos(math.radians(deg))


def take_off_speed(left_qu: float, rise_qu: float) -> float:
    """The speed along a jump (qu/s) at which a take-off ``left_qu`` before a landing point
    lands there, ``rise_qu`` up, with a margin; from ``MIN_TAKE_OFF_SPEED`` to
    ``TAKE_OFF_SPEED``. pmove gives a jump 270 qu/s up under 800 qu/s² of gravity (yquake2
    ``PM_CheckJump``, ``sv_gravity``): the box is back down to the landing's height after
    ``t = (270 + sqrt(270² - 1600 rise)) / 800`` s, and its front edge (half a box, 16 qu,
    ahead of its middle) must be over the landing by then; the moves held at the landing add
    pmove's air acceleration (1 x 300 qu/s each second, ``PM_Accelerate`` off the ground). A
    short run-up (city's sloped step, 40 qu deep, before the Shells ledge) reaches this, not
    210."""
    if rise_qu >= JUMP_RISE_QU:
        return TAKE_OFF_SPEED
    t = (JUMP_SPEED + math.sqrt(JUMP_SPEED ** 2 - 2.0 * GRAVITY * rise_qu)) / GRAVITY
    reach = max(left_qu - 16.0 - 0.5 * AIR_ACCEL * t * t, 0.0)
    return float(np.clip(TAKE_OFF_MARGIN * reach / t, MIN_TAKE_OFF_SPEED, TAKE_OFF_SPEED))


def climb_top(a: np.ndarray, b: np.ndarray, ladder_top: float) -> float:
    """The height (a player's origin z) a climb from ``a`` to ``b`` holds up to: 8 qu under
    the ladder's top, or, where ``b`` is a floor beside the ladder below that, ``CLIMB_OVER_QU``
    over ``b``. The graph steps off a ladder at the lowest floor it reaches
    (``navgraph``); climbing on to the top instead, city's pole ladders at (1668, -700) and
    (764, 516) carried the player 230 qu past their step-off floors at z 176, which the
    demonstrator then never reached (20 and 26 failed legs in one demonstration run)."""
    top = ladder_top - 8.0
    return min(top, float(b[2]) + CLIMB_OVER_QU) if b[2] > a[2] else top


def ladder_gaps(xy: np.ndarray, ladders: np.ndarray) -> np.ndarray:
    """How far (qu, across) the point ``xy`` (its first two coordinates) lies from each ladder
    brush (``ladders``: boxes lo, hi): 0 over one."""
    near = np.clip(xy[:2], ladders[:, 0, :2], ladders[:, 1, :2]) - xy[:2]
    return np.hypot(near[:, 0], near[:, 1])


def onto_ladder(me: np.ndarray, ladders: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Where a player at ``me`` faces on a ladder leg heading ``d``: into the ladder brush
    (``ladders``: boxes lo, hi) beside it until it is above its top (pmove climbs only while
    the view's flat forward meets the ladder), then along ``d``; ``d`` when no ladder is near."""
    lo, hi = ladders[:, 0], ladders[:, 1]
    near = np.clip(me[:2], lo[:, :2], hi[:, :2]) - me[:2]
    gap = np.hypot(near[:, 0], near[:, 1])
    ok = (gap < LADDER_NEAR_QU) & (me[2] > lo[:, 2] - 40.0) & (me[2] < hi[:, 2] - 8.0)
    if not ok.any():
        return d
    k = int(np.flatnonzero(ok)[np.argmin(gap[ok])])
    into = near[k] if gap[k] > 1.0 else (lo[k, :2] + hi[k, :2]) / 2 - me[:2]
    return np.array([into[0], into[1], d[2]])
