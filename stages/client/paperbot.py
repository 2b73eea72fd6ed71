"""The paper protocol's per-task bots in game (``arena.protocol = "paper"``).

The evaluate stage's paper protocol (``stages.evaluation.paper``) fits one
potential field per demonstrated task on the graph of all the map's demos;
here each such field drives a bot on the real server:

* :class:`TaskKnowledge`: the map's knowledge (primitives, navigation graph)
  with the task's field and the fold's waypoints, and the task bot's situation:
  its progress on the task (how many goals it has reached, in order), as
  ``paper.TaskPhases`` gives it offline; the situation prototypes of all demos
  do not tell the task's items apart.
* :class:`TaskBot`: a :class:`~.bot.Bot` whose progress follows its goal list
  (the player pops a goal when the server reports its pickup at the goal). The
  model says where: where the field gives no direction (no exit of its node
  rises), it steps towards the field's peak along the learned graph, the 2004
  paper's own account of a field "approached from a direction which doesn't
  provide any local guidance" (it "effectively results in a shortest path way
  finding to the most attractive area"); at a dead end it rejoins the nearest
  waypoint with a way to the peak. Navigation says how, where the model's walk
  on its floor cannot: joining the graph, climbing to a target above, rejoining,
  recovering when stuck; those routes are driven by :class:`LegDriver`, the
  demonstrator's moves (run-ups, take-offs, ladder climbs, failed moves priced
  out), not by straight lines.
* :func:`goal_entities`: a task's goals (item names and spot waypoints) as the
  map's item entities the server spawns, so a run's success is read from the
  server's pickups of those items.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..learn.artifact import Model
from .bot import Bot, BotParams, Command, Goal
from .humanlike import (DROP_MIN_SPEED, LADDER_NEAR_QU, HumanLike, HumanParams,
                        drop_velocity, ladder_gaps, onto_landing)
from .knowledge import Knowledge
from .mappoints import MapEntity
from .pricednav import PricedNavigator
from .swim import swim_up

SPOT_MATCH_QU = 96.0  # a spot's position and the item entity it was read from
GOAL_ROUTE_QU = 512.0  # stuck this close to its goal item: route to the item (TaskBot)
FLAT_TO_PEAK = "flat_to_peak"  # the field's step flag where it gives no direction (TaskBot._step)
FLAT_SHARE = 0.005  # no exit rises by this share of the phase's range: no direction
CLIMB_QU = 40.0  # a target waypoint this far above the bot is on another floor: a climb
CLIMB_STEPS = 12  # the field's ascent followed this far to find the climb's top
DRIVE_FAILS = 3  # a route whose moves failed this often hands back to the model
DEAD_END_REJOIN = "dead_end_rejoin"  # flag: a dead end's target is the nearest way on (_rejoin)
CLIMB_ROUTE = "climb_route"  # flag: navigation climbed to a target above (_climb_if_above)
NO_WAY_UP = "no_way_up"  # flag: a target above with no route to it, stepped round (_climb_if_above)
CLIMB_SNAP_QU = 64.0  # a climb's end: the nav node this near across its waypoint (_climb_end)
CLIMB_FOOT_QU = 24.0  # ... and not this far below it (the ladder's foot, the floor left)
LADDER_TOP_QU = 64.0  # ... nor this far above the ladder brush's top (a floor beyond it)
DROP_QU = 64.0  # a target waypoint this far below the bot: the model's walk drops to it
DROP_STEER = "drop_steer"  # flag: frames of the model's walk made as a drop (_drop)
LADDER_DOWN = "ladder_down"  # flag: frames of the model's walk climbing down a ladder (_down_ladder)
DOWN_QU = 24.0  # a target this far below a player on a ladder: the walk climbs down to it
ON_LADDER_QU = 24.0  # a ladder brush this near (horizontally) holds a player off the ground
CROUCH = -400.0  # usercmd upmove: on a ladder pmove moves the player 200 qu/s down
GOAL_DROP = "goal_drop"  # flag: navigation made the drop onto the next goal item (_route_to_goal)
GOAL_DROP_TRIES = 2  # ... at most this often per goal and life (a route round, below too)
GOAL_ROUND = "goal_round"  # flag: navigation went round to the next goal item, close on the
#                           bot's floor but with no straight walk to it (_route_to_goal)
GAVE_UP = "gave_up"  # flag: a target stuck on STUCK_TRIES times given up for the life (_stuck)
STUCK_ROUND = "stuck_round"  # flag: a step to a target given up as stuck went round it
STUCK_TRIES = 2  # times stuck on one target (replans, failed routes) before it is given up
# the leg driver: the demonstrator's moves without its pauses, at full speed (a bot's errand)
DRIVER = HumanParams(run_share=1.0, pause_per_s=0.0, pause_after_pickup=0.0, start_s=(0.0, 0.0),
                     wander_deg=0.0, pitch_deg=0.0)


def _rises(row: np.ndarray, nb, node: int) -> bool:
    """Whether the field gives a direction from ``node``: an exit ``nb`` rises above it by
    ``FLAT_SHARE`` of the phase's range (``row``: the phase's potentials)."""
    tol = FLAT_SHARE * max(float(row.max() - row.min()), 1e-12)
    return float(row[nb].max()) > float(row[node]) + tol


@dataclass
class TaskKnowledge(Knowledge):
    """Knowledge of one task's bot: its situation is its progress (module docstring)."""

    n_goals: int = 0
    progress: int = 0
    ladders: np.ndarray | None = None  # (k, 2, 3) the map's ladder brushes (navgraph.ladder_boxes)
    clear: Callable | None = None  # whether a box walks a to b (demonstrator.walkable)
    failed: list = field(default_factory=list)  # navigation moves the map's runs failed
    items: list = field(default_factory=list)  # the map's items as Goals (routes keep off some)
    rest: dict = field(default_factory=dict)  # item origin -> where a player stands to take it
    liquid: Callable | None = None  # whether a player swims at an origin (swim.in_water)
    climb_at: Callable | None = None  # where a climb starts (demonstrator.climbing)

    def goal_xyz(self, goal) -> np.ndarray:
        """Where ``goal``'s item lies in game: the mapper's origin dropped to the floor, as
        the origin of a player standing there (``rest``; the origin itself when not known)."""
        return np.asarray(self.rest.get(tuple(goal.origin), goal.origin), float)

    def situation(self, health: float, armor: float, items: set[str]) -> int | None:
        return min(self.progress, max(self.n_goals - 1, 0))


def task_knowledge(base: Knowledge, field_, policy, n_goals: int, meta: dict,
                   ladders: np.ndarray | None = None, clear: Callable | None = None,
                   failed: list | None = None, items: Sequence[MapEntity] = (),
                   rest: dict | None = None, liquid: Callable | None = None,
                   climb_at: Callable | None = None) -> TaskKnowledge:
    """``base`` (the map's primitives, states and navigation) with a task's field and waypoints;
    ``failed``: a list the map's task bots share, of the navigation moves they failed;
    ``items``: the map's items (routes keep off those that would take a goal out of order);
    ``rest``: each item's origin to where a player stands to take it (``arena_paper.item_rests``);
    ``liquid``: whether a player swims at an origin (``swim.in_water``); ``climb_at``: where
    a climb starts (``demonstrator.climbing``)."""
    return TaskKnowledge(ladders=ladders, clear=clear, failed=[] if failed is None else failed,
                         liquid=liquid, climb_at=climb_at,
                         items=[Goal(e.pickup, e.origin) for e in items], rest=dict(rest or {}),
                         model=Model(policy, field_, meta), map=base.map,
                         waypoints=np.asarray(field_.coords_, float), primitives=base.primitives,
                         situation_scale=base.situation_scale, state_ids=base.state_ids,
                         state_coords=base.state_coords, state_scale=base.state_scale,
                         notes=base.notes, nav=base.nav, n_goals=n_goals)


class LegDriver(HumanLike):
    """The demonstrator's moves (``HumanLike``) driving a task bot's route to one point.

    Its routes keep off the items bearing a name of the task's goals (``task_goals``), all
    but the next goal's own: touching a later goal's item early takes it out of order, and
    another weapon of a goal's name takes the goal from the run (weapons stay: a player who
    holds one picks up no other)."""

    task_goals: tuple = ()  # the task's goals left, the next first (set per route)

    def _keep_off(self) -> list[int]:
        if not self.task_goals or not self.items:
            return []
        names, here = {g.name for g in self.task_goals}, self.task_goals[0].origin
        spots = [g.origin for g in self.items if g.name in names
                 and not np.allclose(g.origin, here)]
        if not spots:
            return []
        d = np.linalg.norm(self.nav.xyz[:, None, :2] - np.asarray(spots)[None, :, :2], axis=2)
        dz = np.abs(self.nav.xyz[:, None, 2] - np.asarray(spots)[None, :, 2])
        return np.flatnonzero(((d < self.params.keep_off_qu) & (dz < 56.0)).any(axis=1)).tolist()


class TaskBot(Bot):
    """A bot whose situation is its progress on its task (``TaskKnowledge.progress``).

    Its rules beside the map's bot (module docstring): where no exit of its node rises,
    the field's step goes to the exit nearest the phase's peak on the learned graph
    (``FLAT_TO_PEAK``, the model's move); at a dead end, navigation rejoins the nearest
    waypoint with a way to the peak (``DEAD_END_REJOIN``); a target more than ``CLIMB_QU``
    above it is climbed to, to the top of the field's ascent (``climb_top``, ``CLIMB_ROUTE``),
    and one with no navigation route up to it (a spawn pad's waypoint: the demos only left it)
    is stepped round, to the node's best other exit, for the rest of the life (``NO_WAY_UP``);
    a climb to a waypoint partway up a ladder ends on the floor at its top (``_climb_end``);
    a flat island of the learned graph with no way to the peak is left as a dead end is;
    a target it got stuck on twice in a life is given up, and the way to the peak goes round
    it (``_stuck``, ``_togo``); a goal item below it within ``approach_qu``, or close on its
    floor with no straight walk to it, is reached by navigation (``_route_to_goal``);
    stuck within ``GOAL_ROUTE_QU`` of its next goal item, its recovery route goes to the item
    itself, not to the field's next waypoint (the field has brought it there, and the last
    hop onto a ledge or up a ladder is a move the navigation graph knows and the waypoints, a
    straight line below the item, do not); and every navigation route is driven by a
    ``HumanLike`` leg driver, as the demonstrator makes its moves, until it ends, a pickup
    changes its situation, or its moves failed ``DRIVE_FAILS`` times (then the model steers
    again). Its next goal item is where the game drops it (``TaskKnowledge.goal_xyz``), not
    the mapper's origin: near it on its floor, the bot walks to it and starts no climb."""

    def __init__(self, knowledge: TaskKnowledge, params: BotParams = BotParams(),
                 seed: int = 0) -> None:
        self._goals: list = []
        self.driver: LegDriver | None = None
        self.driving = False
        nav = getattr(knowledge, "nav", None)
        if nav is not None:
            self.driver = LegDriver(PricedNavigator(nav), np.random.default_rng(seed),
                                    getattr(knowledge, "items", []), params=DRIVER,
                                    clear=getattr(knowledge, "clear", None),
                                    ladders=getattr(knowledge, "ladders", None),
                                    failed_edges=getattr(knowledge, "failed", None),
                                    liquid=getattr(knowledge, "liquid", None),
                                    climb_at=getattr(knowledge, "climb_at", None))
        super().__init__(knowledge, params)

    def reset(self, goals=None) -> None:
        super().reset(goals)
        self.driving = False
        # this life's failed moves: the map's so far (earlier lives'), and its own routes'
        self._life_failed = list(getattr(self.k, "failed", None) or [])
        self._climb_tried = -1  # the target a climb route was tried for
        self._rejoin_to = -1  # a dead end's new target, to drive to (-1: none pending)
        self._no_way: set[int] = set()  # waypoints above with no route up to them, this life
        self._given_up: set[int] = set()  # targets stuck on STUCK_TRIES times, this life
        self._stuck_on: dict[int, int] = {}  # target -> times stuck on it, this life
        self._before = -1  # the target before a stuck replan re-located the bot (_advance)
        self._togo_memo: tuple = (None, None)  # (peak, waypoints off) -> distances (_togo)
        self._goal_drops: dict[tuple, int] = {}  # (goals left, goal) -> drops driven onto it

    @property
    def goals(self) -> list:
        return self._goals

    def _goal_xyz(self) -> np.ndarray | None:
        if not self._goals:
            return None
        if isinstance(self.k, TaskKnowledge):
            return self.k.goal_xyz(self._goals[0])
        return np.asarray(self._goals[0].origin, float)

    def goal_point(self, p) -> np.ndarray | None:
        """The next goal item, where it lies in game (``TaskKnowledge.goal_xyz``: an item's
        origin may be 56 qu above the floor it drops to), when close on the same floor."""
        g = self._goal_xyz()
        if g is None:
            return None
        d = g - p.origin
        return g if np.hypot(d[0], d[1]) < self.params.approach_qu and abs(d[2]) < 40.0 else None

    @goals.setter
    def goals(self, goals) -> None:
        self._goals = list(goals)
        if isinstance(self.k, TaskKnowledge):
            self.k.progress = max(self.k.n_goals - len(self._goals), 0)

    # -- the model: the field's step, with the flat-field rule ------------------------
    def _step(self, sit) -> None:
        super()._step(sit)
        self._step_on(sit)
        if self.target in self._no_way:
            self._step_round(sit)
        elif self.target in self._given_up:
            self._step_round(sit, STUCK_ROUND)

    def _potentials(self, sit) -> np.ndarray | None:
        """The field's potentials in situation ``sit`` (fitted on first ask: the task's field
        is lazy); None for a field without them (the map's bot) or an unknown situation."""
        f = self.field
        if not hasattr(f, "potentials"):
            return None
        s, _ = f.situation_index(-1 if sit is None else int(sit))
        return f.potentials(s) if s >= 0 else None

    def _step_round(self, sit, flag: str = NO_WAY_UP) -> None:
        """The field's step went to a waypoint given up this life (``_no_way``: above with
        no route up; ``_given_up``: stuck on): the best other exit of the node by the field,
        or, where the field gives no direction from there, the other exit nearest the phase's
        peak on the learned graph, as ``_step_on`` steps (``flag``); with no other exit, a
        rejoin as at a dead end (``_rejoin``)."""
        row = self._potentials(sit)
        nb = np.array([int(n) for n in self.field.neighbours(self.node)
                       if int(n) not in self._no_way | self._given_up], int)
        if row is None:
            return
        peak = int(np.argmax(row))
        if not len(nb):  # its one way on given up: as a dead end (urbanjungle's pool)
            return self._rejoin(self.node, peak)
        togo = self._togo(peak)[nb]
        if _rises(row, nb, self.node) or not np.isfinite(togo).any():
            self.target = int(nb[int(np.argmax(row[nb]))])
        else:
            self.target = int(nb[int(np.argmin(togo))])
        self.log.flags[flag] = self.log.flags.get(flag, 0) + 1

    def _step_on(self, sit) -> None:
        """The task bot's rules on the field's step: to the peak where it is flat, a rejoin
        at a dead end (the class docstring)."""
        f, node = self.field, self.node
        row = self._potentials(sit) if node >= 0 else None
        if row is None:
            return
        nb = f.neighbours(node)
        peak = int(np.argmax(row))
        if not len(nb):
            return self._rejoin(node, peak)
        if node == peak or _rises(row, nb, node):
            return  # the field rises from here: its own step (and trail) stands
        togo = self._togo(peak)[nb]
        if not np.isfinite(togo).any():  # an island of the learned graph: as a dead end
            return self._rejoin(node, peak)
        self.target = int(nb[int(np.argmin(togo))])
        self.log.flags[FLAT_TO_PEAK] = self.log.flags.get(FLAT_TO_PEAK, 0) + 1

    def _togo(self, peak: int) -> np.ndarray:
        """Every waypoint's distance to ``peak`` on the learned graph (the field's ``dn_``),
        without the waypoints given up this life (``_no_way``, ``_given_up``): the way to
        the peak goes round what the bot could not make. Urbanjungle's north side has one
        way east on the learned graph, a jump across the pool at (1904, 2240) that the
        bot falls short of; given up, the steps from there went back to the waypoint before
        it and on to it again (74 times in a run, arena 16 before this), where round it
        they go by the south."""
        off = self._no_way | self._given_up
        if not off:
            return self.field.dn_[:, peak]
        key = (peak, frozenset(off))
        if self._togo_memo[0] != key:
            from scipy.sparse import csr_matrix
            from scipy.sparse.csgraph import dijkstra

            wp, f = self.k.waypoints, self.field
            n = len(wp)
            ex = [np.asarray(f.neighbours(i), int) for i in range(n)]
            src = np.repeat(np.arange(n), [len(e) for e in ex])
            dst = np.concatenate(ex) if n else np.zeros(0, int)
            keep = ~np.isin(src, list(off)) & ~np.isin(dst, list(off))
            w = np.linalg.norm(wp[dst] - wp[src], axis=1) / float(getattr(f, "unit_", 1.0))
            back = csr_matrix((np.maximum(w[keep], 1e-6), (dst[keep], src[keep])), shape=(n, n))
            self._togo_memo = (key, dijkstra(back, indices=peak))
        return self._togo_memo[1]

    def _rejoin(self, node: int, peak: int) -> None:
        """A dead end (a waypoint no demonstration left: they ended there, and the way in
        may be a drop), or a flat island of the learned graph with no way to the peak
        (urbanjungle's pool: two waypoints whose only exits are each other, where a run swam
        from one to the other for 90 s, arena 11): the target is the nearest waypoint that
        has exits and a way to the phase's peak on the learned graph, and navigation takes
        the bot there (``DEAD_END_REJOIN``)."""
        f, wp = self.field, self.k.waypoints
        if node == peak:
            return
        exits = np.diff(f.indptr_) > 0 if hasattr(f, "indptr_") else np.ones(len(wp), bool)
        ok = exits & np.isfinite(self._togo(peak))
        ok[node] = False
        ok[list(self._no_way | self._given_up)] = False
        if not ok.any():
            return
        d = np.linalg.norm(wp - wp[node], axis=1)
        self.target = int(np.flatnonzero(ok)[np.argmin(d[ok])])
        self._rejoin_to = self.target
        self.log.flags[DEAD_END_REJOIN] = self.log.flags.get(DEAD_END_REJOIN, 0) + 1

    # -- navigation: routes driven by the leg driver ------------------------------------
    def _drive(self, p, point: np.ndarray) -> bool:
        """Start a navigation route to ``point`` (driven by the leg driver); False without one."""
        if self.driver is None:
            return False
        self._rejoin_to = -1  # a route starts: a pending rejoin is driven by it or moot
        self.driver.reset([Goal("route", tuple(float(c) for c in point))])
        self.driver.task_goals = tuple(self._goals)
        self.driver.failed_edges = self._life_failed  # kept across this life's routes
        self.driver.view = list(self.view) if self.view is not None else None
        self.driver.observe(p)
        if self.driver.route is None:
            self.driving = False
            return False
        self.driving = True
        self.log.nav_routes += 1
        self.route = None
        return True

    def life_over(self) -> None:
        """Merge this life's failed moves into the map's shared list (``TaskKnowledge.failed``),
        once each, as ``Demonstrator.run`` does: later runs of the map price them out."""
        shared = getattr(self.k, "failed", None)
        if shared is not None:
            shared += [e for e in dict.fromkeys(self._life_failed) if e not in shared]

    def _route_if_far(self, p, stuck: bool = False) -> None:
        if stuck:  # Bot._advance re-located and stepped: round a target it now gives up
            self._stuck(self._before)
            if self.target in self._given_up:
                self._step_round(self.situation, STUCK_ROUND)
        if self.driver is None:  # no navigation graph: the map's bot
            return super()._route_if_far(p, stuck)
        self.route = None
        if self.target < 0:
            return
        goal = self._goal_xyz()
        if stuck and goal is not None and np.linalg.norm(goal - p.origin) <= GOAL_ROUTE_QU:
            if self._drive(p, goal):
                self.log.flags["goal_route"] = self.log.flags.get("goal_route", 0) + 1
                return
        far = np.linalg.norm((self._target_point() - p.origin)[:2]) > self.params.nav_join_qu
        if far or stuck:
            self._drive(p, self._target_point())

    def _advance(self, p) -> None:
        self._before = self.target  # a stuck replan re-locates and steps before it routes
        super()._advance(p)

    def _stuck(self, t: int) -> None:
        """The bot was stuck on target ``t`` (a stuck replan, ``Bot._advance``, or a route to
        it whose moves kept failing): the ``STUCK_TRIES``-th time in a life, ``t`` is given
        up (``_given_up``), and steps to it go round it (``_step_round``, ``_togo``).
        Urbanjungle's pool: the learned graph's way to Railgun from the north-west spawn
        crosses the pool at (1904, 2240) by a jump the bot falls short of; each replan
        stepped to the jump's waypoint again, 160 qu over the water, and the run swam under
        it for 77 s of its 120 (arena 15, Railgun > Shotgun > Machinegun from spawn 1).
        Twice, not more: wedged under the spawn pad a bot stands still, and the run's stuck
        rule (``Player.live``, 10 s) ends it before a third 3-s replan."""
        if t < 0:
            return
        self._stuck_on[t] = self._stuck_on.get(t, 0) + 1
        if self._stuck_on[t] < STUCK_TRIES or t in self._given_up:
            return
        self._given_up.add(t)
        self.log.flags[GAVE_UP] = self.log.flags.get(GAVE_UP, 0) + 1

    def _route_to_goal(self, p) -> bool:
        """The next goal item lies within ``approach_qu`` across and more than ``DROP_QU``
        below the bot's floor: navigation makes the drop onto it (``GOAL_DROP``), as the
        demonstrator does, at most ``GOAL_DROP_TRIES`` times per goal. The model's walk runs
        off the edge at its waypoints' pace: above urbanjungle's Machinegun, a ledge 32 qu
        deep 240 qu below the floor, it fell past the ledge into the pit, and each way back
        round took 15 s (two of the five urbanjungle runs one arena-15 draw lost); the
        route's drop made it 4 times in 4 in q2ded. A navigation route to another target
        that passes there is left for the drop too: routes to the field's waypoints beyond
        the pit ran by the ledge's edge and jumped or dropped into the pit, up to four times
        a run, and the rule never saw the bot off a route (urbanjungle's Rocket Launcher >
        Machinegun > Railgun lost from all four spawns, arena 17's first draw). True when
        it started the drop's route.

        The same goes for a goal item close on the bot's floor (the model's walk heads
        straight at it, ``goal_point``) when no box walks straight there (``GOAL_ROUND``,
        the same tries): urbanjungle's eastern Rocket Launcher lies in a corridor 48 qu wide
        beyond a block 92 qu high, and bots that came up the corridor's other side ran and
        jumped at the block until the stuck rule ended the run (all 4 stuck runs of arena
        17's two draws on the same demonstrations)."""
        if self.driver is None or not p.on_ground:
            return False
        g = self._goal_xyz()
        if g is None:
            return False
        d = g - p.origin
        if np.hypot(d[0], d[1]) >= self.params.approach_qu:
            return False
        key = (len(self._goals), tuple(g))
        if self._goal_drops.get(key, 0) >= GOAL_DROP_TRIES:
            return False  # (before the box trace below: tried out, nothing to trace for)
        if self.driving and self.driver.goals and np.allclose(self.driver.goals[0].origin, g):
            return False  # on the drop's route already
        below = d[2] < -DROP_QU
        clear = getattr(self.k, "clear", None)
        if not below and not (abs(d[2]) < 40.0 and clear is not None
                              and not clear(np.asarray(p.origin, float), g)):
            return False
        self._goal_drops[key] = self._goal_drops.get(key, 0) + 1
        if self._drive(p, g):
            flag = GOAL_DROP if below else GOAL_ROUND
            self.log.flags[flag] = self.log.flags.get(flag, 0) + 1
            return True
        return False

    def observe(self, p) -> None:
        if not self.driving:
            super().observe(p)
            self._route_to_goal(p)
            self._climb_if_above(p)
            return
        if self.view is None:
            self.view = (p.pitch, p.yaw)
        if self._route_to_goal(p):  # a route by the goal's ledge: the drop onto it instead
            self._track(p)  # (the new route's driver has observed p)
            return
        seen = len(self.driver.failures)
        self.driver.observe(p)
        for f in self.driver.failures[seen:]:  # the moves navigation failed, for runs.reason
            key = f"failed_{f['kind']}"
            self.log.flags[key] = self.log.flags.get(key, 0) + 1
        self._track(p)
        sit = self._situation_of(p)
        failing = len(self.driver.failures) >= DRIVE_FAILS  # this route's (reset per route)
        if self.driver.route is None or sit != self.situation or failing:  # route done, a
            #   pickup, or its moves keep failing (the only way left is one it cannot make):
            self.driving = False  # the model steers again, from where the route left it
            if failing and sit == self.situation:
                self._stuck(self.target)
            self.node = self.k.nearest_waypoint(p.origin)
            self.situation = sit
            self._step(sit)

    def _climb_if_above(self, p) -> None:
        """The field's target above the bot's floor (a ladder's or a ledge's waypoints, which
        the model's walk on its floor cannot reach): navigation climbs to the top of the
        field's ascent from there (``climb_top``), once per target."""
        if not self.driving and self.goal_point(p) is not None:
            return  # the goal item is near on this floor: walked to straight on, not climbed from
        if self._rejoin_to >= 0 and not self.driving:
            if self._rejoin_to == self.target and self._drive(p, self.k.waypoints[self.target]):
                return
            self._rejoin_to = -1
        if self.driving or self.target < 0 or self.target == self._climb_tried:
            return
        if self.k.waypoints[self.target][2] - p.origin[2] <= CLIMB_QU:
            return
        self._climb_tried = self.target
        if self._drive(p, self._climb_end(self.k.waypoints[self.climb_top(self.target)])):
            self.log.flags[CLIMB_ROUTE] = self.log.flags.get(CLIMB_ROUTE, 0) + 1
        elif self.driver is not None and not self._swimming(p):  # the map has no way up
            #   there from here: the model's walk would run at the wall or wedge below
            #   (urbanjungle's floating spawn pad). In water with no route (no swim out of
            #   that water, navswim.py), swimming up is the way out (swim.py).
            self._no_way.add(self.target)
            self._step_round(self.situation)

    def _climb_end(self, point: np.ndarray) -> np.ndarray:
        """Where a climb to the waypoint at ``point`` ends on the navigation graph. A waypoint
        partway up a ladder (the demos' frames on its rungs; within ``LADDER_NEAR_QU`` of a
        ladder brush and below its top) has no node beside it: the nearest, with other
        floors' distance doubled, lay on a ledge 150 qu across urbanjungle's pit, 2,980 qu
        round by the graph (both of Machinegun > Railgun > Rocket Launcher's failed runs
        from the west spawns, arena 11), where the top of the ladder is 140 qu above it. So
        there, unless its nearest node lies within ``CLIMB_SNAP_QU`` across, the climb ends
        at the node nearest it within that reach, not more than ``CLIMB_FOOT_QU`` below it
        and not above the ladder's top floor. Elsewhere (a drop's waypoints in the air
        above a floor) it ends at the nearest node, as before."""
        lad = self.driver.ladders if self.driver is not None else ()
        if not len(lad):
            return point
        lo, hi = lad[:, 0], lad[:, 1]
        gap = ladder_gaps(point, lad)
        k = int(np.argmin(gap))
        if gap[k] > LADDER_NEAR_QU or not lo[k, 2] <= point[2] <= hi[k, 2]:
            return point
        nav = self.driver.nav
        d = nav.xyz - point
        ok = (np.hypot(d[:, 0], d[:, 1]) <= CLIMB_SNAP_QU) & (d[:, 2] >= -CLIMB_FOOT_QU) \
            & (nav.xyz[:, 2] <= hi[k, 2] + LADDER_TOP_QU)
        if not ok.any() or ok[nav.nearest(point)]:
            return point
        c = np.flatnonzero(ok)
        return nav.xyz[c[int(np.argmin(np.linalg.norm(d[c], axis=1)))]]

    def _swimming(self, p) -> bool:
        liquid = getattr(self.k, "liquid", None)
        return liquid is not None and liquid(p.origin)

    def _drop(self, cmd: Command, d: np.ndarray) -> None:
        """The model's walk to a waypoint more than ``DROP_QU`` below (a floor below a
        ledge's edge), made as the demonstrator drops (``HumanLike._drop``): no faster than
        the fall then carries the box to it, and in the air the moves steer it there. At
        full speed the walk ran off the edge above urbanjungle's Machinegun ledge and landed
        in the pit 240 qu from the ledge's waypoint, five times in one run."""
        if d[2] >= -DROP_QU:
            return
        p = self.last
        if p.on_ground:
            cap = max(float(np.hypot(*drop_velocity(d, 0.0))), DROP_MIN_SPEED)
            moves = float(np.hypot(cmd.forward, cmd.side))
            if moves > cap:
                cmd.forward, cmd.side = cmd.forward * cap / moves, cmd.side * cap / moves
        else:
            cmd.forward, cmd.side = onto_landing(p.velocity, d, cmd.yaw)
        self.log.flags[DROP_STEER] = self.log.flags.get(DROP_STEER, 0) + 1

    def _down_ladder(self, cmd: Command, d: np.ndarray) -> None:
        """The model's walk to a waypoint more than ``DOWN_QU`` below while the player hangs
        on a ladder (off the ground, beside a ladder brush within its height): crouch. On a
        ladder pmove's vertical wish is 200 qu/s up or down only for a view pitched 15 degrees
        or more with a forward move, or for an up move; a level view holds the player where it
        is (yquake2 ``PM_AddCurrents``). So the walk down city's pole ladder at (-1596, -452)
        hung at z 229 for 2.5 s, and the run ended stuck (BFG10K > Grenades > Rockets from
        spawn 0, in both of arena 13's city runs)."""
        p, lad = self.last, getattr(self.k, "ladders", None)
        if p.on_ground or d[2] > -DOWN_QU or lad is None or not len(lad):
            return
        z = p.origin[2]
        near = (ladder_gaps(p.origin, lad) <= ON_LADDER_QU) & (z >= lad[:, 0, 2] - 24.0) \
            & (z <= lad[:, 1, 2] + 8.0)
        if near.any():
            cmd.up = CROUCH
            self.log.flags[LADDER_DOWN] = self.log.flags.get(LADDER_DOWN, 0) + 1

    def climb_top(self, node: int) -> int:
        """Where the field's ascent from ``node`` leads (its highest exit each step, no trail),
        at most ``CLIMB_STEPS`` waypoints on and until it would go down: past the top of a
        climb, so the route's end lies on the floor above, not on the ladder."""
        f, wp = self.field, self.k.waypoints
        row = self._potentials(self.situation)
        if row is None:
            return node
        for _ in range(CLIMB_STEPS):
            nb = f.neighbours(node)
            if not len(nb):
                break
            nxt = int(nb[int(np.argmax(row[nb]))])
            if row[nxt] <= row[node] or wp[nxt][2] < wp[node][2] - 8.0:
                break
            node = nxt
        return node

    def command(self) -> Command:
        if not self.driving:  # the model's walk; in water below its aim, held up swims up
            cmd = super().command()
            goal = self.goal_point(self.last)
            aim = goal if goal is not None else self._target_point() if self.target >= 0 else None
            swim_up(cmd, self.last.origin, aim, getattr(self.k, "liquid", None))
            if goal is None and self.target >= 0:
                d = self._target_point() - self.last.origin
                self._drop(cmd, d)
                self._down_ladder(cmd, d)
            return cmd
        self.log.nav_frames += 1
        cmd = self.driver.command()
        self.view = (cmd.pitch, cmd.yaw)
        return cmd


@dataclass(frozen=True)
class Spotted:
    """A task goal matched to the map: the entity, or why none."""

    entity: MapEntity | None
    note: str = ""


def goal_entities(goal_items: tuple[str, ...], goal_xyz: np.ndarray,
                  items: list[MapEntity]) -> list[Spotted]:
    """Each goal (its pickup name, the position of its spot) as the nearest item entity of
    that pickup name, within ``SPOT_MATCH_QU`` of the spot."""
    out = []
    for name, xyz in zip(goal_items, np.asarray(goal_xyz, float).reshape(-1, 3)):
        same = [e for e in items if e.pickup == name]
        if not same:
            out.append(Spotted(None, f"no {name} among the map's deathmatch items"))
            continue
        d = np.linalg.norm(np.array([e.origin for e in same]) - xyz, axis=1)
        i = int(np.argmin(d))
        out.append(Spotted(same[i]) if d[i] <= SPOT_MATCH_QU else
                   Spotted(None, f"the nearest {name} lies {d[i]:.0f} qu from the task's spot"))
    return out


@dataclass
class PaperBots:
    """The per-task knowledge of one map, by the arena's task id, and what could not be played."""

    knowledge: dict[int, TaskKnowledge] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def bot(self, task: int, params: BotParams) -> TaskBot:
        return TaskBot(self.knowledge[task], params, seed=task)
