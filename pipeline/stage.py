"""The stage contract: what a stage declares, and what the framework hands it.

A stage is data plus two pure functions. It names its upstream stages, its
parameters (a frozen dataclass whose field defaults are the defaults), its
output tables (name -> Arrow schema), the other files it writes (``files``:
name -> glob, e.g. ``{"report": "report.md"}``) and any named file inputs
besides the corpus (``inputs``: name -> globs, e.g. ``{"maps": ("*.bsp",)}``,
filled from ``pipeline run --maps DIR``). It never sees a cache key or a
version: the framework decides whether it runs and where its outputs live.

Two shapes of stage exist:

* a *table* stage implements ``run(ctx, params) -> {table: pa.Table}``;
* an *item* stage (ingest) implements ``run_item(item, params) -> {table: pa.Table}``
  for one corpus file; the framework maps it over the corpus, caches each item by
  its content hash, and the stage's tables are the union of the item tables
  (stored as ``<table>/part-NNNNN.parquet`` folders). An item stage may add
  ``summarize(ctx, params)``, called once the union exists (``ctx.table`` of the
  stage itself works there), to ``ctx.warn`` what failed across the corpus.

``log(ctx, recording, params)`` writes the stage's recording. It runs after
every table of the run exists, so it may also read the stages named in
``view_reads`` (e.g. a map's geometry made by a later stage) without them
entering the stage's key; a change to those re-records, never recomputes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from fnmatch import fnmatch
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

    ``table``/``scan`` read a declared table of an upstream stage (direct or
    not; in ``log`` also of the stage itself and of its ``view_reads``);
    ``ref`` is a picklable handle on such a table (``.read(columns, where)``)
    for jobs sent through ``map``, so each reads its own rows where it runs;
    ``has`` says whether such a table is there to read (a stage in
    ``view_reads`` may not be part of the run). ``params`` gives an upstream
    stage's effective parameters, so a stage that reuses them declares the
    dependency rather than guessing defaults. ``inputs`` lists the files of a
    named input the stage declared. ``write_file`` stores a declared extra file
    inside the stage's version folder (checksummed like the tables).
    ``warn`` records a message in the run summary and the manifest;
    ``record`` keeps a fact of the run in the manifest (e.g. a hyperparameter
    the stage chose from its data). ``map`` runs ``fn`` over ``items`` on the configured executor, in order
    (``fn`` must be a picklable module-level function).
    Randomness is seeded from the stage's own params (a ``seed`` field), so the
    seed is part of the cache key; the context offers no hidden seed.
    """

    def table(self, stage: str, name: str, columns: list[str] | None = None) -> pa.Table: ...

    def scan(self, stage: str, name: str, items: Iterable[str] | None = None) -> Any:
        """A polars LazyFrame of the table; ``items`` (sha256 of corpus files of an item
        stage): read only the parts holding their rows, and rows of other files that share
        those parts (filter them)."""
        ...

    def ref(self, stage: str, name: str) -> Any: ...  # pipeline.refs.TableRef

    def has(self, stage: str, name: str) -> bool: ...

    def params(self, stage: str) -> Any: ...

    def inputs(self, name: str) -> list[Item]: ...

    def files(self, stage: str) -> Path:
        """Read-only folder of ``stage``'s version (for the files it declared)."""
        ...

    def write_file(self, relpath: str, data: bytes | str) -> None: ...

    def warn(self, message: str) -> None: ...

    def record(self, key: str, value: Any) -> None: ...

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
    files: Mapping[str, str] = field(default_factory=dict)
    inputs: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    view_reads: tuple[str, ...] = ()
    doc: str = ""
    default: bool = True  # False: runs only when named (an opt-in stage, e.g. a slow one)

    def __post_init__(self) -> None:
        if (self.run is None) == (self.run_item is None):
            raise TypeError(f"stage {self.name}: define exactly one of run / run_item")
        if self.run_item is not None and not self.corpus_patterns:
            raise TypeError(f"stage {self.name}: an item stage needs corpus_patterns")
        if not dataclasses.is_dataclass(self.params):
            raise TypeError(f"stage {self.name}: params must be a dataclass type")

    def declares_file(self, relpath: str) -> bool:
        """Whether ``relpath`` matches one of the declared ``files`` globs."""
        return any(fnmatch(relpath, pattern) for pattern in self.files.values())

    def default_params(self) -> Any:
        return self.params()
