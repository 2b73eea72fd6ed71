"""The warehouse-backed ``Context`` a stage's ``run`` and ``log`` receive."""

from __future__ import annotations

import bisect
import json
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import polars as pl
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from .executor import ExecutorSpec, open_executor
from .layout import PART_FILE, TABLE_FILE
from .manifest import Manifest, item_order, read_manifest
from .refs import TableRef
from .stage import Item, Stage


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


def item_parts(folder: Path, table: str, items: Iterable[str],
               m: Manifest | None = None) -> list[Path] | None:
    """The parts of an item stage's ``table`` that hold rows of the corpus files
    ``items`` (sha256), in order; None when the version does not say (a table stage,
    or a version written before parts had ``spans``). ``m``: the folder's manifest, if
    already read."""
    m = m if m is not None else read_manifest(folder)
    prefix = f"{table}/"
    spans = {rel: span for rel, span in (m.spans if m is not None else {}).items()
             if rel.startswith(prefix)}
    if not spans:
        return None
    order = item_order(m)
    wanted = sorted(order[sha] for sha in set(items) if sha in order)

    def holds(first: int, last: int) -> bool:  # a wanted position within first..last
        k = bisect.bisect_left(wanted, first)
        return k < len(wanted) and wanted[k] <= last

    return [folder / rel for rel, (first, last) in sorted(spans.items()) if holds(first, last)]


class WarehouseContext:
    """Reads upstream versions (and, in ``log``, the stage's own folder and its
    ``view_reads``); writes declared files into the stage's folder."""

    def __init__(self, stages: Mapping[str, Stage], folders: Mapping[str, Path], own: str,
                 own_dir: Path, executor: ExecutorSpec, params: Mapping[str, Any] | None = None,
                 inputs: Mapping[str, list[Item]] | None = None) -> None:
        self._stages = stages
        self._folders = dict(folders)
        self._own = own
        self._own_dir = own_dir
        self._executor = executor
        self._params = dict(params or {})
        self._inputs = dict(inputs or {})
        self.warnings: list[str] = []
        self.facts: dict[str, Any] = {}
        self._manifests: dict[Path, Manifest | None] = {}

    def _folder(self, stage: str) -> Path:
        if stage == self._own:
            return self._own_dir
        try:
            return self._folders[stage]
        except KeyError:
            raise KeyError(f"stage {self._own} reads {stage!r}, which it does not declare "
                           f"(upstream or view_reads), or which is not part of this run") from None

    def _schema(self, stage: str, name: str) -> pa.Schema:
        try:
            return self._stages[stage].outputs[name]
        except KeyError:
            raise KeyError(f"stage {stage!r} declares no table {name!r}") from None

    def table(self, stage: str, name: str, columns: list[str] | None = None) -> pa.Table:
        return read_table(self._folder(stage), name, self._schema(stage, name), columns)

    def scan(self, stage: str, name: str, items: Iterable[str] | None = None) -> pl.LazyFrame:
        schema = self._schema(stage, name)
        folder = self._folder(stage)
        parts = None
        if items is not None:
            if folder not in self._manifests:  # (read once, however many tables are scanned)
                self._manifests[folder] = read_manifest(folder)
            parts = item_parts(folder, name, items, self._manifests[folder])
        if parts is None:
            return scan_table(folder, name)
        if not parts:
            return pl.from_arrow(schema.empty_table()).lazy()
        return pl.scan_parquet([str(p) for p in parts])

    def ref(self, stage: str, name: str) -> TableRef:
        schema = self._schema(stage, name)
        path = table_path(self._folder(stage), name)
        if not path.exists():
            raise FileNotFoundError(path)
        return TableRef(str(path), schema)

    def has(self, stage: str, name: str) -> bool:
        folder = self._folders.get(stage, self._own_dir if stage == self._own else None)
        return (folder is not None and name in self._stages[stage].outputs
                and table_path(folder, name).exists())

    def params(self, stage: str) -> Any:
        if stage not in self._params:
            raise KeyError(f"stage {self._own} asks for the params of {stage!r}, "
                           f"which is not upstream of it")
        return self._params[stage]

    def inputs(self, name: str) -> list[Item]:
        if name not in self._stages[self._own].inputs:
            raise KeyError(f"stage {self._own} declares no input {name!r}")
        return list(self._inputs.get(name, []))

    def files(self, stage: str) -> Path:
        return self._folder(stage)

    def write_file(self, relpath: str, data: bytes | str) -> None:
        if not self._stages[self._own].declares_file(relpath):
            raise ValueError(f"write_file: {relpath!r} is not among the files stage "
                             f"{self._own} declares ({dict(self._stages[self._own].files)})")
        target = (self._own_dir / relpath).resolve()
        if not target.is_relative_to(self._own_dir.resolve()):
            raise ValueError(f"write_file: {relpath!r} leaves the stage folder")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data.encode() if isinstance(data, str) else bytes(data))

    def warn(self, message: str) -> None:
        self.warnings.append(message)

    def record(self, key: str, value: Any) -> None:
        json.dumps(value, allow_nan=False)  # a fact must survive the manifest as it is
        self.facts[key] = value

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        items = list(items)
        with open_executor(self._executor, len(items)) as ex:
            futures = [ex.submit(fn, it) for it in items]
            for fut in futures:
                yield fut.result()
