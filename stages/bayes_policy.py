"""The 2005 policy: Bayesian imitation over state prototypes and primitives.

Thurau, Paczian & Bauckhage 2005, sections 2.2-2.4:

* ``next_state(s)``: the next desired state (subgoal) from the transition graph
  P(s' | s) (eq. 2), by maximum a posteriori or roulette wheel (``selection``);
* ``action(s, s', a_prev)``: the primitive by eq. 4,
  P(a | s, s', a_prev) = P(s' | s, a) P(a | s) P(a | a_prev) / (P(a) C),
  C normalising over a. Without ``a_prev`` the temporal term is left out
  (eq. 1). A forward row never observed for (s, a) is uniform over the
  successors of s when the graph was smoothed (alpha > 0), else 0.
* ``decide(s, a_prev)`` does both, the call a bot makes each tick.

Never raises in a bot loop: a state id outside the model, or one with no
observed successor, is replaced by the nearest state prototype that has one
(coordinates of cluster ``states``, standardised; without them the most
visited such state) and the result carries ``fallback=True``; when eq. 4 gives
all zeros the primitive falls back to P(a | s), then P(a).

Entry points: ``BayesPolicy.from_tables(transitions, forward, action_given_state,
action_given_prev, action_prior, states=None, selection="map", seed=0)``
(tables of one map), ``to_arrays`` / ``from_arrays`` for the model artifact.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import polars as pl
import pyarrow as pa

SELECTIONS = ("map", "roulette")


class Choice(NamedTuple):
    value: int
    fallback: bool


class Decision(NamedTuple):
    state: int          # state actually used (after fallback)
    next_state: int
    primitive: int
    fallback: bool


def _frame(t: pa.Table | pl.DataFrame) -> pl.DataFrame:
    return t if isinstance(t, pl.DataFrame) else pl.from_arrow(t)


def _dense(t: pl.DataFrame, rows: str, cols: str, shape: tuple[int, int]) -> np.ndarray:
    out = np.zeros(shape)
    if len(t):
        out[t[rows].to_numpy(), t[cols].to_numpy()] = t["prob"].to_numpy()
    return out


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
                    smoothed: bool | None = None) -> BayesPolicy:
        """Build from one map's graph tables (Arrow or polars)."""
        tr, fw = _frame(transitions), _frame(forward)
        pas, pap, pa_ = _frame(action_given_state), _frame(action_given_prev), _frame(action_prior)
        st = _frame(states) if states is not None else None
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
        out_deg = np.bincount(self.edge_src_, minlength=ns)
        if smoothed is None:
            smoothed = bool(len(fw)) and bool((fw["count"] == 0).any())
        fwd = np.zeros((len(keys), na))
        seen = np.zeros((ns, na), dtype=bool)
        if len(fw):
            s, a = fw["state"].to_numpy(), fw["primitive"].to_numpy()
            seen[s, a] = True
            e = np.searchsorted(keys, s * ns + fw["next_state"].to_numpy())
            ok = (e < len(keys)) & (keys[np.minimum(e, len(keys) - 1)] == s * ns
                                    + fw["next_state"].to_numpy())
            fwd[e[ok], a[ok]] = fw["prob"].to_numpy()[ok]
        if smoothed and len(keys):
            unseen = ~seen[self.edge_src_]
            fwd[unseen] = np.repeat(1.0 / out_deg[self.edge_src_], na).reshape(-1, na)[unseen]
        self.forward_ = fwd
        self.n_states_, self.n_primitives_ = ns, na
        self._prepare()
        self._set_fallback(st, out_deg > 0)
        return self

    def _set_fallback(self, states: pl.DataFrame | None, known: np.ndarray) -> None:
        """fallback_[s] = s if s has successors, else the nearest state that has."""
        ns = self.n_states_
        ids = np.arange(ns)
        self.fallback_ = ids.copy()
        if not known.any():
            return
        visits = self.visits_
        default = int(np.flatnonzero(known)[np.argmax(visits[known])])
        self.default_state_ = default
        unknown = ~known
        self.fallback_[unknown] = default
        if states is None or not unknown.any():
            return
        cols = [c for c, t in states.schema.items()
                if c not in ("map", "state", "wins", "count") and t.is_numeric()]
        if not cols:
            return
        x = np.full((ns, len(cols)), np.nan)
        x[states["state"].to_numpy()] = states.select(cols).to_numpy().astype(np.float64)
        scale = np.nanstd(x, axis=0)
        x = x / np.where(scale > 0, scale, 1.0)
        cand = np.flatnonzero(known & np.isfinite(x).all(axis=1))
        rows = np.flatnonzero(unknown & np.isfinite(x).all(axis=1))
        if len(cand) and len(rows):
            d = ((x[rows, None, :] - x[None, cand, :]) ** 2).sum(-1)
            self.fallback_[rows] = cand[np.argmin(d, axis=1)]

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
        c = np.cumsum(p)
        return int(np.searchsorted(c, (rng or self._rng).random() * c[-1], side="right"))

    def next_state(self, state: int, rng: np.random.Generator | None = None) -> Choice:
        """Next desired state from P(s' | s): MAP or roulette wheel."""
        s, fb = self.resolve(int(state))
        row = self.transition_[s]
        if row.sum() <= 0:
            return Choice(s, True)
        return Choice(min(self._pick(row, rng), self.n_states_ - 1), fb)

    def action_probs(self, state: int, next_state: int, prev_action: int | None = None,
                     ) -> tuple[np.ndarray, bool]:
        """Eq. 4 as a distribution over primitives, and whether a fallback was needed."""
        s, fb = self.resolve(int(state))
        key = s * self.n_states_ + int(next_state)
        e = int(np.searchsorted(self._keys, key))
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
        nxt, fb1 = self.next_state(s, rng)
        a, fb2 = self.action(s, nxt, prev_action, rng)
        return Decision(s, nxt, a, fb0 or fb1 or fb2)

    # persistence ----------------------------------------------------------------------
    ARRAYS = ("transition_", "given_state_", "given_prev_", "prior_", "edge_src_", "edge_dst_",
              "forward_", "fallback_")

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
        self._keys = self.edge_src_ * self.n_states_ + self.edge_dst_
        self._edge_term = self.forward_ * self.given_state_[self.edge_src_]  # P(s'|s,a) P(a|s)
        self._prev_term = np.divide(self.given_prev_, self.prior_[None, :],  # P(a|a_prev) / P(a)
                                    out=np.zeros_like(self.given_prev_), where=self.prior_ > 0)
