"""An in-memory ``Context`` for testing a stage's ``run`` without a warehouse."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import polars as pl
import pyarrow as pa

from .refs import MemoryRef
from .stage import Item


class MemoryContext:
    """Serves upstream tables from a dict; collects files and warnings.

    >>> ctx = MemoryContext({"ingest": {"frames": pa.table({"a": [1]})}})
    >>> ctx.table("ingest", "frames").num_rows
    1
    """

    def __init__(self, tables: Mapping[str, Mapping[str, pa.Table]] | None = None,
                 files: Mapping[str, Path] | None = None, params: Mapping[str, Any] | None = None,
                 inputs: Mapping[str, list[Item]] | None = None) -> None:
        self._tables = {k: dict(v) for k, v in (tables or {}).items()}
        self._files = dict(files or {})
        self._params = dict(params or {})
        self._inputs = {k: list(v) for k, v in (inputs or {}).items()}
        self.written: dict[str, bytes] = {}
        self.warnings: list[str] = []
        self.facts: dict[str, Any] = {}

    def table(self, stage: str, name: str, columns: list[str] | None = None) -> pa.Table:
        t = self._tables[stage][name]
        return t.select(columns) if columns else t

    def scan(self, stage: str, name: str, items: Iterable[str] | None = None) -> pl.LazyFrame:
        """The whole table (``items`` only narrows what a warehouse reads)."""
        return pl.from_arrow(self._tables[stage][name]).lazy()

    def ref(self, stage: str, name: str) -> MemoryRef:
        return MemoryRef(self._tables[stage][name])

    def has(self, stage: str, name: str) -> bool:
        return name in self._tables.get(stage, {})

    def params(self, stage: str) -> Any:
        try:
            return self._params[stage]
        except KeyError:
            raise KeyError(f"MemoryContext was given no params for {stage!r}") from None

    def inputs(self, name: str) -> list[Item]:
        return list(self._inputs.get(name, []))

    def files(self, stage: str) -> Path:
        return self._files[stage]

    def write_file(self, relpath: str, data: bytes | str) -> None:
        self.written[relpath] = data.encode() if isinstance(data, str) else bytes(data)

    def warn(self, message: str) -> None:
        self.warnings.append(message)

    def record(self, key: str, value: Any) -> None:
        self.facts[key] = value

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
        return map(fn, items)
