"""The 2005 Bayesian policy: eq. 2 subgoals and eq. 4 primitives against hand counts."""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stages import graph
from stages.bayes_policy import BayesPolicy


def seqs(parts):
    """Assignments from (states, primitives, repeat) triples, one segment per repeat."""
    rows, seg = [], 0
    for states, prims, rep in parts:
        for _ in range(rep):
            for i, (s, a) in enumerate(zip(states, prims)):
                rows.append({"demo_id": "d", "client": 0, "frame": 100 * seg + i, "map": "m",
                             "segment": seg, "waypoint": s, "situation": 0, "state": s,
                             "primitive": a})
            seg += 1
    return pa.Table.from_pylist(rows)


WAYPOINTS = pa.table({"map": ["m"] * 4, "waypoint": [0, 1, 2, 3], "x": [0.0, 1, 2, 3],
                      "y": [0.0] * 4, "z": [0.0] * 4, "wins": [1] * 4})
STATES = pl.DataFrame({"map": ["m"] * 4, "state": [0, 1, 2, 3], "x": [0.0, 500, 1000, 1010],
                       "y": [0.0] * 4, "z": [0.0] * 4, "has_weapon": [0.0] * 4,
                       "armor": [0.0] * 4, "wins": [1] * 4})
# from 0: three times to 1 with primitive 0, once to 2 with primitive 1; 3 is never left;
# 1 is the most visited state (20 frames)
PARTS = [([0, 0, 0, 1], [0, 0, 0, 2], 3), ([0, 0, 2], [1, 1, 2], 1), ([1, 1, 0], [2, 2, 0], 1),
         ([2, 2, 0], [2, 2, 0], 1), ([2, 3], [2, 2], 1), ([1] * 15 + [0], [2] * 16, 1)]


def policy(alpha=0.0, selection="map", parts=PARTS, states=STATES, n_primitives=None):
    t = graph.build_tables(seqs(parts), WAYPOINTS, graph.Params(alpha=alpha),
                           n_primitives=n_primitives)
    return BayesPolicy.from_tables(t["transitions"], t["forward"], t["action_given_state"],
                                   t["action_given_prev"], t["action_prior"], states,
                                   selection=selection, seed=1), t


def test_map_subgoal_and_primitive():
    p, _ = policy()
    assert p.next_state(0) == (1, False)
    assert p.action(0, 1) == (0, False)   # only primitive 0 was seen leading 0 -> 1
    assert p.action(0, 2) == (1, False)   # only primitive 1 was seen leading 0 -> 2
    d = p.decide(0, prev_action=0)
    assert (d.state, d.next_state, d.primitive, d.fallback) == (0, 1, 0, False)


def test_roulette_follows_the_transition_frequencies():
    p, _ = policy(selection="roulette")
    rng = np.random.default_rng(7)
    draws = np.array([p.next_state(0, rng).value for _ in range(4000)])
    # P(1 | 0) = 3/4, P(2 | 0) = 1/4; 4000 draws give a standard error of 0.007
    assert set(np.unique(draws)) == {1, 2}
    assert abs((draws == 1).mean() - 0.75) < 0.03


def _gold_eq4(t, s, s_next, prev):
    """Eq. 4 by dictionary lookups in the graph tables, normalised over primitives."""
    fw = {(r["state"], r["primitive"], r["next_state"]): r["prob"] for r in t["forward"].to_pylist()}
    pas = {(r["state"], r["primitive"]): r["prob"] for r in t["action_given_state"].to_pylist()}
    pap = {(r["prev_primitive"], r["primitive"]): r["prob"]
           for r in t["action_given_prev"].to_pylist()}
    pa_ = {r["primitive"]: r["prob"] for r in t["action_prior"].to_pylist()}
    succ = [r["next_state"] for r in t["transitions"].to_pylist() if r["state"] == s]
    seen = {a for (ss, a, _n) in fw if ss == s}
    out = []
    for a in range(len(pa_)):
        f = fw.get((s, a, s_next), 0.0) if a in seen else 1.0 / len(succ)
        out.append(f * pas.get((s, a), 0.0) * pap.get((prev, a), 0.0) / pa_[a])
    out = np.array(out)
    return out / out.sum()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_eq4_matches_a_direct_computation_from_the_tables(seed):
    rng = np.random.default_rng(seed)
    parts = [(list(np.clip(np.cumsum(rng.integers(-1, 2, 60)) + 4, 0, 3)),
              list(rng.integers(0, 5, 60)), 1) for _ in range(6)]
    p, t = policy(alpha=0.3, parts=parts, n_primitives=5)
    tr = t["transitions"].to_pylist()
    for r in tr:
        for prev in range(5):
            got, fb = p.action_probs(r["state"], r["next_state"], prev)
            assert not fb
            assert got == pytest.approx(_gold_eq4(t, r["state"], r["next_state"], prev))


def test_state_without_successor_falls_back_to_the_nearest_prototype():
    p, _ = policy()
    assert p.resolve(3) == (2, True)       # state 3 is 10 qu from state 2, never left
    d = p.decide(3)
    assert d.state == 2 and d.fallback and d.next_state == 0
    p_nocoords, _ = policy(states=None)
    assert p_nocoords.resolve(3) == (1, True)  # most visited state with successors


_SMOOTHED = policy(alpha=0.1)[0]


@settings(max_examples=60, deadline=None)
@given(st.integers(-10, 10), st.one_of(st.none(), st.integers(-5, 10)), st.integers(-3, 8))
def test_garbage_queries_never_raise(state, prev, nxt):
    p = _SMOOTHED
    d = p.decide(state, prev)
    assert 0 <= d.state < p.n_states_ and 0 <= d.primitive < p.n_primitives_
    probs, _ = p.action_probs(state, nxt, prev)
    assert probs.sum() == pytest.approx(1.0)
    if not 0 <= state < 4 or state == 3:
        assert d.fallback


def test_arrays_round_trip():
    p, _ = policy(alpha=0.2)
    back = BayesPolicy.from_arrays(p.to_arrays(), p.to_meta())
    for s in range(4):
        for prev in (None, 0, 1, 2):
            assert back.decide(s, prev) == p.decide(s, prev)
