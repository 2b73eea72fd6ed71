"""The 2005 policy: Bayesian imitation over state prototypes and primitives.

Thurau, Paczian & Bauckhage 2005, sections 2.2-2.4:

* ``next_state(s)``: the next desired state (subgoal) from the transition graph
  P(s' | s) (eq. 2), by maximum a posteriori or roulette wheel (``selection``);
* ``action(s, s', a_prev)``: the primitive by eq. 4,
  P(a | s, s', a_prev) = P(s' | s, a) P(a | s) P(a | a_prev) / (P(a) C),
  C normalising over a. Without ``a_prev`` the temporal term is left out
  (eq. 1). A pair (s, a) never observed backs off to P(s' | s), as the graph
  stage's smoothed tables do. ``eq4_weights`` (w1, w2, w3, w4) make eq. 4
  log-linear, P(s'|s,a)^w1 P(a|s)^w2 P(a|a_prev)^w3 / P(a)^w4; the paper's is
  all ones (the default), :func:`stages.learn.eq4.fit_weights` fits them.
* ``decide(s, a_prev)`` does both, the call a bot makes each tick.

Never raises in a bot loop, and never traps it. A state is *trapped* when the
observed graph (self-loops dropped) holds it in at most two states forever: no
successor, only itself, or a closed pair. A trapped state, or an id outside the
model, is replaced by the nearest state prototype (coordinates of cluster
``states``, standardised; without them the most visited) that has a successor
in the *walkable* graph, the states that can reach a strongly connected set of
three or more; that state's P(s' | s), kept on walkable successors, gives the
next state, and the result carries ``fallback=True``. The next state is never
the bot's current state while the model knows another. So every closed set of
the graph a roulette rollout moves on has three or more states: no run stays
in a dead end or a 2-cycle forever (MAP is deterministic and may still settle
on a cycle the humans' argmax forms). Without any walkable state (no strongly
connected set of three) the fallback is the nearest state with a successor
other than the trapped one. When eq. 4 gives all zeros the primitive falls
back to P(a | s), then P(a).

Entry points: ``BayesPolicy.from_tables(transitions, forward, action_given_state,
action_given_prev, action_prior, states=None, selection="map", seed=0)``
(tables of one map), ``to_arrays`` / ``from_arrays`` for the model artifact.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import polars as pl
import pyarrow as pa

from .frames import frame

SELECTIONS = ("map", "roulette")


class Choice(NamedTuple):
    value: int
    fallback: bool


class Decision(NamedTuple):
    state: int          # state actually used (after fallback)
    next_state: int
    primitive: int
    fallback: bool


def _dense(t: pl.DataFrame, rows: str, cols: str, shape: tuple[int, int]) -> np.ndarray:
    out = np.zeros(shape)
    if len(t):
        out[t[rows].to_numpy(), t[cols].to_numpy()] = t["prob"].to_numpy()
    return out


def trapped_and_walkable(transition: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Masks over states of the graph ``transition > 0`` without self-loops.

    trapped: in a closed strongly connected set of at most two states (a dead
    end, a self-loop, a closed pair); walkable: can reach a strongly connected
    set of three or more, where a walk never has to stop or swing between two.
    """
    from scipy.sparse import csr_matrix  # (scipy loads in 0.25 s: only where it is used)
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    ns = transition.shape[0]
    if ns == 0:
        return np.zeros(0, dtype=bool), np.zeros(0, dtype=bool)
    g = transition > 0
    np.fill_diagonal(g, False)
    src, dst = np.nonzero(g)
    n, lab = connected_components(csr_matrix((np.ones(len(src)), (src, dst)), shape=(ns, ns)),
                                  directed=True, connection="strong")
    size = np.bincount(lab, minlength=n)
    leaves = np.zeros(n, dtype=bool)
    leaves[lab[src][lab[src] != lab[dst]]] = True
    trapped = (size <= 2)[lab] & ~leaves[lab]
    big = (size >= 3)[lab]
    if not big.any():
        return trapped, big
    # reverse graph plus a source node ns pointing at every big-set state
    rs = np.r_[dst, np.full(int(big.sum()), ns)]
    rd = np.r_[src, np.flatnonzero(big)]
    rev = csr_matrix((np.ones(len(rs)), (rs, rd)), shape=(ns + 1, ns + 1))
    walkable = np.zeros(ns + 1, dtype=bool)
    walkable[breadth_first_order(rev, ns, directed=True, return_predecessors=False)] = True
    return trapped, walkable[:ns]


class BayesPolicy:
    """Next-state and primitive selection for one map (see the module docstring)."""

    def __init__(self, *, selection: str = "map", seed: int = 0) -> None:
        if selection not in SELECTIONS:
            raise ValueError(f"selection must be one of {SELECTIONS}, not {selection!r}")
        self.selection = selection
        self.seed = seed
        self._rng = np.random.default_rng(seed)

    @classmethod
    def from_tables(cls, transitions, forward, action_given_state, action_given_prev,
                    action_prior, states=None, *, selection: str = "map", seed: int = 0,
                    n_states: int | None = None, n_primitives: int | None = None,
                    eq4_weights: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
                    ) -> BayesPolicy:
        """Build from one map's graph tables (Arrow or polars)."""
        tr, fw = frame(transitions), frame(forward)
        pas, pap, pa_ = frame(action_given_state), frame(action_given_prev), frame(action_prior)
        st = frame(states) if states is not None else None
        s_max = max([int(x) for x in (tr["state"].max(), tr["next_state"].max(), pas["state"].max(),
                                      None if st is None else st["state"].max()) if x is not None]
                    + [-1])
        a_max = max([int(x) for x in (pa_["primitive"].max(), pas["primitive"].max(),
                                      pap["prev_primitive"].max()) if x is not None] + [-1])
        ns, na = max(n_states or 0, s_max + 1), max(n_primitives or 0, a_max + 1)
        self = cls(selection=selection, seed=seed)
        self.transition_ = _dense(tr, "state", "next_state", (ns, ns))
        self.given_state_ = _dense(pas, "state", "primitive", (ns, na))
        self.visits_ = np.zeros(ns)
        if len(pas):
            np.add.at(self.visits_, pas["state"].to_numpy(), pas["count"].to_numpy())
        self.given_prev_ = _dense(pap, "prev_primitive", "primitive", (na, na))
        self.prior_ = _dense(pa_.with_columns(r=0), "r", "primitive", (1, na))[0]
        # forward P(s'|s,a) for each edge s -> s' of the state graph: rows of length na
        edges = tr.select("state", "next_state").sort("state", "next_state")
        self.edge_src_ = edges["state"].to_numpy().astype(np.int64)
        self.edge_dst_ = edges["next_state"].to_numpy().astype(np.int64)
        keys = self.edge_src_ * ns + self.edge_dst_
        # P(s'|s,a) on each edge; a pair (s, a) never seen backs off to P(s'|s), as the
        # graph stage's smoothing does for the pairs it has rows for
        fwd = np.repeat(self.transition_[self.edge_src_, self.edge_dst_][:, None], na, axis=1)
        if len(fw) and len(keys):
            s, a = fw["state"].to_numpy(), fw["primitive"].to_numpy()
            q = s * ns + fw["next_state"].to_numpy()
            e = np.searchsorted(keys, q)
            ok = (e < len(keys)) & (keys[np.minimum(e, len(keys) - 1)] == q)
            seen = np.zeros((ns, na), dtype=bool)
            seen[s, a] = True
            fwd[seen[self.edge_src_]] = 0.0  # rows of seen pairs come from the table only
            fwd[e[ok], a[ok]] = fw["prob"].to_numpy()[ok]
        self.forward_ = fwd
        self.n_states_, self.n_primitives_ = ns, na
        self.eq4_weights_ = np.asarray(eq4_weights, dtype=np.float64)
        self._prepare()
        self._set_fallback(st)
        return self

    def _set_fallback(self, states: pl.DataFrame | None) -> None:
        """fallback_[s] = s unless s is trapped, else the nearest way out (module docstring)."""
        ns = self.n_states_
        self.fallback_ = np.arange(ns)
        g = self.transition_ > 0
        np.fill_diagonal(g, False)
        trapped, walk = self._trapped, self._walkable
        rows = np.flatnonzero(trapped)
        if walk.any():  # a way out: a successor in the walkable graph
            valid = np.broadcast_to(g[:, walk].any(axis=1), (len(rows), ns))
        else:           # best effort: a successor other than the trapped state
            valid = (g.sum(axis=1)[None, :] - g[:, rows].T) > 0
        valid = valid & (np.arange(ns)[None, :] != rows[:, None])
        pool = g[:, walk].any(axis=1) if walk.any() else g.any(axis=1)
        if not pool.any():
            return
        self.default_state_ = int(np.flatnonzero(pool)[np.argmax(self.visits_[pool])])
        if not len(rows):
            return
        # most visited valid state, refined to the nearest valid prototype where coordinates exist
        score = np.where(valid, -self.visits_[None, :], np.inf)
        pick = np.argmin(score, axis=1)
        x = self._coordinates(states)
        if x is not None:
            have = np.isfinite(x).all(axis=1)
            d = ((x[rows, None, :] - x[None, :, :]) ** 2).sum(-1)
            d = np.where(valid & have[None, :], d, np.inf)
            near = have[rows] & np.isfinite(d).any(axis=1)
            pick = np.where(near, np.argmin(d, axis=1), pick)
        ok = valid[np.arange(len(rows)), pick]
        self.fallback_[rows[ok]] = pick[ok]

    def _coordinates(self, states: pl.DataFrame | None) -> np.ndarray | None:
        """Standardised numeric columns of the state prototypes (NaN where a state has none)."""
        if states is None:
            return None
        cols = [c for c, t in states.schema.items()
                if c not in ("map", "state", "wins", "count") and t.is_numeric()]
        if not cols:
            return None
        x = np.full((self.n_states_, len(cols)), np.nan)
        x[states["state"].to_numpy()] = states.select(cols).to_numpy().astype(np.float64)
        scale = np.nanstd(x, axis=0)
        return x / np.where(scale > 0, scale, 1.0)

    # querying -------------------------------------------------------------------------
    def resolve(self, state: int) -> Choice:
        """The state to act from: ``state`` itself, or its fallback (flagged)."""
        if 0 <= state < self.n_states_:
            s = int(self.fallback_[state])
            return Choice(s, s != state)
        return Choice(int(getattr(self, "default_state_", 0)), True)

    def _pick(self, p: np.ndarray, rng: np.random.Generator | None) -> int:
        if self.selection == "map":
            return int(np.argmax(p))
        c = p.cumsum()
        return int(c.searchsorted((rng or self._rng).random() * c[-1], side="right"))

    def next_state_probs(self, state: int) -> tuple[np.ndarray, bool]:
        """P(s' | s) the bot draws its next state from, and whether a fallback was needed.

        The row of the resolved state without the bot's own state; after a
        fallback only walkable successors (module docstring). All zeros when the
        model knows no state to go to.
        """
        q = int(state)
        s, fb = self.resolve(q)
        row = self.transition_[s].copy()
        if 0 <= q < self.n_states_:
            row[q] = 0.0
        if fb and self._walkable.any():
            row[~self._walkable] = 0.0
        return row, fb

    def next_state(self, state: int, rng: np.random.Generator | None = None) -> Choice:
        """Next desired state from P(s' | s): MAP or roulette wheel."""
        row, fb = self.next_state_probs(state)
        if row.sum() <= 0:
            return Choice(self.resolve(int(state)).value, True)
        return Choice(min(self._pick(row, rng), self.n_states_ - 1), fb)

    def action_probs(self, state: int, next_state: int, prev_action: int | None = None,
                     ) -> tuple[np.ndarray, bool]:
        """Eq. 4 as a distribution over primitives, and whether a fallback was needed."""
        s, fb = self.resolve(int(state))
        key = s * self.n_states_ + int(next_state)
        e = int(self._keys.searchsorted(key))
        on_edge = e < len(self._keys) and self._keys[e] == key
        p = self._edge_term[e] if on_edge else self.given_state_[s]
        fb = fb or not on_edge
        if prev_action is not None:
            if 0 <= prev_action < self.n_primitives_:
                p = p * self._prev_term[int(prev_action)]
            else:
                fb = True
        total = p.sum()
        if total <= 0:
            p, fb = self.given_state_[s].copy(), True
            total = p.sum()
            if total <= 0:
                p, total = self.prior_.copy(), self.prior_.sum()
        if total <= 0:
            return np.full(self.n_primitives_, 1.0 / max(self.n_primitives_, 1)), True
        return p / total, fb

    def action(self, state: int, next_state: int, prev_action: int | None = None,
               rng: np.random.Generator | None = None) -> Choice:
        """The primitive to execute now (MAP or roulette, as ``selection``)."""
        p, fb = self.action_probs(state, next_state, prev_action)
        return Choice(min(self._pick(p, rng), self.n_primitives_ - 1), fb)

    def decide(self, state: int, prev_action: int | None = None,
               rng: np.random.Generator | None = None) -> Decision:
        """One bot tick: subgoal from P(s'|s), then the primitive by eq. 4."""
        s, fb0 = self.resolve(int(state))
        nxt, fb1 = self.next_state(state, rng)
        a, fb2 = self.action(s, nxt, prev_action, rng)
        return Decision(s, nxt, a, fb0 or fb1 or fb2)

    # persistence ----------------------------------------------------------------------
    ARRAYS = ("transition_", "given_state_", "given_prev_", "prior_", "edge_src_", "edge_dst_",
              "forward_", "fallback_", "eq4_weights_")

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {f"policy_{k.rstrip('_')}": getattr(self, k) for k in self.ARRAYS}

    def to_meta(self) -> dict:
        return {"selection": self.selection, "seed": self.seed,
                "default_state": int(getattr(self, "default_state_", 0))}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> BayesPolicy:
        self = cls(selection=meta["selection"], seed=meta["seed"])
        for k in cls.ARRAYS:
            setattr(self, k, np.asarray(arrays[f"policy_{k.rstrip('_')}"]))
        self.default_state_ = int(meta["default_state"])
        self.n_states_, self.n_primitives_ = self.given_state_.shape
        self._prepare()
        return self

    def _prepare(self) -> None:
        """Products of eq. 4 that do not depend on the query, computed once."""
        self._trapped, self._walkable = trapped_and_walkable(self.transition_)
        self._keys = self.edge_src_ * self.n_states_ + self.edge_dst_
        w = self.eq4_weights_
        # P(s'|s,a)^w1 P(a|s)^w2 and P(a|a_prev)^w3 / P(a)^w4 (the paper: all weights 1)
        self._edge_term = self.forward_ ** w[0] * self.given_state_[self.edge_src_] ** w[1]
        self._prev_term = np.divide(self.given_prev_ ** w[2], self.prior_[None, :] ** w[3],
                                    out=np.zeros_like(self.given_prev_), where=self.prior_ > 0)
