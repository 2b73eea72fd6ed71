"""One KS/W1 for the evaluate stage's paths and the arena's bots, one missing-value convention:
a side without values gives NaN distances and a NaN median (never null, never a guess)."""

from __future__ import annotations

import math

import numpy as np
import polars as pl

from schemas import arena, evaluate
from stages.evaluation import humanness
from stages.evaluation.metrics import humanness_rows
from stages.learn.frames import table


def test_an_empty_side_is_nan_and_the_other_side_keeps_its_median():
    d = humanness.distances([1.0, 2.0, 7.0], [])
    assert d["n_model"] == 3 and d["n_human"] == 0 and d["model_median"] == 2.0
    assert all(math.isnan(d[k]) for k in ("ks", "w1", "human_median"))
    both = humanness.distances([0.0, 1.0], [10.0, 11.0])
    assert both["ks"] == 1.0 and both["w1"] == 10.0  # disjoint; every unit of mass moves 10


def test_the_evaluate_and_arena_tables_store_nan_not_null():
    ev = table(humanness_rows({"m": {k: [1.0, 2.0] for k in humanness.METRICS}},
                              {"m": {"bayes": {"path_length": [], "revisit_rate": [0.5],
                                               "turn_angle": [90.0]}}}), evaluate.HUMANNESS)
    ev = pl.from_arrow(ev).filter(pl.col("metric") == "path_length")
    assert ev["ks"].is_nan().all() and ev["ks"].null_count() == 0 and ev["n_model"].item() == 0
    bot = {"speed": np.array([300.0, 310.0]), "pickup_interval": np.zeros(0)}
    human = {m: np.array([1.0, 2.0, 3.0]) for m in arena.HUMANNESS_METRICS}
    ar = pl.from_arrow(table(humanness.arena_rows("m", bot, human), arena.HUMANNESS))
    empty = ar.filter(pl.col("n_bot") == 0)
    assert sorted(empty["metric"]) == ["jump_rate", "pickup_interval", "pitch", "yaw_rate"]
    for c in ("ks", "w1", "bot_median"):
        assert empty[c].is_nan().all() and ar[c].null_count() == 0
    assert empty["human_median"].to_list() == [2.0] * 4
    speed = ar.filter(pl.col("metric") == "speed")
    assert speed["ks"].item() == 1.0 and speed["bot_median"].item() == 305.0
