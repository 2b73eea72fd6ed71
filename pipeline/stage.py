"""The stage contract: what a stage declares, and what the framework hands it.

A stage is data plus two pure functions. It names its upstream stages, its
parameters (a frozen dataclass whose field defaults are the defaults) and its
output tables (name -> Arrow schema). It never sees a path, a cache key or a
version: the framework decides whether it runs and where its outputs live.

Two shapes of stage exist:

* a *table* stage implements ``run(ctx, params) -> {table: pa.Table}``;
* an *item* stage (ingest) implements ``run_item(item, params) -> {table: pa.Table}``
  for one input file; the framework maps it over the corpus, caches each item by
  its content hash, and the stage's tables are the union of the item tables
  (stored as ``<table>/<item-id>.parquet`` folders). An item stage may add
  ``summarize(ctx, params)``, called once the union exists (``ctx.table`` of the
  stage itself works there), to ``ctx.warn`` what failed across the corpus.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import pyarrow as pa


@dataclass(frozen=True)
class Item:
    """One corpus file handed to an item stage."""

    path: Path
    sha256: str
    size: int


class Context(Protocol):
    """What ``run`` and ``log`` may ask of the framework.

    ``table``/``scan`` read any declared table of an upstream stage (or, in
    ``log``, of the stage itself). ``write_file`` stores an extra artifact file
    inside the stage's version folder (checksummed like the tables).
    ``warn`` records a message in the run summary and the manifest.
    ``map`` runs ``fn`` over ``items`` on the configured executor, in order
    (``fn`` must be a picklable module-level function).
    Randomness is seeded from the stage's own params (a ``seed`` field), so the
    seed is part of the cache key; the context offers no hidden seed.
    """

    def table(self, stage: str, name: str, columns: list[str] | None = None) -> pa.Table: ...

    def scan(self, stage: str, name: str) -> Any:  # polars.LazyFrame
        ...

    def files(self, stage: str) -> Path:
        """Read-only folder of ``stage``'s version (for artifacts it wrote)."""
        ...

    def write_file(self, relpath: str, data: bytes | str) -> None: ...

    def warn(self, message: str) -> None: ...

    def map(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]: ...


@dataclass(frozen=True)
class lazy:  # noqa: N801 - used like a function
    """A function named by module and attribute, imported on first call.

    Lets a registry bind heavy code (a viewer, a learner) without paying its import
    whenever the framework only needs the declarations, e.g. to find all stages cached.
    Picklable, so it travels to worker processes.
    """

    module: str
    attr: str

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        import importlib

        return getattr(importlib.import_module(self.module), self.attr)(*args, **kwargs)


RunFn = Callable[[Context, Any], Mapping[str, pa.Table]]
ItemFn = Callable[[Item, Any], Mapping[str, pa.Table]]
LogFn = Callable[[Context, Any, Any], None]  # (ctx, recording, params)


@dataclass(frozen=True)
class Stage:
    """Declaration of one pipeline stage.

    ``version`` is the stage's code version: bump it when a change to the code
    changes what the stage outputs for the same inputs and parameters.
    ``default = False`` makes a stage opt-in: a run that names no stage leaves it
    (and nothing else) out; naming it runs it with its upstream.
    """

    name: str
    version: str
    params: type
    outputs: Mapping[str, pa.Schema]
    upstream: tuple[str, ...] = ()
    run: RunFn | None = None
    run_item: ItemFn | None = None
    corpus_patterns: tuple[str, ...] = ()
    summarize: Callable[[Context, Any], None] | None = None
    log: LogFn | None = None
    doc: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)
    default: bool = True

    def __post_init__(self) -> None:
        if (self.run is None) == (self.run_item is None):
            raise TypeError(f"stage {self.name}: define exactly one of run / run_item")
        if self.run_item is not None and not self.corpus_patterns:
            raise TypeError(f"stage {self.name}: an item stage needs corpus_patterns")
        if not dataclasses.is_dataclass(self.params):
            raise TypeError(f"stage {self.name}: params must be a dataclass type")

    def default_params(self) -> Any:
        return self.params()
