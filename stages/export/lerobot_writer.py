"""Writes a LeRobot v3.0 dataset a data file at a time, with the moments of every feature.

Each data file's episodes get their ``meta/episodes`` file of the same number, so
nothing grows with the export in memory but the moments (a few numbers per component).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import polars as pl

from . import lerobot, steps
from .stats import Stats

INDEX_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")


class LeRobotWriter:
    def __init__(self, out: Path, items: Sequence[str]) -> None:
        self.out, self.items = out, tuple(items)
        self.stats = Stats()

    def add(self, file_number: int, eps: pl.DataFrame, df: pl.DataFrame) -> None:
        vecs = steps.vectors(df, self.items)
        lerobot.write_data(self.out, file_number, steps.lerobot(df, vecs))
        lerobot.write_episodes(self.out, file_number, lerobot.episode_rows(eps, file_number))
        self.stats.add({**vecs, **{k: df[k].to_numpy() for k in INDEX_FEATURES}})

    def close(self, eps: pl.DataFrame, tasks: pl.DataFrame) -> None:
        lerobot.write_tasks(self.out, tasks)
        feats = lerobot.features(steps.state_names(self.items))
        info = lerobot.info(feats, eps.height, int(eps["length"].sum()), tasks.height)
        lerobot.write_meta(self.out, info, self.stats.to_dict())

    def abort(self) -> None:
        pass
