"""Train/test splits of clustered trajectories, per map, with no frame shared.

Two regimes, chosen per map:

* **leave one demo out** where a map has ``min_demos`` (default 2) or more
  demos of at least ``min_frames`` frames each: each demo in turn is the test
  set, every other demo of the map trains;
* **tail** otherwise: per demo, the last ``tail_frac`` of each of its
  trajectories is the test set; its heads and the map's other demos train.
  The cut is a trajectory break: the frame pair that straddles it is in
  neither set, so no transition crosses it.

``min_frames`` (0 = count every demo) keeps a map whose only long demo sits
beside a few seconds of others from being judged by a model trained on those
seconds: leave-one-out there would train the long demo's fold on a handful
of frames.

A split is returned as two disjoint frames (polars DataFrames) rather than
masks, so the training tables a model is fit on can only ever be built from
the ``train`` frame: the no-leak property is structural, and
:func:`assert_disjoint` checks it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import polars as pl

#: Columns that identify one frame of one player (the leak test compares these).
FRAME_KEY = ("demo_id", "client", "frame")
#: Columns that identify one unbroken trajectory.
TRAJ_KEY = ("demo_id", "client", "segment")

LOO = "leave_one_demo_out"
TAIL = "tail"


@dataclass(frozen=True)
class Split:
    """One evaluation fold of one map.

    ``test_demo`` is the held-out demo id; in tail mode it is the demo whose
    tails are tested (one split per demo of the map).
    """

    map: str
    test_demo: str
    kind: str
    train: pl.DataFrame
    test: pl.DataFrame

    @property
    def train_demos(self) -> list[str]:
        return sorted(self.train.get_column("demo_id").unique().to_list())


def plan(assignments: pl.DataFrame, min_demos: int = 2, min_frames: int = 0,
         max_folds: int = 0) -> list[tuple[str, str, str]]:
    """``(map, test_demo, kind)`` for every fold, sorted for determinism.

    ``max_folds`` (0 = no cap) bounds the folds per map for large corpora:
    only the ``max_folds`` demos with the most frames are held out (ties by
    id), each still tested against a model trained on all the others.
    """
    demos = assignments.group_by("map", "demo_id").agg(pl.len().alias("n")).sort("map", "demo_id")
    out = []
    for (map_name,), grp in demos.group_by(["map"], maintain_order=True):
        big = int((grp.get_column("n") >= min_frames).sum())
        kind = LOO if big >= min_demos else TAIL
        if max_folds and grp.height > max_folds:
            grp = grp.sort(["n", "demo_id"], descending=[True, False]).head(max_folds)
        ids = sorted(grp.get_column("demo_id").to_list())
        out.extend((map_name, d, kind) for d in ids)
    return out


def tail_mask(frames: pl.DataFrame, tail_frac: float) -> pl.Series:
    """True for frames in the last ``tail_frac`` of their trajectory (by frame).

    A trajectory of ``n`` frames contributes ``floor(n * tail_frac)`` test
    frames, so trajectories too short to cut stay whole in training.
    """
    rank = pl.col("frame").rank("ordinal").over(list(TRAJ_KEY))
    n = pl.len().over(list(TRAJ_KEY))
    n_test = (n.cast(pl.Float64) * tail_frac).floor()
    return frames.select((rank > (n - n_test)).alias("test")).get_column("test")


def make_split(assignments: pl.DataFrame, map_name: str, test_demo: str, kind: str,
               tail_frac: float = 0.2) -> Split:
    """Cut one fold out of ``assignments`` (any columns; needs the key columns)."""
    m = assignments.filter(pl.col("map") == map_name)
    if kind == LOO:
        is_test = m.get_column("demo_id") == test_demo
        train, test = m.filter(~is_test), m.filter(is_test)
    elif kind == TAIL:
        d = m.filter(pl.col("demo_id") == test_demo)
        is_test = tail_mask(d, tail_frac)
        # other demos of the map (possible when min_demos > 2) train whole
        train = pl.concat([m.filter(pl.col("demo_id") != test_demo), d.filter(~is_test)])
        test = d.filter(is_test)
    else:
        raise ValueError(f"unknown split kind {kind!r}")
    return Split(map_name, test_demo, kind, train.sort(list(TRAJ_KEY) + ["frame"]),
                 test.sort(list(TRAJ_KEY) + ["frame"]))


def splits(assignments: pl.DataFrame, min_demos: int = 2, tail_frac: float = 0.2,
           min_frames: int = 0, max_folds: int = 0) -> Iterator[Split]:
    """Every fold of every map, in a fixed order."""
    for map_name, demo, kind in plan(assignments, min_demos, min_frames, max_folds):
        yield make_split(assignments, map_name, demo, kind, tail_frac)


def assert_disjoint(split: Split) -> None:
    """Raise if any (demo, client, frame) is in both the train and test frames."""
    key = list(FRAME_KEY)
    both = split.train.select(key).join(split.test.select(key), on=key, how="inner")
    if both.height:
        raise AssertionError(f"{split.map}/{split.test_demo}: {both.height} frames leak")
