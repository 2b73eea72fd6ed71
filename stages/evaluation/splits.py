"""Train/test splits of clustered trajectories, per map, with no frame shared.

Two regimes, chosen per map:

* **demo folds** where a map has ``min_demos`` (default 2) or more demos of at
  least ``min_frames`` frames each: the map's demos are dealt, in a seeded
  order, into ``min(folds, demos)`` groups (group k-fold); each group in turn is
  the test set and every other demo of the map trains. Two demos make
  leave-one-demo-out; 800 demos make 5 folds, not 800 refits;
* **tail** otherwise: per demo (the ``folds`` largest), the last ``tail_frac``
  of each of its trajectories is the test set; its heads and the map's other
  demos train. The cut is a trajectory break: the frame pair that straddles it
  is in neither set, so no transition crosses it.

``min_frames`` (0 = count every demo) keeps a map whose only long demo sits
beside a few seconds of others from being judged by a model trained on those
seconds.

A split is returned as two disjoint frames (polars DataFrames) rather than
masks, so the training tables a model is fit on can only ever be built from
the ``train`` frame: the no-leak property is structural, and
:func:`assert_disjoint` checks it.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import polars as pl

#: Columns that identify one frame of one player (the leak test compares these).
FRAME_KEY = ("demo_id", "client", "frame")
#: Columns that identify one unbroken trajectory.
TRAJ_KEY = ("demo_id", "client", "segment")

FOLDS = "demo_folds"
TAIL = "tail"


@dataclass(frozen=True)
class Split:
    """One evaluation fold of one map.

    ``test_demos`` are the held-out demos (in tail mode: the demo whose tails
    are tested). ``test_demo`` names the fold in tables: the demo id when the
    fold holds one demo, else ``fold<k>``.
    """

    map: str
    fold: int
    test_demos: tuple[str, ...]
    kind: str
    train: pl.DataFrame
    test: pl.DataFrame

    @property
    def test_demo(self) -> str:
        return self.test_demos[0] if len(self.test_demos) == 1 else f"fold{self.fold}"

    @property
    def train_demos(self) -> list[str]:
        return sorted(self.train.get_column("demo_id").unique().to_list())


def _order(map_name: str, demos: list[str], seed: int) -> list[str]:
    """The map's demos in a seeded order that does not depend on other maps."""
    rng = np.random.default_rng([seed, zlib.crc32(map_name.encode())])
    return [demos[i] for i in rng.permutation(len(demos))]


def plan(assignments: pl.DataFrame, min_demos: int = 2, min_frames: int = 0,
         folds: int = 5, seed: int = 0) -> list[tuple[str, int, tuple[str, ...], str]]:
    """``(map, fold, test_demos, kind)`` for every fold, sorted for determinism."""
    demos = assignments.group_by("map", "demo_id").agg(pl.len().alias("n")).sort("map", "demo_id")
    out = []
    for (map_name,), grp in demos.group_by(["map"], maintain_order=True):
        ids = grp.get_column("demo_id").to_list()
        big = int((grp.get_column("n") >= min_frames).sum())
        if big >= min_demos and len(ids) >= 2:
            k = min(max(folds, 2), len(ids))
            order = _order(map_name, ids, seed)
            for f in range(k):
                out.append((map_name, f, tuple(sorted(order[f::k])), FOLDS))
        else:
            largest = grp.sort(["n", "demo_id"], descending=[True, False]).head(max(folds, 1))
            for f, d in enumerate(sorted(largest.get_column("demo_id").to_list())):
                out.append((map_name, f, (d,), TAIL))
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


def make_split(assignments: pl.DataFrame, map_name: str, fold: int, test_demos: tuple[str, ...],
               kind: str, tail_frac: float = 0.2) -> Split:
    """Cut one fold out of ``assignments`` (any columns; needs the key columns)."""
    m = assignments.filter(pl.col("map") == map_name)
    if kind == FOLDS:
        is_test = m.get_column("demo_id").is_in(list(test_demos))
        train, test = m.filter(~is_test), m.filter(is_test)
    elif kind == TAIL:
        d = m.filter(pl.col("demo_id").is_in(list(test_demos)))
        is_test = tail_mask(d, tail_frac)
        # other demos of the map (possible when min_demos > 2) train whole
        train = pl.concat([m.filter(~pl.col("demo_id").is_in(list(test_demos))), d.filter(~is_test)])
        test = d.filter(is_test)
    else:
        raise ValueError(f"unknown split kind {kind!r}")
    order = list(TRAJ_KEY) + ["frame"]
    return Split(map_name, fold, tuple(test_demos), kind, train.sort(order), test.sort(order))


def splits(assignments: pl.DataFrame, min_demos: int = 2, tail_frac: float = 0.2,
           min_frames: int = 0, folds: int = 5, seed: int = 0) -> Iterator[Split]:
    """Every fold of every map, in a fixed order."""
    for map_name, fold, demos, kind in plan(assignments, min_demos, min_frames, folds, seed):
        yield make_split(assignments, map_name, fold, demos, kind, tail_frac)


def assert_disjoint(split: Split) -> None:
    """Raise if any (demo, client, frame) is in both the train and test frames."""
    key = list(FRAME_KEY)
    both = split.train.select(key).join(split.test.select(key), on=key, how="inner")
    if both.height:
        raise AssertionError(f"{split.map}/{split.test_demo}: {both.height} frames leak")
