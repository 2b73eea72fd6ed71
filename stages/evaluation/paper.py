"""Table 1 as the 2004 paper ran it: one bot per demonstrated task, run from SP 1-4.

The paper's humans were given a task, an item pickup sequence; each task's bot
was trained on that task's demonstrations (the waypoint map and the situations
learned from every position of the map), then run from four spawn points for
two minutes. Here:

* a **task** is a pickup sequence (the goal waypoints in order, ``Task.goals``)
  demonstrated by one or more segments of the map's demos (``tasks.tasks`` over
  all of them). Where it was demonstrated more than once, the last
  demonstration is held out: its time is the one runs are compared with, and
  no fit sees it. A task demonstrated once is run *in sample* (``in_sample``).
* its bot's **movement patterns** are the training demonstrations' walks, cut
  at each pickup and ending on the goal (``Task.phases``). In the paper a
  pattern ends where the state changes, and most changes are pickups; a pickup
  the situation prototypes do not tell apart (e.g. shells) does not end one, so
  consecutive phases in one situation are one pattern, whose potentials then
  rise through both goals. Each pattern is labelled with the situation the bot
  itself will be in when it walks it: the spawn's status after the task's
  earlier pickups (``rollouts.picked_up``), so a pickup switches the field to
  the next goal's (Figure 6 of the paper).
"""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl

from .rollouts import Situations, picked_up
from .tasks import Task

PROTOCOL = "paper"
HELD_OUT = "held_out"


@dataclass(frozen=True)
class PaperTask:
    """One demonstrated task: the demonstration runs are timed against, and those its bot learns."""

    task: int
    goals: tuple[int, ...]
    goal_items: tuple[str, ...]
    held_out: Task
    train: tuple[Task, ...]

    @property
    def in_sample(self) -> bool:
        return self.held_out in self.train


def paper_tasks(demonstrations: list[Task]) -> list[PaperTask]:
    """Group demonstrations by their goal sequence, in order of first appearance."""
    groups: dict[tuple[int, ...], list[Task]] = {}
    for d in demonstrations:
        groups.setdefault(d.goals, []).append(d)
    out = []
    for i, (goals, ds) in enumerate(groups.items()):
        held = ds[-1]
        out.append(PaperTask(i, goals, held.goal_items, held, tuple(ds[:-1]) or (held,)))
    return out


def task_patterns(task: PaperTask, status: dict, situations: Situations, map_name: str,
                  weapon_of_interest: str = "Railgun") -> pl.DataFrame:
    """The movement patterns of ``task``'s bot (graph ``patterns`` columns), from ``status``."""
    rows: list[dict] = []
    pattern = -1
    for demo in task.train:
        s, prev = dict(status), None
        for phase, item in zip(demo.phases, demo.goal_items):
            sit = situations.of(s)
            if sit != prev:
                pattern, step = pattern + 1, 0
                nodes = phase
            else:  # the same situation: the pattern goes on through this goal
                nodes = phase[1:] if rows and phase and rows[-1]["waypoint"] == phase[0] else phase
            for w in nodes:
                rows.append({"map": map_name, "pattern": pattern, "situation": sit, "step": step,
                             "waypoint": int(w)})
                step += 1
            s, prev = picked_up(s, item, weapon_of_interest), sit
    return pl.DataFrame(rows, schema={"map": pl.String, "pattern": pl.Int32, "situation": pl.Int32,
                                      "step": pl.Int32, "waypoint": pl.Int32})
