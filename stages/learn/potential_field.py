"""The 2004 controller: learned potential fields on the waypoint graph.

Thurau, Bauckhage & Sagerer 2004, sections 2.2-2.3. Per situation prototype:

1. each movement pattern m = [m_1, ..., m_k] (``graph.patterns``) assigns the
   ascending potentials 1..k to its nodes (a node visited twice in one
   pattern keeps its *last* position, so detours score below the goal);
   ``f_desired`` sums these over all patterns of the situation;
2. forces F_i on the pattern nodes minimise eq. 2,
   E = 1/2 sum_k (f_desired,k - f_k)^2, by batch gradient descent (eq. 3,
   with the descent sign) and an exponentially decaying rate;
3. the potential of eq. 1 is f_j = sum_i F_i / d_ji^2 with d_ji the shortest
   *directed* path length from j to i, so a field is only felt where its
   source can be reached (no influence through one-way paths). Distances are
   in units of the median edge length; d_ii, singular in eq. 1, is the
   parameter ``self_distance`` (default half an edge); unreachable pairs add 0.
4. ``step(node, situation)`` moves to the out-neighbour with the highest
   potential of eq. 4, f_j(t) = sum F_i / d_ji^2 - sum P_i(t) / d_ji^3, where a
   pheromone of ``deposit`` is left on the node being left every
   ``deposit_interval`` steps and every concentration evaporates linearly,
   P_i(t+1) = max(P_i(t) - diffusion * evaporation, 0). Pheromone amounts are
   relative to the field where the agent stands (the largest potential among
   the node and its exits, ``trail_scale="local"``), so one setting fits
   situations with many or few patterns, and far from every pattern, where
   eq. 1's potentials are weak but still point at the goal, the trail does not
   drown them (relative to the situation's peak, ``"global"``, it does: the
   agent then wanders as if no field were there). ``"slope"`` weighs it as the
   field's range around the agent (the largest minus the smallest potential of
   the node and its exits): for fields that climb one unit a step to a height
   that says nothing of how steep they are (the paper protocol's task bots).

Entry points: ``PotentialField(params).fit(edges, nodes, patterns, situations=None)``
(tables of one map, e.g. from ``graph.build_tables``), ``step``, ``reset``,
``run_to_goal``, ``to_arrays`` / ``from_arrays`` for the model artifact.
``PotentialField(params, lazy=True)`` fits a situation's forces when a step
first needs them (the same forces: each situation's fit is independent), so
runs that meet a few situations pay for those only.

Cost: per situation with m pattern nodes, O(m^3) for the Gram matrix and
O(n_iter m^2) for the descent; linear in the number of patterns and frames
(they only fill ``f_desired``).
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import polars as pl
import pyarrow as pa

from .frames import frame
from .waypoint_graph import distance_matrix
from .trajectories import with_xyz

# Flags of a step; "" means the learned field of the asked situation was used.
OK, SITUATION_FALLBACK, EXPLORE, DEAD_END = "", "situation_fallback", "explore", "dead_end"


@dataclass(frozen=True)
class FieldParams:
    """Parameters of the potential field (see the module docstring)."""

    self_distance: float = 0.5
    min_distance: float = 1.0    # between two nodes, in edges: no node feels a source more than one edge off
    n_iter: int = 400
    learning_rate: float = 1.0   # initial rate, in units of 1 / Lipschitz constant of grad E
    final_rate: float = 0.05     # last rate as a fraction of the first (exponential decay)
    deposit: float = 0.1
    deposit_interval: int = 1
    evaporation: float = 0.002
    diffusion: float = 1.0
    desired: str = "sum"         # f_desired over patterns: "sum" (eq. 2's) | "max" (steps to the goal)
    trail_scale: str = "local"   # the trail weighs as the field around the agent ("local"), as its
                                 # range there ("slope") or as its peak ("global")


class Step(NamedTuple):
    node: int
    flag: str


def desired_potentials(patterns: pa.Table | pl.DataFrame, n: int, how: str = "sum"
                       ) -> tuple[np.ndarray, np.ndarray]:
    """(situation ids, f_desired[situation, node]) from one map's patterns.

    ``"sum"`` (the paper): each pattern's ascending positions 1..k, summed over patterns.
    ``"max"``: each pattern's positions counted back from its end (K - steps left, K the
    situation's longest pattern), the largest over patterns. Where demonstrations of one
    goal share a corridor and then part, the sum halves at the fork, a local maximum the
    agent cannot leave; the largest "steps to the goal" rises along every pattern."""
    p = frame(patterns)
    if how == "max":
        per = (p.group_by("situation", "pattern", "waypoint")
               .agg(pl.col("step").max().alias("last"))
               .with_columns(left=pl.col("last").max().over("situation", "pattern") - pl.col("last"),
                             k=pl.col("last").max().over("situation") + 1)
               .group_by("situation", "waypoint").agg((pl.col("k") - pl.col("left")).max().alias("f")))
    else:
        per = (p.group_by("situation", "pattern", "waypoint").agg((pl.col("step").max() + 1).alias("f"))
               .group_by("situation", "waypoint").agg(pl.col("f").sum()))
    sits = np.sort(per["situation"].unique().to_numpy())
    fdes = np.zeros((len(sits), n))
    rows = np.searchsorted(sits, per["situation"].to_numpy())
    fdes[rows, per["waypoint"].to_numpy()] = per["f"].to_numpy()
    return sits, fdes


def _lipschitz(g: np.ndarray, iters: int = 50) -> float:
    """Largest eigenvalue of the Gram matrix G = K^T K by power iteration (the
    gradient's Lipschitz constant)."""
    v = np.ones(g.shape[1]) / np.sqrt(g.shape[1])
    lam = 1.0
    for _ in range(iters):
        w = g @ v
        lam = float(np.linalg.norm(w))
        if lam == 0:
            return 1.0
        v = w / lam
    return lam


def fit_forces(k: np.ndarray, fdes: np.ndarray, params: FieldParams) -> np.ndarray:
    """Gradient descent on eq. 2: F <- F + a_t K^T (f_desired - K F), a_t decaying.

    Written as F <- F + a_t (K^T f_desired - G F) with G = K^T K formed once:
    one matrix-vector product per step instead of two."""
    g = k.T @ k
    b = k.T @ fdes
    f = np.zeros(k.shape[1])
    a0 = params.learning_rate / _lipschitz(g)
    decay = params.final_rate ** (1.0 / max(params.n_iter - 1, 1))
    a = a0
    for _ in range(params.n_iter):
        f += a * (b - g @ f)
        a *= decay
    return f


class PotentialField:
    """Situation-dependent potential fields over one map's waypoint graph."""

    def __init__(self, params: FieldParams = FieldParams(), lazy: bool = False) -> None:
        self.params = params
        self.lazy = lazy  # fit a situation's forces when a step first asks for them
        self._pending = np.zeros(0, bool)  # situations whose forces are not fitted yet
        self._forget()

    # fitting --------------------------------------------------------------------------
    def fit(self, edges: pa.Table | pl.DataFrame, nodes: pa.Table | pl.DataFrame,
            patterns: pa.Table | pl.DataFrame,
            situations: pa.Table | pl.DataFrame | None = None) -> PotentialField:
        """Learn the forces of every situation seen in ``patterns`` (one map)."""
        self._fit_graph(edges, nodes)
        return self._fit_patterns(patterns, situations)

    def with_patterns(self, patterns: pa.Table | pl.DataFrame,
                      situations: pa.Table | pl.DataFrame | None = None) -> PotentialField:
        """A field on this one's graph with the forces of other ``patterns``: what ``fit``
        on the same edges and nodes gives, without the all-pairs distances again (the
        paper protocol fits one field per task on one graph). The graph's arrays are
        shared, read only; this field is left as it is."""
        out = copy.copy(self)
        return out._fit_patterns(patterns, situations)

    def _fit_graph(self, edges: pa.Table | pl.DataFrame, nodes: pa.Table | pl.DataFrame) -> None:
        """The graph's part of ``fit``: exits, entries, distances and eq. 1's kernel."""
        e, nd = frame(edges), with_xyz(nodes)
        n = int(max(nd["waypoint"].max(), e["src"].max() or 0, e["dst"].max() or 0)) + 1
        coords = np.zeros((n, 3))
        coords[nd["waypoint"].to_numpy()] = nd.select("x", "y", "z").to_numpy()
        lengths = e["length"].fill_null(0.0).to_numpy()
        unit = float(np.median(lengths[lengths > 0])) if (lengths > 0).any() else 1.0
        dn = distance_matrix(e["src"].to_numpy(), e["dst"].to_numpy(), lengths, n) / unit
        np.maximum(dn, self.params.min_distance, out=dn)
        np.fill_diagonal(dn, self.params.self_distance)
        order = np.lexsort((e["dst"].to_numpy(), e["src"].to_numpy()))
        src, dst = e["src"].to_numpy()[order], e["dst"].to_numpy()[order]
        self.indptr_ = np.searchsorted(src, np.arange(n + 1)).astype(np.int64)
        self.indices_ = dst.astype(np.int64)
        back = np.lexsort((src, dst))  # the same edges by destination: ways a node was entered
        self.rindptr_ = np.searchsorted(dst[back], np.arange(n + 1)).astype(np.int64)
        self.rindices_ = src[back].astype(np.int64)
        self.dn_ = dn.astype(np.float32)
        self.coords_ = coords
        self.unit_ = unit
        self._kernel = _inverse_power(dn, 2)

    def _fit_patterns(self, patterns: pa.Table | pl.DataFrame,
                      situations: pa.Table | pl.DataFrame | None) -> PotentialField:
        """The patterns' part of ``fit``: desired potentials, forces, the fallback."""
        n = len(self.indptr_) - 1
        sits, fdes = desired_potentials(patterns, n, self.params.desired)
        self.situations_ = sits.astype(np.int64)
        self.desired_ = fdes
        self.forces_ = np.zeros((len(sits), n))
        self.potentials_ = np.zeros((len(sits), n))
        self.fit_error_ = np.zeros(len(sits))
        self._pending = np.ones(len(sits), bool)
        self._forget()
        if not self.lazy:
            self.fit_all()
        self._set_fallback(situations)
        self.reset()
        return self

    def fit_all(self) -> PotentialField:
        """Fit every situation still pending (all of them unless ``lazy``)."""
        for s in np.flatnonzero(self._pending):
            self._fit_situation(int(s))
        return self

    def _fit_situation(self, s: int) -> None:
        on = np.flatnonzero(self.desired_[s])
        k = self._kernel[np.ix_(on, on)]
        self.forces_[s, on] = fit_forces(k, self.desired_[s, on], self.params)
        r = self.desired_[s, on] - k @ self.forces_[s, on]
        self.fit_error_[s] = 0.5 * float(r @ r)
        self.potentials_[s] = self._kernel @ self.forces_[s]
        self._pending[s] = False

    def _forget(self) -> None:
        """Drop what ``step`` keeps of the fitted arrays (a bot asks for the same few
        situations every step): the row and flag of each situation, and each row's
        potentials with their scale."""
        self._index_memo: dict[int, tuple[int, str]] = {}
        self._row_memo: dict[int, tuple[np.ndarray, float]] = {}

    def _row(self, s: int) -> tuple[np.ndarray, float]:
        if s not in self._row_memo:
            row = self._potentials(s)
            self._row_memo[s] = row, max(float(row.max()), 1e-12)
        return self._row_memo[s]

    def potentials(self, s: int) -> np.ndarray:
        """Situation row ``s``'s potentials of every node, fitted on first ask when ``lazy``
        (``potentials_[s]`` of a pending situation is still zeros)."""
        return self._row(s)[0]

    def _potentials(self, s: int) -> np.ndarray:
        if s < len(self._pending) and self._pending[s]:
            self._fit_situation(s)
        return self.potentials_[s]

    def _set_fallback(self, situations: pa.Table | pl.DataFrame | None) -> None:
        """Map every situation prototype id to the nearest one that has a field."""
        self.fallback_ids_ = np.zeros(0, dtype=np.int64)
        self.fallback_to_ = np.zeros(0, dtype=np.int64)
        if situations is None or not len(self.situations_):
            return
        s = frame(situations)
        ids = s["situation"].to_numpy().astype(np.int64)
        if "vector" in s.columns and len(s):  # the cluster prototypes in original units
            x = np.array(s["vector"].to_list(), dtype=np.float64).reshape(len(ids), -1)
        else:
            cols = [c for c, t in s.schema.items()
                    if c not in ("map", "situation", "wins", "count") and t.is_numeric()]
            x = s.select(cols).to_numpy().astype(np.float64) if cols else np.zeros((len(ids), 1))
        x = np.nan_to_num(x)
        known = np.isin(ids, self.situations_)
        if not known.any():
            return
        scale = x.std(axis=0)
        x = x / np.where(scale > 0, scale, 1.0)
        d = ((x[:, None, :] - x[None, known, :]) ** 2).sum(-1)
        self.fallback_ids_ = ids
        self.fallback_to_ = ids[known][np.argmin(d, axis=1)]

    # querying -------------------------------------------------------------------------
    def reset(self) -> None:
        """Clear the pheromone trail (start of a new life / episode)."""
        self.pheromone_ = np.zeros(len(self.indptr_) - 1)
        self.t_ = 0

    def situation_index(self, situation: int) -> tuple[int, str]:
        """Row of the field to use for ``situation`` and the flag saying why."""
        if situation not in self._index_memo:
            self._index_memo[situation] = self._situation_index(situation)
        return self._index_memo[situation]

    def _situation_index(self, situation: int) -> tuple[int, str]:
        i = int(np.searchsorted(self.situations_, situation))
        if i < len(self.situations_) and self.situations_[i] == situation:
            return i, OK
        j = np.flatnonzero(self.fallback_ids_ == situation)
        if len(j):
            return int(np.searchsorted(self.situations_, self.fallback_to_[j[0]])), SITUATION_FALLBACK
        return -1, EXPLORE

    def neighbours(self, node: int) -> np.ndarray:
        """Observed exits of ``node`` (empty for an unknown node)."""
        if not 0 <= node < len(self.indptr_) - 1:
            return self.indices_[:0]
        return self.indices_[self.indptr_[node]:self.indptr_[node + 1]]

    def entries(self, node: int) -> np.ndarray:
        """Nodes ``node`` was entered from: the way back out of a dead end."""
        if not 0 <= node < len(self.rindptr_) - 1:
            return self.rindices_[:0]
        return self.rindices_[self.rindptr_[node]:self.rindptr_[node + 1]]

    def step(self, node: int, situation: int, rng: np.random.Generator | None = None) -> Step:
        """Next waypoint from ``node`` in ``situation`` (eq. 4); never raises.

        A tie between exits (e.g. no field and no trail around yet) goes to the
        first exit, or to a random one of them when ``rng`` is given.

        Unknown situations use the nearest situation prototype that has a field
        (flag ``situation_fallback``) or, without one, the pheromone trail alone
        (``explore``). A node never seen left (a player died or the demo ended
        there) steps back along an edge it was entered by, flag ``dead_end``: a
        guess, as the way in may be a drop; a node with no edge at all stays put.
        """
        nb, dead = self.neighbours(int(node)), False
        if not len(nb):
            nb, dead = self.entries(int(node)), True
            if not len(nb):
                return Step(int(node), DEAD_END)
        s, flag = self.situation_index(int(situation))
        flag = DEAD_END if dead else flag
        if s >= 0:
            row, scale = self._row(s)
            goal = row[nb]
            if self.params.trail_scale == "local":
                scale = max(float(goal.max()), float(row[int(node)]), 1e-12 * scale)
            elif self.params.trail_scale == "slope":
                here = float(row[int(node)])
                scale = max(max(float(goal.max()), here) - min(float(goal.min()), here), 1e-12 * scale)
        else:
            goal, scale = np.zeros(len(nb)), 1.0
        active = self.pheromone_.nonzero()[0]
        if len(active):
            d3 = self.dn_[nb[:, None], active].astype(np.float64) ** 3
            goal = goal - scale * np.add.reduce(self.pheromone_[active] / d3, axis=1)
        top = float(goal.max())
        best = (goal >= top - 1e-12 * max(abs(top), 1.0)).nonzero()[0]
        pick = best[0] if rng is None or len(best) == 1 else best[rng.integers(len(best))]
        nxt = int(nb[int(pick)])
        self._lay_pheromone(int(node))
        return Step(nxt, flag)

    def _lay_pheromone(self, node: int) -> None:
        p = self.params
        self.pheromone_ = np.maximum(self.pheromone_ - p.diffusion * p.evaporation, 0.0)
        if self.t_ % max(p.deposit_interval, 1) == 0:
            self.pheromone_[node] += p.deposit
        self.t_ += 1

    def run_to_goal(self, start: int, situation: int, goal: int,
                    max_steps: int) -> tuple[bool, list[int]]:
        """Follow the field from ``start`` (fresh trail); True if ``goal`` is reached."""
        self.reset()
        path, node = [int(start)], int(start)
        for _ in range(max_steps):
            if node == goal:
                break
            nxt, _flag = self.step(node, situation)
            if nxt == node:  # nowhere to go
                break
            node = nxt
            path.append(node)
        return node == goal, path

    # persistence ----------------------------------------------------------------------
    ARRAYS = ("indptr_", "indices_", "rindptr_", "rindices_", "dn_", "coords_", "situations_",
              "desired_", "forces_", "potentials_", "fit_error_", "fallback_ids_", "fallback_to_")

    def to_arrays(self) -> dict[str, np.ndarray]:
        self.fit_all()
        return {f"field_{k.rstrip('_')}": getattr(self, k) for k in self.ARRAYS}

    def to_meta(self) -> dict:
        return {"params": dataclasses.asdict(self.params), "unit_qu": self.unit_}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> PotentialField:
        pf = cls(FieldParams(**meta["params"]))
        for k in cls.ARRAYS:
            setattr(pf, k, np.asarray(arrays[f"field_{k.rstrip('_')}"]))
        pf.unit_ = float(meta["unit_qu"])
        pf._forget()
        pf.reset()
        return pf


def _inverse_power(d: np.ndarray, p: int) -> np.ndarray:
    """1 / d^p with unreachable (inf) pairs contributing 0."""
    with np.errstate(divide="ignore"):
        out = 1.0 / np.asarray(d, dtype=np.float64) ** p
    out[~np.isfinite(out)] = 0.0
    return out
