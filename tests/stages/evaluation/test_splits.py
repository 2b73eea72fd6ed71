"""Splits: demo folds (group k-fold) or trajectory tails, never a shared frame."""

from __future__ import annotations

import polars as pl
import pytest

from stages.evaluation import splits
from tests.helpers.planted import corridor, walk


def test_one_fold_per_demo_when_there_are_few_demos():
    a = corridor(n_demos=3)
    folds = list(splits.splits(a))
    assert sorted(s.test_demo for s in folds) == ["d0", "d1", "d2"]
    assert {s.kind for s in folds} == {splits.FOLDS}
    for s in folds:
        splits.assert_disjoint(s)
        assert s.test.get_column("demo_id").unique().to_list() == [s.test_demo]
        assert s.test_demo not in s.train_demos
        assert s.train.height + s.test.height == a.height


def test_many_demos_are_dealt_into_at_most_k_folds():
    a = pl.concat([walk(f"d{i:02d}", list(range(4))) for i in range(12)])
    plan = splits.plan(a, folds=5, seed=0)
    assert len(plan) == 5
    held = [d for _, _, demos, _ in plan for d in demos]
    assert sorted(held) == sorted(f"d{i:02d}" for i in range(12))     # every demo once
    assert sorted(len(demos) for _, _, demos, _ in plan) == [2, 2, 2, 3, 3]
    assert splits.plan(a, folds=5, seed=0) == plan                     # seeded
    assert splits.plan(a, folds=5, seed=1) != plan
    s = next(splits.splits(a, folds=5))
    assert s.test_demo == f"fold{s.fold}" and len(s.train_demos) == 12 - len(s.test_demos)


def test_tail_mode_for_a_single_demo_cuts_each_trajectory():
    a = pl.concat([walk("only", list(range(10)), segment=0),        # 30 frames -> 6 test
                   walk("only", list(range(5)), segment=1, start_frame=500)])  # 15 -> 3
    (s,) = list(splits.splits(a, tail_frac=0.2))
    assert s.kind == splits.TAIL
    splits.assert_disjoint(s)
    per_seg = s.test.group_by("segment").agg(pl.col("frame").min(), pl.len()).sort("segment")
    assert per_seg.get_column("len").to_list() == [6, 3]
    # the test part is the *last* frames of each trajectory
    assert per_seg.get_column("frame").to_list() == [24, 512]
    last_train = s.train.group_by("segment").agg(pl.col("frame").max()).sort("segment")
    assert last_train.get_column("frame").to_list() == [23, 511]


def test_assert_disjoint_catches_a_leak():
    a = corridor(n_demos=2)
    s = splits.make_split(a, "corridor", 0, ("d0",), splits.FOLDS)
    leaky = splits.Split(s.map, s.fold, s.test_demos, s.kind, pl.concat([s.train, s.test.head(1)]),
                         s.test)
    with pytest.raises(AssertionError, match="1 frames leak"):
        splits.assert_disjoint(leaky)


def test_maps_are_split_independently():
    a = pl.concat([corridor(n_demos=2), walk("solo", [0, 1, 2], map_name="other")])
    kinds = {(m, demos): k for m, _, demos, k in splits.plan(a)}
    assert kinds == {("corridor", ("d0",)): splits.FOLDS, ("corridor", ("d1",)): splits.FOLDS,
                     ("other", ("solo",)): splits.TAIL}


def test_short_demos_do_not_make_a_map_leave_one_out():
    long = walk("long", list(range(10)), dwell=30)          # 300 frames
    short = walk("short", [0, 1], dwell=3)                  # 6 frames
    a = pl.concat([long, short])
    assert {k for _, _, _, k in splits.plan(a, min_frames=0)} == {splits.FOLDS}
    folds = list(splits.splits(a, min_frames=100))
    assert [(s.test_demo, s.kind) for s in folds] == [("long", splits.TAIL), ("short", splits.TAIL)]
    lf = folds[0]
    splits.assert_disjoint(lf)
    # the long demo's tail is tested; its head and the whole short demo train
    assert set(lf.train["demo_id"]) == {"long", "short"} and lf.test.height == 60
