"""``--format episodes``: the export as three plain tables, for polars, DuckDB or pandas.

``steps.parquet`` is written a data file's steps at a time (one row group each), so it
grows on disk, not in memory; ``episodes.parquet`` and ``tasks.parquet`` hold one row per
episode and per task.
"""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pyarrow.parquet as pq

from pipeline.schema import conform
from schemas.export import EPISODES, STEPS, TASKS

from .layout import FLAT_EPISODES, FLAT_STEPS, FLAT_TASKS
from .steps import flat

PARQUET = {"compression": "zstd"}


class FlatWriter:
    """Appends each file's steps to ``steps.parquet``; ``close`` writes the small tables."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self._steps = pq.ParquetWriter(out / FLAT_STEPS, STEPS, **PARQUET)

    def add(self, file_number: int, eps: pl.DataFrame, df: pl.DataFrame) -> None:
        self._steps.write_table(flat(df), row_group_size=max(1, df.height))

    def close(self, eps: pl.DataFrame, tasks: pl.DataFrame) -> None:
        self._steps.close()
        pq.write_table(conform(eps.select(EPISODES.names).to_arrow(), EPISODES, "export.episodes"),
                       self.out / FLAT_EPISODES, **PARQUET)
        pq.write_table(conform(tasks.to_arrow(), TASKS, "export.tasks"), self.out / FLAT_TASKS,
                       **PARQUET)

    def abort(self) -> None:
        self._steps.close()
