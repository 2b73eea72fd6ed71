"""ppm, bc and entropy_rate on planted moves whose answers follow by hand."""

from __future__ import annotations

import numpy as np
import polars as pl

from stages.evaluation import move_features as MF
from stages.evaluation import next_move as NM
from stages.evaluation import sequences as S
from stages.evaluation.tasks import Spot
from stages.learn.bc import ConditionalLogit

# a junction (0) entered from 5: left (1) leads to the health at 3, right (2) to the armor at 4
XYZ = np.array([[0, 0, 0], [-100, 100, 0], [100, 100, 0], [-100, 300, 0], [100, 300, 0], [0, -100, 0]],
               float)
EDGES = pl.DataFrame({"src": [5, 0, 0, 1, 2, 0, 1, 2, 3, 4], "dst": [0, 1, 2, 3, 4, 5, 0, 0, 1, 2],
                      "length": [100.0, 141.0, 141.0, 200.0, 200.0, 100.0, 141.0, 141.0, 200.0, 200.0]})
SPOTS = [Spot("Health", 3, (-100.0, 300.0, 0.0)), Spot("Jacket Armor", 4, (100.0, 300.0, 0.0))]
BASE = pl.DataFrame({"src": [0, 0], "dst": [1, 2], "base": [0.5, 0.5]})


def _planted(n: int, seed: int, demo: str = "d") -> tuple[pl.DataFrame, pl.DataFrame]:
    """Steps at the junction: a hurt player (health 20) goes left to the health 90% of the
    time, a healthy one without armor right to the armor 90%: H = H(0.9) = 0.469 bits a step,
    while the waypoints alone say 50/50 (1 bit)."""
    rng = np.random.default_rng(seed)
    hurt = rng.random(n) < 0.5
    left = np.where(hurt, rng.random(n) < 0.9, rng.random(n) < 0.1)
    frame = np.arange(n) * 20
    steps = pl.DataFrame({"unit": np.arange(n) // 10, "group": [f"{demo}{i % 4}" for i in range(n)],
                          "demo_id": demo, "client": np.zeros(n, np.int16), "segment": np.arange(n),
                          "frame": frame, "h1": 0, "h2": 5, "h3": None, "h4": None,
                          "dst": np.where(left, 1, 2)}).cast({"h3": pl.Int64, "h4": pl.Int64})
    states = pl.DataFrame({"demo_id": demo, "client": np.zeros(n, np.int16), "frame": frame,
                           "health": np.where(hurt, 20, 100), "armor": np.zeros(n),
                           "inventory": [["Blaster"]] * n})
    return steps, states


def _context(states: pl.DataFrame) -> MF.Context:
    pickups = pl.DataFrame(schema={"demo_id": pl.String, "client": pl.Int16, "frame": pl.Int64})
    return MF.context(SPOTS, EDGES, XYZ, states, pickups)


def _nll(probs: pl.DataFrame, steps: pl.DataFrame) -> float:
    obs = steps.with_row_index("row").select(pl.col("row").cast(pl.Int64), "dst")
    return float(-np.log2(obs.join(probs, on=["row", "dst"], how="left")["p"].to_numpy()).mean())


def test_bc_learns_a_planted_state_dependent_choice():
    train, st_train = _planted(2000, 0, "a")
    test, st_test = _planted(2000, 1, "b")
    ppm = NM.fit_ppm(train, BASE, 0)
    p_ppm = ppm.predict_proba(test)
    assert _nll(p_ppm, test) > 0.99  # the waypoints alone: 50/50
    bc, blind = NM.fit_bc(train, ppm, _context(st_train), 0)
    alone, none = NM.fit_bc(train, ppm, _context(st_train), 0, ablation=False)  # the model stage's
    assert none is None and np.array_equal(alone.coef_, bc.coef_)
    x, cand = MF.features(test, p_ppm, _context(st_test))
    p = cand.with_columns(p=pl.Series(bc.predict_proba(x, cand["row"].to_numpy())))
    h = -(0.9 * np.log2(0.9) + 0.1 * np.log2(0.1))
    assert abs(_nll(p, test) - h) < 0.05
    need = dict(zip(MF.FEATURES, bc.coef_))["to_health_need"]
    assert need > 0  # toward the health, the more the player needs it
    # the ablation: without the situation the logit is back at the waypoints' 50/50
    q = cand.with_columns(p=pl.Series(blind.predict_proba(NM.without_situation(x),
                                                          cand["row"].to_numpy())))
    assert _nll(q, test) > 0.99
    assert not np.any(blind.coef_[[MF.FEATURES.index(f) for f in NM.SITUATION]])


def test_conditional_logit_recovers_its_coefficient():
    rng = np.random.default_rng(3)
    n, k = 4000, 3
    x = rng.normal(size=(n * k, 1))
    u = (x[:, 0] * 1.5).reshape(n, k) + rng.gumbel(size=(n, k))
    chosen = (u == u.max(1, keepdims=True)).reshape(-1)
    choice = np.repeat(np.arange(n), k)
    m = ConditionalLogit(l2=1e-6).fit(x, choice, chosen)
    assert abs(m.coef_[0] - 1.5) < 0.15
    p = m.predict_proba(x, choice)
    assert np.allclose(np.bincount(choice, weights=p), 1.0)


def test_visits_count_earlier_entries_of_the_same_life():
    steps = pl.DataFrame({"segment": [7, 7, 7, 8], "frame": [1, 2, 3, 1], "h1": [0, 1, 0, 0]})
    row, cand = np.array([0, 2, 2, 3]), np.array([0, 0, 1, 0])
    # step 0: nothing before; step 2: waypoint 0 at frame 1, waypoint 1 at frame 2; step 3: a new life
    assert MF._visits(steps, steps, row, cand, 2).tolist() == [0, 1, 1, 0]
    # a sample of the steps still counts the entries of the whole life
    assert MF._visits(steps[[2]], steps, np.array([0, 0]), np.array([0, 1]), 2).tolist() == [1, 1]


def test_steps_carry_the_units_and_moves_of_test_moves():
    rows = pl.DataFrame({"demo_id": "d", "client": 0, "map": "m", "segment": [3] * 8,
                         "frame": np.arange(8) * 100, "alive": True,
                         "waypoint": [1, 1, 2, 3, 3, 4, 2, 1]})
    mine = NM.steps_of(rows)
    theirs = S.test_moves(rows, "waypoint")
    assert mine.select(pl.col("unit").alias("segment"), pl.col("h2").alias("prev"),
                       pl.col("h1").alias("src"), "dst").sort("segment", "src", "dst").equals(
        theirs.sort("segment", "src", "dst"))
    assert mine["h3"].to_list() == [None, None, 1, 2, 3]  # 1 2 3 4 2 1: two back from the current


def test_entropy_rate_rows_give_each_step_its_trajectorys_rate():
    rows = pl.DataFrame({"demo_id": "d", "client": 0, "map": "m", "segment": 1,
                         "frame": np.arange(601), "alive": True,
                         "waypoint": np.tile([1, 2, 3], 201)[:601]})
    sums = NM.entropy_sums(NM.steps_of(rows))
    rate = sums["bits"].sum() / sums["steps"].sum()
    assert sums["steps"].sum() == 600 and rate < 0.1  # a fixed cycle: nothing to learn
