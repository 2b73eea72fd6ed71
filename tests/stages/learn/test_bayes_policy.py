"""The 2005 Bayesian policy: eq. 2 subgoals and eq. 4 primitives against hand counts."""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from collections import Counter

from stages.learn.bayes_policy import BayesPolicy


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


def ml_tables(a: pa.Table, n_primitives: int | None = None) -> dict[str, pl.DataFrame]:
    """Maximum-likelihood tables by plain counting (a gold reference, no smoothing):
    P(s'|s) over state changes, P(s'|s,a) with s' the next different state, P(a|s),
    P(a|a_prev), P(a), in the graph stage's long layout."""
    rows = sorted(a.to_pylist(), key=lambda r: (r["segment"], r["frame"]))
    segs: dict[int, list[dict]] = {}
    for r in rows:
        segs.setdefault(r["segment"], []).append(r)
    tr, fw, gs, gp, pr = Counter(), Counter(), Counter(), Counter(), Counter()
    for seg in segs.values():
        states = [r["state"] for r in seg]
        for i, r in enumerate(seg):
            gs[(r["state"], r["primitive"])] += 1
            pr[r["primitive"]] += 1
            if i:
                gp[(seg[i - 1]["primitive"], r["primitive"])] += 1
                if states[i] != states[i - 1]:
                    tr[(states[i - 1], states[i])] += 1
            nxt = next((s for s in states[i + 1:] if s != states[i]), None)
            if nxt is not None:
                fw[(r["state"], r["primitive"], nxt)] += 1

    def table(counts, cols, given):
        df = pl.DataFrame([(*k, c) for k, c in counts.items()], schema=[*cols, "count"], orient="row")
        total = pl.col("count").sum().over(given) if given else pl.col("count").sum()
        return df.with_columns(prob=pl.col("count") / total)

    return {"transitions": table(tr, ["state", "next_state"], ["state"]),
            "forward": table(fw, ["state", "primitive", "next_state"], ["state", "primitive"]),
            "action_given_state": table(gs, ["state", "primitive"], ["state"]),
            "action_given_prev": table(gp, ["prev_primitive", "primitive"], ["prev_primitive"]),
            "action_prior": table({(k,): v for k, v in pr.items()}, ["primitive"], [])}


def policy(selection="map", parts=PARTS, states=STATES, n_primitives=None):
    t = ml_tables(seqs(parts), n_primitives)
    return BayesPolicy.from_tables(t["transitions"], t["forward"], t["action_given_state"],
                                   t["action_given_prev"], t["action_prior"], states,
                                   selection=selection, seed=1, n_primitives=n_primitives), t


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


def _gold_eq4(t, s, s_next, prev, k):
    """Eq. 4 by dictionary lookups in the tables, normalised over primitives; a pair
    (s, a) never seen backs off to P(s' | s), as the policy documents."""
    fw = {(r["state"], r["primitive"], r["next_state"]): r["prob"] for r in t["forward"].to_dicts()}
    pas = {(r["state"], r["primitive"]): r["prob"] for r in t["action_given_state"].to_dicts()}
    pap = {(r["prev_primitive"], r["primitive"]): r["prob"]
           for r in t["action_given_prev"].to_dicts()}
    pa_ = {r["primitive"]: r["prob"] for r in t["action_prior"].to_dicts()}
    trans = {(r["state"], r["next_state"]): r["prob"] for r in t["transitions"].to_dicts()}
    seen = {a for (ss, a, _n) in fw if ss == s}
    out = []
    for a in range(k):
        f = fw.get((s, a, s_next), 0.0) if a in seen else trans.get((s, s_next), 0.0)
        prior = pa_.get(a, 0.0)
        out.append(f * pas.get((s, a), 0.0) * pap.get((prev, a), 0.0) / prior if prior else 0.0)
    out = np.array(out)
    return out / out.sum() if out.sum() > 0 else out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_eq4_matches_a_direct_computation_from_the_tables(seed):
    rng = np.random.default_rng(seed)
    parts = [(list(np.clip(np.cumsum(rng.integers(-1, 2, 60)) + 4, 0, 3)),
              list(rng.integers(0, 5, 60)), 1) for _ in range(6)]
    p, t = policy(parts=parts, n_primitives=5)
    checked = 0
    for r in t["transitions"].to_dicts():
        for prev in range(5):
            gold = _gold_eq4(t, r["state"], r["next_state"], prev, 5)
            if gold.sum() == 0:
                continue
            got, fb = p.action_probs(r["state"], r["next_state"], prev)
            assert not fb
            assert got == pytest.approx(gold)
            checked += 1
    assert checked > 10


def test_state_without_successor_falls_back_to_the_nearest_prototype():
    p, _ = policy()
    assert p.resolve(3) == (2, True)       # state 3 is 10 qu from state 2, never left
    d = p.decide(3)
    assert d.state == 2 and d.fallback and d.next_state == 0
    p_nocoords, _ = policy(states=None)
    assert p_nocoords.resolve(3) == (1, True)  # most visited state with successors


_SMOOTHED = policy()[0]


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
    p, _ = policy()
    back = BayesPolicy.from_arrays(p.to_arrays(), p.to_meta())
    for s in range(4):
        for prev in (None, 0, 1, 2):
            assert back.decide(s, prev) == p.decide(s, prev)


# fallback loops -----------------------------------------------------------------------
# A triangle 0 -> 1 -> 2 -> 0 (the part of the graph a bot can walk forever) at x = 0..200,
# and a spur far from it at x = 600..: the dead end (no observed successor) lies next to a
# state whose only successor is the dead end itself (or itself, or another dead end), so
# "nearest state with a successor" sends the bot straight back into the trap.
TRIANGLE = [(0, 1), (1, 2), (2, 0)]


def hand_policy(edges, x, selection="map", n_states=None):
    """A policy from hand-made edge lists, one primitive, all rows normalised."""
    tr = pl.DataFrame(edges, schema={"state": pl.Int64, "next_state": pl.Int64}, orient="row")
    tr = tr.with_columns(count=pl.lit(1), prob=1.0 / pl.len().over("state"))
    fw = tr.select("state", pl.lit(0).alias("primitive"), "next_state", "count", "prob")
    ns = n_states or len(x)
    pas = pl.DataFrame({"state": range(ns), "primitive": [0] * ns, "count": [1] * ns,
                        "prob": [1.0] * ns})
    pap = pl.DataFrame({"prev_primitive": [0], "primitive": [0], "prob": [1.0]})
    pa_ = pl.DataFrame({"primitive": [0], "prob": [1.0]})
    states = pl.DataFrame({"map": ["m"] * len(x), "state": range(len(x)), "x": x,
                           "y": [0.0] * len(x), "z": [0.0] * len(x)})
    return BayesPolicy.from_tables(tr, fw, pas, pap, pa_, states, selection=selection, seed=3,
                                   n_states=ns)


class _Walker:
    """The policy's next desired state as an agent walking its own state graph."""

    def __init__(self, p, rng) -> None:
        self.p, self.rng, self.flagged = p, rng, 0

    def step(self, node, situation, goal, status):
        choice = self.p.next_state(node, self.rng)
        self.flagged += bool(choice.fallback)
        return choice.value


class _NoSituation:
    def of(self, status) -> int:
        return 0


def rollout(p, x, start, goal, seed=0):
    """A Table-1 run of the policy on its state graph at 100 qu/s, 120 s at most."""
    from stages.evaluation import rollouts as R

    pos = np.c_[np.asarray(x, float), np.zeros((len(x), 2))]
    clock = R.Clock(pos, pl.DataFrame(schema={"s": pl.Int64, "d": pl.Int64, "v": pl.Float64}),
                    overall=100.0)
    agent = _Walker(p, np.random.default_rng(seed))
    status = {"health": 100, "armor": 0, "inventory": []}
    return R.run_task(agent, start, (goal,), status, {}, _NoSituation(), clock), agent.flagged


SPURS = {  # edges, x of each state, the trapped states (dead ends and closed loops)
    # dead end 4 (x = 610); its nearest state 3 (x = 600) only leads to 4
    "only successor is the dead end": (TRIANGLE + [(2, 3), (3, 4)], [0.0, 100, 200, 600, 610],
                                       {4}),
    # 3 only ever led to itself (B -> B), 4 a dead end next to it
    "only successor is itself": (TRIANGLE + [(2, 3), (3, 3)], [0.0, 100, 200, 600, 610],
                                 {3, 4}),
    # 3 leads to two dead ends 4 and 5 only: a 2-cycle 4 <-> 5 through the fallback
    "two dead ends": (TRIANGLE + [(2, 3), (3, 4), (3, 5)], [0.0, 100, 200, 600, 610, 620],
                      {4, 5}),
}


@pytest.mark.parametrize("selection", ["map", "roulette"])
@pytest.mark.parametrize("case", sorted(SPURS))
def test_a_bot_in_a_dead_end_gets_back_to_the_graph(case, selection):
    edges, x, trapped = SPURS[case]
    p = hand_policy(edges, x, selection)
    for start in sorted(trapped):
        # the way out is the triangle corner nearest the spur (2, at x = 200), whose
        # successor in the triangle is 0; never the trap itself or 3 next to it
        assert p.resolve(start) == (2, True)
        assert p.next_state(start) == (0, True)
    for start in range(3, len(x)):
        # the old rule kept every one of these runs in the spur for the full 120 s
        run, flagged = rollout(p, x, start, goal=1)
        assert run.solved and run.path[-2:] == [0, 1] and len(run.path) <= 4
        # at most 0.2 s in the spur (3 -> 5), 6.2 s from x = 620 back to 0 at 100 qu/s,
        # 1 s on to 1
        assert run.time_s <= 7.4 + 1e-9
        assert flagged == 1


def test_a_known_state_is_left_alone():
    p = hand_policy(*SPURS["only successor is the dead end"][:2])
    for s, nxt in [(0, 1), (1, 2), (2, 0), (3, 4)]:   # 2 -> 0 and 2 -> 3 tie; argmax takes 0
        assert p.next_state(s) == (nxt, False)
        assert p.resolve(s) == (s, False)


def _strong_sets(g: np.ndarray) -> tuple[list[set[int]], list[set[int]], np.ndarray]:
    """Strongly connected sets of the graph ``g``, the closed ones, and reachability
    (Warshall, no scipy)."""
    n = len(g)
    reach = g | np.eye(n, dtype=bool)
    for k in range(n):
        reach |= reach[:, [k]] & reach[[k], :]
    sets = [set(c) for c in {frozenset(np.flatnonzero(reach[i] & reach[:, i])) for i in range(n)}]
    closed = [c for c in sets if not reach[sorted(c)][:, [j for j in range(n) if j not in c]].any()]
    return sets, closed, reach


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 7), st.integers(0, 7)), min_size=1, max_size=20),
       st.lists(st.floats(0, 1000), min_size=8, max_size=8))
def test_no_roulette_walk_stays_in_a_dead_end_or_2_cycle_forever(edges, x):
    """Where the graph has a 3-cycle, every closed set the policy moves on has >= 3 states."""
    edges = set(edges)
    p = hand_policy(sorted(edges), x, "roulette", n_states=8)
    support = np.zeros((8, 8), dtype=bool)
    for s in range(8):
        row, fb = p.next_state_probs(s)
        support[s] = row > 0
        assert not support[s, s]                     # never told to stay where it is
        assert fb == (p.resolve(s).value != s)
    observed = np.array([[(a, b) in edges and a != b for b in range(8)] for a in range(8)])
    sets, closed, reach = _strong_sets(observed)
    big = sorted(set().union(*[c for c in sets if len(c) >= 3]))
    if big:
        assert all(len(c) >= 3 for c in _strong_sets(support)[1])
        # and a fallback move lands where the walk can go on: a state reaching a 3+ set
        for s in range(8):
            if p.resolve(s).fallback:
                assert reach[np.flatnonzero(support[s])][:, big].any(axis=1).all()
    # a state the observed graph does not trap is never replaced
    trapped = set().union(*[c for c in closed if len(c) <= 2])
    assert all(p.resolve(s) == (s, False) for s in range(8) if s not in trapped)
