"""The warehouse-backed ``Context`` a stage's ``run`` and ``log`` receive."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import polars as pl
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from .executor import ExecutorSpec, open_executor
from .layout import PART_FILE, TABLE_FILE
from .stage import Stage


def table_path(folder: Path, table: str) -> Path:
    """``<table>.parquet`` or, for item stages, the ``<table>/`` folder of parts."""
    single = folder / TABLE_FILE.format(table=table)
    return single if single.exists() else folder / table


def read_table(folder: Path, table: str, schema: pa.Schema | None = None,
               columns: list[str] | None = None) -> pa.Table:
    path = table_path(folder, table)
    if path.is_dir():
        return ds.dataset(path, format="parquet", schema=schema).to_table(columns=columns)
    if not path.exists():
        raise FileNotFoundError(path)
    return pq.read_table(path, columns=columns)


def scan_table(folder: Path, table: str) -> pl.LazyFrame:
    path = table_path(folder, table)
    if path.is_dir():
        return pl.scan_parquet(str(path / PART_FILE.format(part="*")))
    return pl.scan_parquet(str(path))


class WarehouseContext:
    """Reads upstream versions (and, in ``log``, the stage's own folder)."""

    def __init__(self, stages: Mapping[str, Stage], folders: Mapping[str, Path], own: str,
                 own_dir: Path, executor: ExecutorSpec) -> None:
        self._stages = stages
        self._folders = dict(folders)
        self._own = own
        self._own_dir = own_dir
        self._executor = executor
        self.warnings: list[str] = []

    def _folder(self, stage: str) -> Path:
        if stage == self._own:
            return self._own_dir
        try:
            return self._folders[stage]
        except KeyError:
            raise KeyError(f"stage {self._own} reads {stage!r}, which is not upstream of it") from None

    def _schema(self, stage: str, name: str) -> pa.Schema:
        try:
            return self._stages[stage].outputs[name]
        except KeyError:
            raise KeyError(f"stage {stage!r} declares no table {name!r}") from None

    def table(self, stage: str, name: str, columns: list[str] | None = None) -> pa.Table:
        return read_table(self._folder(stage), name, self._schema(stage, name), columns)

    def scan(self, stage: str, name: str) -> pl.LazyFrame:
        self._schema(stage, name)
        return scan_table(self._folder(stage), name)

    def files(self, stage: str) -> Path:
        return self._folder(stage)

    def write_file(self, relpath: str, data: bytes | str) -> None:
        target = (self._own_dir / relpath).resolve()
        if not target.is_relative_to(self._own_dir.resolve()):
            raise ValueError(f"write_file: {relpath!r} leaves the stage folder")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data.encode() if isinstance(data, str) else bytes(data))

    def warn(self, message: str) -> None:
        self.warnings.append(message)

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        items = list(items)
        with open_executor(self._executor, len(items)) as ex:
            futures = [ex.submit(fn, it) for it in items]
            for fut in futures:
                yield fut.result()
