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
  (the player pops a goal when the server reports its pickup at the goal).
* :func:`goal_entities`: a task's goals (item names and spot waypoints) as the
  map's item entities the server spawns, so a run's success is read from the
  server's pickups of those items.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..learn.angles import wrap180
from ..learn.artifact import Model
from .bot import RUN, Bot, BotParams
from .humanlike import HumanLike, onto_ladder
from .knowledge import Knowledge
from .mappoints import MapEntity

SPOT_MATCH_QU = 96.0  # a spot's position and the item entity it was read from
GOAL_ROUTE_QU = 512.0  # stuck this close to its goal item: route to the item (TaskBot)


@dataclass
class TaskKnowledge(Knowledge):
    """Knowledge of one task's bot: its situation is its progress (module docstring)."""

    n_goals: int = 0
    progress: int = 0
    ladders: np.ndarray | None = None  # (k, 2, 3) the map's ladder brushes (navgraph.ladder_boxes)

    def situation(self, health: float, armor: float, items: set[str]) -> int | None:
        return min(self.progress, max(self.n_goals - 1, 0))


def task_knowledge(base: Knowledge, field_, policy, n_goals: int, meta: dict,
                   ladders: np.ndarray | None = None) -> TaskKnowledge:
    """``base`` (the map's primitives, states and navigation) with a task's field and waypoints."""
    return TaskKnowledge(ladders=ladders, model=Model(policy, field_, meta), map=base.map,
                         waypoints=np.asarray(field_.coords_, float), primitives=base.primitives,
                         situation_scale=base.situation_scale, state_ids=base.state_ids,
                         state_coords=base.state_coords, state_scale=base.state_scale,
                         notes=base.notes, nav=base.nav, n_goals=n_goals)


class TaskBot(Bot):
    """A bot whose situation is its progress on its task (``TaskKnowledge.progress``).

    Stuck within ``GOAL_ROUTE_QU`` of its next goal item, its recovery route goes to the item
    itself, not to the field's next waypoint: the field has brought it there, and the last hop
    onto a ledge or up a ladder is a move the navigation graph knows (its jumps and climbs) and
    the waypoints, a straight line below the item, do not."""

    def __init__(self, knowledge: TaskKnowledge, params: BotParams = BotParams()) -> None:
        self._goals: list = []
        self.ladders = getattr(knowledge, "ladders", None)
        if self.ladders is None:
            self.ladders = np.zeros((0, 2, 3))
        super().__init__(knowledge, params)

    @property
    def goals(self) -> list:
        return self._goals

    @goals.setter
    def goals(self, goals) -> None:
        self._goals = list(goals)
        if isinstance(self.k, TaskKnowledge):
            self.k.progress = max(self.k.n_goals - len(self._goals), 0)

    def _nav_command(self, p, point: np.ndarray, kind: str):
        """A ladder leg faces into the ladder's brush until above its top, as the demonstrator
        climbs (``humanlike.onto_ladder``: pmove climbs only while the view meets the ladder);
        every other leg as the bot makes it."""
        view = self.view
        cmd = super()._nav_command(p, point, kind)
        if kind != "ladder" or not len(self.ladders):
            return cmd
        d = np.asarray(point, float) - p.origin
        way = onto_ladder(p.origin, self.ladders, d)
        err = wrap180(math.degrees(math.atan2(way[1], way[0])) - view[1])
        cmd.yaw = view[1] + max(-self.params.max_turn_deg, min(self.params.max_turn_deg, err))
        cmd.forward = RUN if abs(err) < 60 else 0.0
        self.view = (cmd.pitch, cmd.yaw)
        return cmd

    def _route_if_far(self, p, stuck: bool = False) -> None:
        super()._route_if_far(p, stuck)
        nav = getattr(self.k, "nav", None)
        if not stuck or nav is None or not self._goals:
            return
        goal = np.asarray(self._goals[0].origin, float)
        if np.linalg.norm(goal - p.origin) > GOAL_ROUTE_QU:
            return
        route = nav.route(p.origin, goal, self.avoid)
        if route is not None:
            self.log.nav_routes += self.route is None
            self.route, self.route_i = route, 1 if len(route.points) > 1 else 0
            self.log.flags["goal_route"] = self.log.flags.get("goal_route", 0) + 1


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
        return TaskBot(self.knowledge[task], params)
