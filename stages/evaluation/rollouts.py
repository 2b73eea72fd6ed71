"""Simulated runs on the learned graphs: the Table-1 analogue of the 2004 paper.

The papers ran their bots in the game; we run them on the waypoint graph
(potential field) or the state graph (Bayesian policy) and clock them with the
humans' speed:

* a **task** is a pickup sequence of a held-out trajectory: the waypoints at
  which its situation changed (``goals``), in order, with the situation in
  force before each (``situations``), cut into chunks of at most ``max_goals``;
  the human's time is from the chunk's first frame to its last pickup;
* a **run** starts an agent at a spawn node, feeds it the current situation,
  advances the situation when the agent reaches the next goal, and stops when
  every goal is reached in order (solved) or the clock passes ``limit_s``
  (120 s, the paper's two minutes: "-" in the table);
* the **clock** charges each move ``i -> j`` its length over the humans'
  median speed on that edge in the training data (the map's median speed
  where the edge was never timed); staying put costs one frame.

Agents are plain callables ``step(node, situation) -> node`` built fresh for
each run (so a pheromone trail never carries over between runs).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import polars as pl

from stages.evaluation.splits import TRAJ_KEY

LIMIT_S = 120.0
FRAME_S = 0.1  # one serverframe at 10 Hz: the cost of not moving
MIN_SPEED = 1.0  # qu/s; slower frame pairs are standing still, not a speed


@dataclass(frozen=True)
class Task:
    """One pickup sequence of a held-out trajectory."""

    task: int
    demo_id: str
    client: int
    segment: int
    start_node: int
    start_state: int
    goals: tuple[int, ...]
    situations: tuple[int, ...]
    human_s: float
    human_path: tuple[int, ...] = ()


@dataclass
class Run:
    """Outcome of one agent run on one task from one start."""

    solved: bool
    time_s: float
    goals_reached: int
    path: list[int] = field(default_factory=list)


def tasks(test: pl.DataFrame, max_goals: int = 3,
          pickups: pl.DataFrame | None = None) -> list[Task]:
    """Pickup sequences (situation changes) of held-out frames, in chunks.

    A situation change between consecutive frames of one trajectory is a
    pickup; its goal is the waypoint of the first frame in the new situation.
    ``pickups`` (``prev_sit``, ``situation``) keeps only the changes listed
    (see :func:`pickup_pairs`), so damage taken is not a goal; consecutive
    pickups at one waypoint are one goal, and one at the task's start waypoint
    is no goal (a task left without goals is dropped).
    """
    over = list(TRAJ_KEY)
    df = (test.sort(over + ["frame"]).with_columns(
        prev_sit=pl.col("situation").shift(1).over(over),
        first=pl.int_range(pl.len()).over(over) == 0))
    ev = df.filter(pl.col("prev_sit").is_not_null() & (pl.col("prev_sit") != pl.col("situation")))
    if pickups is not None:
        ev = ev.join(pickups.cast({"prev_sit": ev.schema["prev_sit"],
                                   "situation": ev.schema["situation"]}),
                     on=["prev_sit", "situation"], how="semi")
    # several pickups at one waypoint (stacked items) are one goal: keep the first
    same = pl.col("waypoint") == pl.col("waypoint").shift(1).over(over)
    ev = ev.filter(~same.fill_null(False))
    ev = ev.with_columns(k=pl.int_range(pl.len()).over(over))
    ev = ev.with_columns(chunk=pl.col("k") // max_goals)
    starts = df.filter("first").select(*over, pl.col("time_s").alias("t0"),
                                       pl.col("waypoint").alias("w0"),
                                       pl.col("state").alias("s0"),
                                       pl.col("situation").alias("sit0"))
    out: list[Task] = []
    prev_end: dict[tuple, tuple[float, int, int, int]] = {}
    grouped = ev.group_by(*over, "chunk", maintain_order=True).agg(
        pl.col("waypoint"), pl.col("prev_sit"), pl.col("time_s").last().alias("t1"),
        pl.col("situation").last().alias("sit_end"), pl.col("state").last().alias("s_end"))
    grouped = grouped.join(starts, on=over, how="left").sort(*over, "chunk")
    for r in grouped.iter_rows(named=True):
        key = tuple(r[k] for k in over)
        t0, w0, s0, _ = prev_end.get(key, (r["t0"], r["w0"], r["s0"], r["sit0"]))
        goals = [int(g) for g in r["waypoint"]]
        sits = [int(x) for x in r["prev_sit"]]
        prev_end[key] = (r["t1"], goals[-1], r["s_end"], r["sit_end"])
        while goals and goals[0] == w0:  # picked up where the task starts: no goal to reach
            goals, sits = goals[1:], sits[1:]
        if not goals:
            continue
        walked = df.filter((pl.col("demo_id") == r["demo_id"]) & (pl.col("client") == r["client"])
                           & (pl.col("segment") == r["segment"])
                           & pl.col("time_s").is_between(t0, r["t1"]))["waypoint"].to_numpy()
        out.append(Task(len(out), r["demo_id"], int(r["client"]), int(r["segment"]), int(w0),
                        int(s0), tuple(goals), tuple(sits), r["t1"] - t0,
                        tuple(int(w) for w in collapse(walked))))
    return out


def pickup_pairs(situations: pl.DataFrame) -> pl.DataFrame:
    """Situation changes ``prev_sit -> situation`` that gain something.

    A change is a pickup when the new prototype holds an item the old one does
    not (``inventory``), or has more armor or health: what an item gives. A
    change that only loses health or armor is damage, not a goal.
    """
    cols = ["situation", "health", "armor"] + (["inventory"] if "inventory" in situations.columns
                                               else [])
    s = situations.select(cols)
    pairs = s.join(s, how="cross", suffix="_new").filter(pl.col("situation") != pl.col("situation_new"))
    gain = (pl.col("armor_new") > pl.col("armor")) | (pl.col("health_new") > pl.col("health"))
    if "inventory" in cols:
        more = pl.col("inventory_new").list.set_difference(pl.col("inventory")).list.len() > 0
        gain = gain | more.fill_null(False)
    return pairs.filter(gain).select(pl.col("situation").alias("prev_sit"),
                                     pl.col("situation_new").alias("situation"))


def collapse(path) -> np.ndarray:
    """A node sequence with consecutive repeats removed."""
    a = np.asarray(path, np.int64)
    return a[np.r_[True, a[1:] != a[:-1]]] if a.size else a


def spawn_nodes(train: pl.DataFrame, n: int = 4) -> list[int]:
    """The ``n`` most common first waypoints of training trajectories (ties by id)."""
    first = (train.sort(list(TRAJ_KEY) + ["frame"]).group_by(list(TRAJ_KEY))
             .agg(pl.col("waypoint").first()))
    counts = first.group_by("waypoint").agg(pl.len().alias("c")).sort(
        ["c", "waypoint"], descending=[True, False])
    return [int(w) for w in counts.get_column("waypoint").head(n)]


def edge_speeds(train: pl.DataFrame, col: str = "waypoint") -> tuple[pl.DataFrame, float]:
    """Median human speed per move ``src -> dst`` of ``col`` and over the map (qu/s)."""
    over = list(TRAJ_KEY)
    d = (train.sort(over + ["frame"]).with_columns(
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

    def seconds(self, i: int, j: int) -> float:
        if i == j:
            return FRAME_S
        length = float(np.linalg.norm(self.pos[j] - self.pos[i]))
        return max(length / self.speed.get((i, j), self.overall), FRAME_S)


def run_task(step: Callable[[int, int], int], start: int, task: Task, clock: Clock,
             reached: Callable[[int, int], bool] | None = None,
             limit_s: float = LIMIT_S) -> Run:
    """Run one agent from ``start`` until it reaches ``task.goals`` in order or time runs out."""
    reached = reached or (lambda node, goal: node == goal)
    node, k, t, path = start, 0, 0.0, [start]
    goals, n = task.goals, len(task.goals)
    while k < n and reached(node, goals[k]):
        k += 1
    while k < n:
        nxt = int(step(node, task.situations[k]))
        dt = clock.seconds(node, nxt)
        if t + dt > limit_s:
            break
        t += dt
        node = nxt
        path.append(node)
        while k < n and reached(node, goals[k]):
            k += 1
    solved = k == n
    return Run(solved, t if solved else float("nan"), k, path)


def goal_radius(edges: pl.DataFrame) -> float:
    """How near a state-space agent must come to a goal waypoint: half a median edge,
    so the goal's own neighbours do not count as reaching it."""
    length = edges.get_column("length").drop_nulls()
    return 0.5 * float(length.median()) if len(length) else 0.0


def nearest_nodes(points: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Index of the nearest row of ``nodes`` for every row of ``points``."""
    points = np.atleast_2d(np.asarray(points, float))
    d = ((points[:, None, :] - np.asarray(nodes, float)[None, :, :]) ** 2).sum(-1)
    return np.argmin(d, axis=1)


def nearest_state(features: np.ndarray, xyz: np.ndarray, rest: np.ndarray) -> int:
    """State prototype nearest to (``xyz``, ``rest``), each dimension standardised.

    Starts the Bayesian policy at a spawn: position from the spawn waypoint,
    the other state variables (weapon, armor) from the human at the task start.
    """
    f = np.asarray(features, float)
    scale = f.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    q = np.r_[np.asarray(xyz, float), np.asarray(rest, float)]
    return int(np.argmin((((f - q) / scale) ** 2).sum(axis=1)))


class Flagged:
    """An agent's step that counts the moves its model flagged as a fallback.

    ``fn(node, situation) -> (node, flag)``; a truthy flag is a fallback (an
    unknown situation or state), counted in ``runs.flagged``.
    """

    def __init__(self, fn) -> None:
        self.fn = fn
        self.flagged = 0

    def __call__(self, node: int, situation: int) -> int:
        nxt, flag = self.fn(node, situation)
        self.flagged += bool(flag)
        return int(nxt)


def random_walk_step(src: np.ndarray, dst: np.ndarray, rng: np.random.Generator
                     ) -> Callable[[int, int], int]:
    """Uniform choice among a node's observed successors (stay where there is none)."""
    order = np.argsort(src, kind="stable")
    s, d = np.asarray(src)[order], np.asarray(dst)[order]
    nodes, first, deg = np.unique(s, return_index=True, return_counts=True)
    table = {int(n): (int(f), int(c)) for n, f, c in zip(nodes, first, deg)}

    def step(node: int, situation: int) -> int:
        f = table.get(int(node))
        if f is None:
            return int(node)
        return int(d[f[0] + rng.integers(f[1])])

    return step


def visit_counts(paths: list[list[int]], n: int) -> np.ndarray:
    """Entries into each of ``n`` nodes over paths (repeats collapsed)."""
    out = np.zeros(n)
    for p in paths:
        a = collapse(p)
        if a.size:
            out += np.bincount(a, minlength=n)[:n]
    return out


def human_visits(test: pl.DataFrame, n: int, col: str = "waypoint") -> np.ndarray:
    """Entries into each node over held-out trajectories (repeats collapsed)."""
    over = list(TRAJ_KEY)
    prev = pl.col(col).shift(1).over(over)
    e = test.sort(over + ["frame"]).filter(prev.is_null() | (prev != pl.col(col)))
    v = e.get_column(col).drop_nulls().to_numpy().astype(np.int64)
    return np.bincount(v[(v >= 0) & (v < n)], minlength=n).astype(float)
