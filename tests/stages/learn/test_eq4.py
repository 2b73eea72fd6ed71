"""Eq. 4's fitted weights: inner folds that never score a frame their factors counted,
and groups that fall back from demos to segments to minutes when demos cannot split."""

from __future__ import annotations

import numpy as np
import polars as pl

from stages.learn import eq4
from stages.learn.graph_tables import build_tables, policy_from

K = 4


def frames(segments: dict[str, list[int]], seed: int = 0) -> pl.DataFrame:
    """Living frames of a random walk over 6 waypoints (state = waypoint // 2) whose
    primitive repeats the previous one with probability 0.9: P(a | a_prev) is the
    informative factor, P(a | s) is not."""
    rng = np.random.default_rng(seed)
    rows, seg = [], 0
    for demo, lengths in segments.items():
        for n in lengths:
            w, a = 0, 0
            for i in range(n):
                w = int(np.clip(w + rng.choice([-1, 1]), 0, 5))
                a = a if rng.random() < 0.9 else int(rng.integers(K))
                rows.append({"demo_id": demo, "client": 0, "frame": i, "map": "m", "segment": seg,
                             "alive": True, "waypoint": w, "situation": 0, "state": w // 2,
                             "primitive": a})
            seg += 1
    return pl.DataFrame(rows)


def protos(n, spacing, col):
    return pl.DataFrame({"map": ["m"] * n, col: list(range(n)), "x": [spacing * i for i in range(n)],
                         "y": [0.0] * n, "z": [0.0] * n})


WP = protos(6, 100.0, "waypoint")
ST = protos(3, 200.0, "state").with_columns(has_weapon=0.0, armor=0.0)
built: list[set] = []


def build(rows: pl.DataFrame):
    built.append(set(zip(rows["demo_id"], rows["frame"], rows["segment"])))
    t = {k: pl.from_arrow(v) for k, v in build_tables(rows, WP, ST, n_primitives=K,
                                                      policy_only=True).items()}
    return policy_from(t, ST, n_primitives=K)


def test_one_big_demo_beside_two_tiny_ones_falls_back_to_segment_folds():
    train = frames({"big": [800] * 5, "t1": [6], "t2": [6]})
    built.clear()
    w, info = eq4.fit_for_map(train, build, seed=0)
    assert info["fitted"] and info["groups"] == "segment"
    assert info["validation_steps"] >= eq4.MIN_FIT_STEPS
    assert w[2] > 1.0 > w[1]        # the temporal prior is what predicts here
    # no inner policy counted the whole training set (each left a group out)
    everything = set(zip(train["demo_id"], train["frame"], train["segment"]))
    assert built and all(b < everything for b in built)


def test_one_long_life_splits_into_minutes():
    w, info = eq4.fit_for_map(frames({"solo": [3000]}), build, seed=0)
    assert info["fitted"] and info["groups"] == "block" and info["inner_folds"] == 3


def test_too_little_data_keeps_the_papers_weights_and_says_why():
    w, info = eq4.fit_for_map(frames({"a": [40], "b": [40]}), build, seed=0)
    assert not info["fitted"] and list(w) == list(eq4.PAPER)
    assert "validation steps" in info["reason"]
