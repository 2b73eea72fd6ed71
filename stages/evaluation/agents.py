"""The agents of the Table-1 runs: five ways to walk one fold's waypoint graph.

Every agent answers ``step(node, situation, goal, status) -> next node`` on the
same graph (the fold's observed waypoint edges), so they share the arrival
rule and the clock (:mod:`stages.evaluation.rollouts`):

* ``potential_field``: the 2004 controller, the field of the agent's current
  situation plus the avoid-the-past trail (eq. 4 of 2004);
* ``pheromone_only``: the same trail with zero forces, the paper's "explore map";
* ``random_walk``: a uniform choice among the observed exits;
* ``shortest_path``: Dijkstra to the next goal, the efficiency reference (it
  knows the goal; no other agent does);
* ``bayes``: the 2005 policy *executed*: the next desired state from P(s' | s) (or,
  with ``evaluate.bayes_forward`` ``ppm`` or ``bc``, the state nearest the next
  waypoint that next-waypoint model draws at each waypoint entered),
  a movement primitive from eq. 4, and the primitive's motion (turn, then the
  forward/side/up velocity for one 0.1 s frame) integrated from the agent's
  position and view; the agent's waypoint is the one, among its current
  waypoint and that one's exits, nearest where the motion took it (moving off
  the graph's reach snaps it back: there are no walls in a waypoint graph).

Agents are built fresh for each run, so a trail or a heading never carries over.
"""

from __future__ import annotations

import math

import numpy as np

from stages.demo.protocol import FRAME_TIME_S
from stages.learn.angles import wrap180

AGENTS = ("potential_field", "bayes", "random_walk", "pheromone_only", "shortest_path")


class Graph:
    """Observed exits and entries of every waypoint, positions, shortest paths."""

    def __init__(self, src: np.ndarray, dst: np.ndarray, length: np.ndarray, xyz: np.ndarray) -> None:
        self.n = len(xyz)
        self.xyz = np.asarray(xyz, np.float64)
        order = np.lexsort((dst, src))
        self.src, self.dst = np.asarray(src)[order], np.asarray(dst)[order]
        self.length = np.maximum(np.asarray(length, np.float64)[order], 1e-3)
        self.ptr = np.searchsorted(self.src, np.arange(self.n + 1))
        self._paths: dict[int, np.ndarray] = {}
        self._around: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def exits(self, node: int) -> np.ndarray:
        return self.dst[self.ptr[node]:self.ptr[node + 1]] if 0 <= node < self.n else self.dst[:0]

    def around(self, node: int) -> tuple[np.ndarray, np.ndarray]:
        """``node`` and its exits, and their positions (asked once a bot step: kept)."""
        if node not in self._around:
            cand = np.concatenate(([node], self.exits(node))).astype(np.int64)
            self._around[node] = cand, self.xyz[cand]
        return self._around[node]

    def predecessors_to(self, goal: int) -> np.ndarray:
        """For every node, the next node on a shortest path to ``goal`` (-1: none)."""
        if goal not in self._paths:
            from scipy.sparse import csr_matrix
            from scipy.sparse.csgraph import dijkstra

            rev = csr_matrix((self.length, (self.dst, self.src)), shape=(self.n, self.n))
            _, pred = dijkstra(rev, directed=True, indices=goal, return_predecessors=True)
            self._paths[goal] = np.where(pred < 0, -1, pred)  # reverse graph: pred = next hop
        return self._paths[goal]


class FieldAgent:
    """The potential field (or, with ``explore``, its pheromone trail alone)."""

    def __init__(self, field, rng: np.random.Generator, explore: bool = False) -> None:
        self.field, self.rng, self.explore = field, rng, explore
        self.field.reset()
        self.flagged = 0

    def step(self, node: int, situation: int, goal: int, status: dict) -> int:
        nxt, flag = self.field.step(node, -1 if self.explore else situation, self.rng)
        self.flagged += bool(flag) and not self.explore
        return nxt


class RandomWalk:
    def __init__(self, graph: Graph, rng: np.random.Generator) -> None:
        self.graph, self.rng, self.flagged = graph, rng, 0

    def step(self, node: int, situation: int, goal: int, status: dict) -> int:
        ex = self.graph.exits(node)
        return int(ex[self.rng.integers(len(ex))]) if len(ex) else int(node)


class ShortestPath:
    def __init__(self, graph: Graph) -> None:
        self.graph, self.flagged = graph, 0

    def step(self, node: int, situation: int, goal: int, status: dict) -> int:
        nxt = int(self.graph.predecessors_to(goal)[node])
        if nxt < 0:  # no way to the goal on the observed graph
            self.flagged += 1
            return int(node)
        return nxt


class BayesAgent:
    """Eq. 4 in closed loop: subgoal state, primitive, motion, waypoint (module docstring)."""

    def __init__(self, policy, primitives: np.ndarray, state_space, state_centers: np.ndarray,
                 graph: Graph, rng: np.random.Generator, start_xyz, reach: float,
                 forward=None, forward_model: str = "graph") -> None:
        self.policy, self.prims, self.graph, self.rng = policy, primitives, graph, rng
        self._motion = np.asarray(primitives, np.float64).tolist()  # rows as floats, read each step
        self.space, self.centers = state_space, np.asarray(state_centers, np.float64)
        self._mean, self._scale = state_space.mean_, state_space.scale_
        self.pos = np.asarray(start_xyz, np.float64).copy()
        self.reach = max(float(reach), 1.0)
        self.state = self.subgoal = self.prev = None
        self.yaw = None
        self.flagged = 0
        # P(s'|s) from a next-waypoint model (``stages.learn.next_waypoint``) instead of the
        # state graph: the next waypoint drawn, its nearest state the subgoal
        self.forward = forward if forward_model != "graph" else None
        self.forward_model = forward_model
        self.at, self.recent, self.visits, self.by_graph = None, [], {}, False

    def _nearest_state(self, xyz, status: dict) -> int:
        """The state prototype nearest ``xyz`` with ``status``'s weapon and armor
        (``nearest_one`` in the state space, inlined: it runs every step)."""
        x = np.array((xyz[0], xyz[1], xyz[2], float(status.get("has_weapon", False)),
                      float(status.get("armor", 0))))
        z = (x - self._mean) / self._scale
        return int(np.add.reduce((self.centers - z) ** 2, axis=1).argmin())

    def _subgoal_from_waypoint(self, node: int, status: dict) -> int | None:
        """The state nearest the next waypoint the forward model draws (None: it has none);
        bc's seconds since the last pickup on the run's clock (``t``, ``pickup_t``: what the
        rollout charges per move, as the demos' frames count them; 0 at the run's start, which
        is the demos' value too: a task starts at its previous chunk's last pickup or at its
        life's start, a spawn or free-play start at a life's start)."""
        self.recent = [*self.recent[-7:], int(node)]
        since = float(status.get("t", 0.0)) - float(status.get("pickup_t", 0.0))
        cand, p = self.forward.distribution(self.forward_model, self.recent, status, since,
                                            self.visits)
        self.visits[int(node)] = self.visits.get(int(node), 0) + 1
        if not len(cand) or not np.isfinite(p).all() or p.sum() <= 0:
            return None
        w = int(cand[self.rng.choice(len(cand), p=p / p.sum())])
        return self._nearest_state(self.graph.xyz[w], status)

    def step(self, node: int, situation: int, goal: int, status: dict) -> int:
        s = self._nearest_state(self.pos, status)
        if self.forward is not None and (node != self.at or self.subgoal is None):
            self.at = node  # a new waypoint: the forward model draws the next one
            self.subgoal = self._subgoal_from_waypoint(node, status)
            self.by_graph = self.subgoal is None  # none drawn: the graph's, until the next waypoint
            self.state = None
        if (self.forward is None or self.by_graph) and (s != self.state or self.subgoal is None):
            self.state = s  # a new state: draw the next desired one
            self.subgoal, fb = self.policy.next_state(s, self.rng)
            self.flagged += bool(fb)
        if self.yaw is None:  # face the subgoal at the start
            d = self.space.to_original(self.centers[self.subgoal][None])[0, :2] - self.pos[:2]
            self.yaw = math.degrees(math.atan2(d[1], d[0]))
        a, fb = self.policy.action(s, self.subgoal, self.prev, self.rng)
        self.flagged += bool(fb)
        self.prev = a
        yaw_change, _pitch, forward, side, up = self._motion[a]
        self.yaw = wrap180(self.yaw + yaw_change)
        r = math.radians(self.yaw)
        # extract: forward = vx cos + vy sin, side = vx sin - vy cos; inverted here
        vx = forward * math.cos(r) + side * math.sin(r)
        vy = forward * math.sin(r) - side * math.cos(r)
        self.pos += np.array([vx, vy, up]) * FRAME_TIME_S
        cand, xyz = self.graph.around(node)
        diff = xyz - self.pos
        d = np.sqrt(np.add.reduce(diff * diff, axis=1))  # (np.linalg.norm(diff, axis=1))
        i = int(d.argmin())
        nxt = int(cand[i])
        if d[i] > self.reach:  # left the graph's reach: back onto the waypoint
            self.pos = self.graph.xyz[nxt].copy()
        return nxt
