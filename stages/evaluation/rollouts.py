"""Simulated Table-1 runs on a fold's waypoint graph, clocked like the humans.

The papers ran their bots in the game; here every agent walks the waypoint
graph (:mod:`stages.evaluation.agents`) under one rule:

* a **run** starts at a spawn waypoint with a status (health, armor, items),
  feeds the agent its current situation prototype (the nearest to that status
  in the fold's situation space) and stops when every goal is reached in order
  (solved) or the clock passes ``limit_s`` (120 s, the paper's two minutes:
  "-" in the table);
* passing an item spot picks the item up, once per spot and run, whether it
  is a goal or not: the status changes (an item held, armor, health) and so
  the situation and the field. This is how the paper's set 8 failed;
* the **clock** charges each move ``i -> j`` its length over the humans'
  median speed on that edge in the training data (the map's median speed
  where the edge was never timed); staying put costs one frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import polars as pl

from stages.demo.protocol import FRAME_TIME_S  # one serverframe: the cost of not moving
from stages.learn.inventory import ARMOR_PICKUPS, HEALTH_PICKUPS
from stages.learn.prototypes import nearest_one

from .splits import TRAJ_KEY
from .tasks import Spot, collapse

LIMIT_S = 120.0
MIN_SPEED = 1.0  # qu/s; slower frame pairs are standing still, not a speed


@dataclass
class Run:
    """Outcome of one agent run on one task from one start."""

    solved: bool
    time_s: float
    goals_reached: int
    path: list[int] = field(default_factory=list)
    picked: list[str] = field(default_factory=list)


def edge_speeds(train: pl.DataFrame, col: str = "waypoint") -> tuple[pl.DataFrame, float]:
    """Median human speed per move ``src -> dst`` of ``col`` and over the map (qu/s)."""
    over = list(TRAJ_KEY)
    d = (train.filter(pl.col("alive").fill_null(True)).sort(over + ["frame"]).with_columns(
        dst=pl.col(col).shift(-1).over(over),
        dt=pl.col("time_s").shift(-1).over(over) - pl.col("time_s"),
        dist=((pl.col("x").shift(-1).over(over) - pl.col("x")) ** 2
              + (pl.col("y").shift(-1).over(over) - pl.col("y")) ** 2
              + (pl.col("z").shift(-1).over(over) - pl.col("z")) ** 2).sqrt())
        .filter(pl.col("dt") > 0).with_columns(speed=pl.col("dist") / pl.col("dt"))
        .filter(pl.col("speed") >= MIN_SPEED))
    overall = float(d.get_column("speed").median()) if d.height else 300.0
    per_edge = (d.filter(pl.col("dst") != pl.col(col))
                .group_by(pl.col(col).alias("src"), "dst")
                .agg(pl.col("speed").median()))
    return per_edge, overall


class Clock:
    """Seconds for a move between two nodes: Euclidean length / human speed."""

    def __init__(self, positions: np.ndarray, speeds: pl.DataFrame, overall: float) -> None:
        self.pos = np.asarray(positions, float)
        self.overall = overall
        self.speed = {(int(s), int(d)): float(v) for s, d, v in speeds.iter_rows()}
        self._seconds: dict[tuple[int, int], float] = {}  # a run asks for the same moves often

    def seconds(self, i: int, j: int) -> float:
        if i == j:
            return FRAME_TIME_S
        t = self._seconds.get((i, j))
        if t is None:
            length = float(np.linalg.norm(self.pos[j] - self.pos[i]))
            t = self._seconds[(i, j)] = max(length / self.speed.get((i, j), self.overall), FRAME_TIME_S)
        return t


class Situations:
    """Status -> the nearest situation prototype, in the fold's situation space."""

    def __init__(self, space, centers: np.ndarray) -> None:
        self.space, self.centers = space, np.asarray(centers, np.float64)
        self.index = {it: i for i, it in enumerate(space.items_)}
        self._known: dict[tuple, int] = {}

    def of(self, status: dict) -> int:
        key = (status["health"], status["armor"], tuple(status["inventory"]))
        if key not in self._known:  # a status changes only at a pickup: look it up once
            self._known[key] = self._nearest(status)
        return self._known[key]

    def _nearest(self, status: dict) -> int:
        if not len(self.centers):
            return -1
        x = np.zeros(2 + len(self.index))
        x[0], x[1] = status["health"] / self.space.scale, status["armor"] / self.space.scale
        for it in status["inventory"]:
            if it in self.index:
                x[2 + self.index[it]] = 1.0
        return nearest_one(x, self.centers)


#: the status of a player just spawned: full health, no armor, a blaster
FRESH = {"health": 100, "armor": 0, "inventory": [], "has_weapon": False}


def picked_up(status: dict, item: str, weapon_of_interest: str) -> dict:
    """The status after taking ``item`` (armor and health pieces add up to their caps);
    ``taken`` lists every item taken, in order (what a player remembers of its way)."""
    s = {**status, "inventory": list(status["inventory"]),
         "taken": [*status.get("taken", ()), item]}
    if item in ARMOR_PICKUPS:
        amount, cap = ARMOR_PICKUPS[item]
        s["armor"] = min(s["armor"] + amount, max(cap, s["armor"]))
    elif item in HEALTH_PICKUPS:
        amount, cap = HEALTH_PICKUPS[item]
        s["health"] = min(s["health"] + amount, max(cap, s["health"]))
    elif item not in s["inventory"]:
        s["inventory"] = sorted(s["inventory"] + [item])
    s["has_weapon"] = s.get("has_weapon", False) or item == weapon_of_interest
    return s


def run_task(agent, start: int, goals: tuple[int, ...], status: dict, spots: dict[int, list[Spot]],
             situations: Situations, clock: Clock, limit_s: float = LIMIT_S,
             weapon_of_interest: str = "Railgun",
             reached: Callable[[int, int], bool] | None = None) -> Run:
    """Run ``agent`` from ``start`` until it reaches ``goals`` in order or time runs out."""
    reached = reached or (lambda node, goal: node == goal)
    node, k, t, path, taken, picked = start, 0, 0.0, [start], set(), []

    def arrive(node: int, status: dict) -> dict:
        for i, spot in enumerate(spots.get(node, [])):
            if (node, i) not in taken:
                taken.add((node, i))
                picked.append(spot.item)
                status = {**picked_up(status, spot.item, weapon_of_interest), "pickup_t": t}
        status["t"] = t  # the run's clock, which an agent's time features read
        return status

    status = arrive(node, dict(status))
    n = len(goals)
    while k < n and reached(node, goals[k]):
        k += 1
    status = {**status, "reached": k}  # the task's progress, which a task bot's situation is
    while k < n:
        nxt = int(agent.step(node, situations.of(status), goals[k], status))
        dt = clock.seconds(node, nxt)
        if t + dt > limit_s:
            break
        t += dt
        node = nxt
        path.append(node)
        status = arrive(node, status)
        while k < n and reached(node, goals[k]):
            k += 1
        status["reached"] = k
    solved = k == n
    return Run(solved, t if solved else float("nan"), k, path, picked)


def visit_counts(paths: list[list[int]], n: int) -> np.ndarray:
    """Entries into each of ``n`` nodes over paths (repeats collapsed)."""
    out = np.zeros(n)
    for p in paths:
        a = collapse(p)
        a = a[(a >= 0) & (a < n)]
        if a.size:
            out += np.bincount(a, minlength=n)[:n]
    return out


def human_visits(test: pl.DataFrame, n: int, col: str = "waypoint") -> np.ndarray:
    """Entries into each node over living held-out trajectories (repeats collapsed)."""
    over = list(TRAJ_KEY)
    live = test.filter(pl.col("alive").fill_null(True))
    prev = pl.col(col).shift(1).over(over)
    e = live.sort(over + ["frame"]).filter(prev.is_null() | (prev != pl.col(col)))
    v = e.get_column(col).drop_nulls().to_numpy().astype(np.int64)
    return np.bincount(v[(v >= 0) & (v < n)], minlength=n).astype(float)
