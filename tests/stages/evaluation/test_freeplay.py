"""Goal-free walks and the distributions they are compared by, on planted walks."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from stages.evaluation.freeplay import Pickups, free_play, pairs, rows, starts
from stages.evaluation.rollouts import Clock
from stages.evaluation.tasks import Spot

XYZ = np.array([[100.0 * i, 0.0, 0.0] for i in range(5)])


class BackAndForth:
    """0 -> 4 -> 0 -> 4 ... along the corridor, one node a step."""

    def __init__(self) -> None:
        self.dir = 1

    def step(self, node, situation, goal, status):
        if not 0 <= node + self.dir <= 4:
            self.dir = -self.dir
        return node + self.dir


class Flat:
    def of(self, status):
        return 0


def test_a_spot_is_taken_on_entering_it_and_again_only_once_it_is_back():
    clock = Clock(XYZ, pl.DataFrame({"src": [], "dst": [], "speed": []}), 100.0)  # 1 s a move
    spots = {4: [Spot("Railgun", 4, (400.0, 0.0, 0.0))], 0: [Spot("Shells", 0, (0.0, 0.0, 0.0))]}
    fresh = {"health": 100, "armor": 0, "inventory": [], "has_weapon": False}
    got = free_play(BackAndForth(), 0, fresh, spots, Flat(), clock, 70.0)
    # Shells at 0 s (the start), the Railgun at 4 s; each comes back after 30 s, and the walk
    # passes each spot every 8 s: taken again at 32 s (Shells) and 36 s (Railgun), then 64 s, 68 s
    assert got.times == [0.0, 4.0, 32.0, 36.0, 64.0, 68.0]
    assert got.items == ["Shells", "Railgun"] * 3


def test_an_agent_that_takes_what_the_humans_take_scores_as_they_do():
    h = [Pickups(60.0, [5.0, 20.0, 50.0], ["Shells", "Railgun", "Body Armor"]),
         Pickups(60.0, [10.0, 30.0], ["Railgun", "Shells"])]
    same = {"human": h, **{a: h for a in ("potential_field", "bayes", "random_walk",
                                           "pheromone_only")}}
    out = {(r["metric"], r["model"]): r for r in rows("m", [same], 200, 0, "demo_folds")}
    for a in ("potential_field", "random_walk"):
        assert out[("pickup_rate_ratio", a)]["value"] == pytest.approx(1.0)
        assert out[("next_item_jsd", a)]["value"] == pytest.approx(0.0, abs=1e-9)
        assert out[("pickup_interval_ks", a)]["value"] == pytest.approx(0.0)
    assert pairs(h[0]) == [("", "Shells"), ("Shells", "Railgun"), ("Railgun", "Body Armor")]


def test_an_agent_that_takes_other_items_and_half_as_many_is_told_apart():
    h = [Pickups(60.0, [5.0, 20.0, 50.0, 55.0], ["Shells", "Railgun", "Shells", "Railgun"])]
    other = [Pickups(60.0, [40.0, 41.0], ["Cells", "Cells"])]
    walks = {"human": h, **{a: other for a in ("potential_field", "bayes", "random_walk",
                                               "pheromone_only")}}
    out = {(r["metric"], r["model"]): r for r in rows("m", [walks], 200, 0, "tail")}
    assert out[("pickup_rate_ratio", "bayes")]["value"] == pytest.approx(0.5)
    assert out[("next_item_jsd", "bayes")]["value"] == pytest.approx(1.0)  # disjoint: 1 bit
    assert out[("pickup_interval_ks", "bayes")]["value"] == pytest.approx(1.0)  # 1 s vs 5-30 s


def test_each_segment_starts_from_its_own_frame_and_status():
    # two segments of one player: a death between them resets health and inventory
    test = pl.DataFrame({"demo_id": "d", "client": 0, "frame": [0, 100, 200, 300],
                         "segment": [0, 0, 1, 1], "time_s": [0.0, 10.0, 20.0, 30.0],
                         "alive": True, "waypoint": [1, 2, 3, 4], "x": [0.0, 1, 2, 3],
                         "y": 0.0, "z": 0.0}).cast({"client": pl.Int16})
    states = test.select("demo_id", "client", "frame").with_columns(
        health=pl.Series([40, 40, 100, 100]), armor=pl.Series([50, 50, 0, 0]),
        inventory=pl.Series([["Railgun"]] * 2 + [[]] * 2), has_weapon=pl.Series([True] * 2 + [False] * 2))
    picks = pl.DataFrame({"demo_id": "d", "client": 0, "frame": [100, 300], "segment": [0, 1],
                          "time_s": [10.0, 30.0], "item": ["Shells", "Cells"]}).cast({"client": pl.Int16})
    got = {s.node: s for s in starts(test, picks, states)}
    assert got[1].status == {"health": 40, "armor": 50, "inventory": ["Railgun"], "has_weapon": True}
    assert got[3].status == {"health": 100, "armor": 0, "inventory": [], "has_weapon": False}
    assert got[1].human.items == ["Shells"] and got[3].human.times == [10.0]


def test_ks_is_scipys_statistic():
    """The replicates' KS equals scipy's two-sample statistic, ties and unequal sizes included."""
    from scipy.stats import ks_2samp

    from stages.evaluation.freeplay import _ks

    rng = np.random.default_rng(2)
    for n, m in ((5, 7), (40, 3), (300, 280)):
        a = np.round(rng.exponential(3.0, n), 1)  # rounded: many ties, as pickup gaps have
        b = np.round(rng.exponential(4.0, m), 1)
        assert _ks(a, b) == ks_2samp(a, b).statistic
    assert np.isnan(_ks(np.zeros(0), np.ones(3)))
