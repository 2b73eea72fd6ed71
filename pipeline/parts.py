"""Parquet files of declared tables: options, the writer, and the parts of an item stage.

A string column may be handed over dictionary-encoded (the same values, held as
indices into a small dictionary, as Arrow allows): that is how a table with a
64-character id in every row stays cheap to build and to write, since parquet
dictionary-encodes text columns anyway and, given the dictionary, need not hash
every value again. The files still declare the table's schema (``ARROW:schema``
in the footer, as pyarrow itself writes it), so every reader gets plain strings:
the representation never leaks into a later stage.
"""

from __future__ import annotations

import base64
import hashlib
import os
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import pyarrow as pa
import pyarrow.parquet as pq

from .keys import file_sha256
from .layout import PART_FILE
from .schema import conform, per_schema

WRITE_OPTS = {"compression": "lz4", "write_batch_size": 65_536}
ROW_GROUP_ROWS = 262_144  # rows of gathered tables per part (and parquet row group), at most
CUT_MIN_ROWS = ROW_GROUP_ROWS // 2  # a part may end after this many rows or ...
CUT_MIN_ITEMS = 256  # ... items (a table of a row a demo), ...
CUT_ONE_IN = 8  # ... at an item whose key is 0 modulo this (content-defined: see PartWriter)
_INDEX = pa.int32()  # dictionary indices as written
_LAYOUT = "gathered parts 1"  # part of every run id: a new layout never reuses an old part


def write_options(schema: pa.Schema) -> dict[str, Any]:
    """Parquet options for a table of ``schema``: lz4; dictionary encoding for its text
    columns only; statistics for its non-null text columns only (the ids rows are
    selected by).

    Measured on the ingest entities (the bulk of every corpus): zstd makes files 0.6x
    the size but costs 1.7x the CPU to write, and reads back slower; numeric columns
    gain little from a dictionary (they read back 2-3x slower for a file about 20%
    smaller); min/max statistics of every column cost a quarter of the write (those of
    a nullable text column, a name, 10 ns a row), and only those of the ids are ever
    used, to skip row groups and files of rows not asked for. Values are encoded in
    batches of 64k rows, not pyarrow's default 1k: 17% less CPU per entity row, the
    same bytes.
    """
    return dict(_layout(schema).options)


class _Layout(NamedTuple):
    """What our files make of a declared schema (~0.3 ms a table to work out, per item and
    table, before it was done once per schema)."""

    is_text: tuple[bool, ...]
    written: pa.Schema
    options: dict[str, Any]


@per_schema
def _layout(schema: pa.Schema) -> _Layout:
    fields = list(schema)
    is_text = tuple(pa.types.is_string(f.type) or pa.types.is_large_string(f.type) for f in fields)
    text = [f.name for f, t in zip(fields, is_text) if t]
    keys = [f.name for f, t in zip(fields, is_text) if t and not f.nullable]
    written = pa.schema([f.with_type(pa.dictionary(_INDEX, f.type)) if t else f
                         for f, t in zip(fields, is_text)])
    options = {**WRITE_OPTS, "use_dictionary": text, "write_statistics": keys or False}
    return _Layout(is_text, written, options)


def held_as(table: pa.Table, schema: pa.Schema) -> pa.Schema:
    """``schema`` with each text field typed as ``table`` holds it when that is a
    dictionary of the declared type (other fields as declared). The answers for the
    last few table schemas are kept: comparing two schemas costs far less than walking
    one's fields (~40 us a table, every table of every item)."""
    have, seen = table.schema, _held_seen(schema)
    for known, answer in seen:
        if have.equals(known):
            return answer
    names = have.names
    held = tuple((names[i], t) for i, t in enumerate(have.types) if pa.types.is_dictionary(t))
    answer = held_schema(schema, held) if held else schema
    seen.insert(0, (have, answer))
    del seen[_HELD_KEPT:]
    return answer


_HELD_KEPT = 4  # table schemas remembered per declared schema


@per_schema
def _held_seen(schema: pa.Schema) -> list[tuple[pa.Schema, pa.Schema]]:
    """(table schema, ``held_as`` answer) pairs, most recent first."""
    return []


@per_schema
def held_schema(schema: pa.Schema, held: tuple[tuple[str, pa.DataType], ...]) -> pa.Schema:
    """``schema`` with the fields named in ``held`` (name, dictionary type) of that type,
    where it is a dictionary of the declared type."""
    types = dict(held)
    return pa.schema([f.with_type(types[f.name])
                      if f.name in types and types[f.name].value_type.equals(f.type) else f
                      for f in schema], metadata=schema.metadata)


def conform_held(table: pa.Table, schema: pa.Schema, name: str) -> pa.Table:
    """``conform``, keeping dictionary-encoded text columns as they are."""
    return conform(table, held_as(table, schema), name)


def _written_schema(schema: pa.Schema) -> pa.Schema:
    """The physical schema of our files: every text field as dictionary<int32, text>."""
    return _layout(schema).written


def as_written(table: pa.Table, schema: pa.Schema) -> pa.Table:
    """``table`` (conforming to ``schema``, text plain or dictionary-encoded) with every
    text column dictionary-encoded with int32 indices: the physical schema of our files."""
    layout = _layout(schema)
    cols = table.columns
    for i, text in enumerate(layout.is_text):
        if text:
            col = cols[i]
            if not pa.types.is_dictionary(col.type):
                cols[i] = col.dictionary_encode()
            elif not col.type.index_type.equals(_INDEX):
                cols[i] = col.cast(layout.written.field(i).type)
    return pa.Table.from_arrays(cols, schema=layout.written)


def _one_chunk(table: pa.Table) -> pa.Table:
    """Each column as one chunk with one dictionary (what parquet writes without
    re-encoding)."""
    if any(c.num_chunks > 1 for c in table.columns):
        table = table.unify_dictionaries().combine_chunks()
    return table


def _concat_written(tables: list[pa.Table], schema: pa.Schema) -> pa.Table:
    """``as_written`` of the tables one after another: each run of tables held alike is
    concatenated first (a small table costs as much to convert as a large one)."""
    runs: list[list[pa.Table]] = []
    for t in tables:
        if runs and t.schema.equals(runs[-1][0].schema):
            runs[-1].append(t)
        else:
            runs.append([t])
    return pa.concat_tables([as_written(pa.concat_tables(run), schema) for run in runs])


def open_writer(where: Any, schema: pa.Schema) -> pq.ParquetWriter:
    """A parquet writer of ``as_written`` tables whose file declares ``schema``."""
    w = pq.ParquetWriter(where, _written_schema(schema), store_schema=False, **write_options(schema))
    w.add_key_value_metadata({"ARROW:schema": base64.b64encode(schema.serialize().to_pybytes())})
    return w


def parquet_bytes(table: pa.Table, schema: pa.Schema) -> pa.Buffer:
    """One table as a whole parquet file, in memory (a buffer: written and hashed as it is,
    never copied into ``bytes``)."""
    sink = pa.BufferOutputStream()
    w = open_writer(sink, schema)
    w.write_table(_one_chunk(as_written(table, schema)), row_group_size=ROW_GROUP_ROWS)
    w.close()
    return sink.getvalue()


class PartWriter:
    """Streams many tables into ``part-NNNNN.parquet`` files of one folder, in order.

    Small tables (``add``, one per item) are gathered into parts of at most about
    ``ROW_GROUP_ROWS`` rows, one row group each: memory stays bounded, and the same
    tables in the same order give the same files. Where a part ends is told by the
    items' keys (after ``CUT_MIN_ROWS`` rows or ``CUT_MIN_ITEMS`` items, at the first
    item whose key is 0 modulo ``CUT_ONE_IN``), not by counts alone: a demo added to a
    corpus changes the part it falls in, and the parts after it end where they ended
    before. Each part's run of items is named by ``run_id`` (kept in ``runs``; the
    stage's manifest lists them); a run found in ``reuse`` (run -> (file, sha256), the
    parts of the stage's previous version) is linked from there, its checksum checked,
    rather than encoded again (``check(file, sha256)``: whether it still holds those
    bytes; default: read it). So a rerun after one new demo writes about one part per
    table, not the whole corpus.

    A table that already is a parquet file of its own (``add_file``, written by
    ``parquet_bytes``) becomes the next part as it is, by a hard link (a copy where
    links are not possible): its bytes are written once.
    """

    def __init__(self, folder: Path, schema: pa.Schema,
                 reuse: Mapping[str, tuple[Path, str]] | None = None,
                 check: Callable[[Path, str], bool] | None = None) -> None:
        self.folder, self.schema, self.reuse = folder, schema, reuse or {}
        self.check = check or _unchanged
        self._buf: list[pa.Table] = []
        self._keys: list[str] = []
        self._buffered = self._parts = 0
        #: sha256 of the parts linked from files whose checksum was known
        self.checksums: dict[str, str] = {}
        self.runs: dict[str, str] = {}  # gathered part -> its run_id
        #: part -> (first, last) position of the items whose rows it holds (``item``)
        self.spans: dict[str, tuple[int, int]] = {}
        self._span: tuple[int, int] | None = None
        self.reused = 0  # parts linked from ``reuse``
        folder.mkdir(parents=True, exist_ok=True)

    def _next(self) -> Path:
        path = self.folder / PART_FILE.format(part=f"part-{self._parts:05d}")
        self._parts += 1
        return path

    def add(self, table: pa.Table | Callable[[], pa.Table], key: str | None = None,
            rows: int | None = None, item: int | None = None) -> None:
        """``table``: the rows of one item (or a function that reads them, and ``rows``
        their count: read only if the part is written), whose ``key`` (None: the part
        ends by its size only) may end the part; ``item``: its position among the items
        (ascending: the parts' ``spans``)."""
        if item is not None:
            self._span = (item if self._span is None else self._span[0], item)
        if isinstance(table, pa.Table):
            rows = table.num_rows
        elif rows is None:
            raise TypeError("PartWriter.add: a table read later needs its row count")
        if rows:
            self._buf.append(table)  # (made ``as_written`` when the part is written)
            self._buffered += rows
        if key is not None:
            self._keys.append(key)
        if self._buffered >= ROW_GROUP_ROWS or (
                key is not None and (self._buffered >= CUT_MIN_ROWS or len(self._keys) >= CUT_MIN_ITEMS)
                and int(key[:8], 16) % CUT_ONE_IN == 0):
            self._end_run()

    def add_file(self, path: Path, sha256: str | None = None, item: int | None = None) -> None:
        """``path`` as the next part; ``sha256``: its checksum, when known (kept in
        ``checksums``, so that the stage's manifest need not read the file again);
        ``item`` as for ``add``."""
        self._end_run()
        target = self._next()
        _link(path, target)
        if item is not None:
            self.spans[target.name] = (item, item)
        if sha256 is not None:
            self.checksums[target.name] = sha256

    def _end_run(self) -> None:
        keys, self._keys = self._keys, []
        span, self._span = self._span, None
        if not self._buf:
            return
        run, target = run_id(self.schema, keys), self._next()
        self.runs[target.name] = run
        if span is not None:
            self.spans[target.name] = span
        prior = self.reuse.get(run)
        if prior is not None and self.check(*prior):
            _link(prior[0], target)
            self.checksums[target.name] = prior[1]
            self.reused += 1
        else:
            tables = [t if isinstance(t, pa.Table) else t() for t in self._buf]
            with open_writer(target, self.schema) as w:
                w.write_table(_one_chunk(_concat_written(tables, self.schema)),
                              row_group_size=2 * ROW_GROUP_ROWS)  # (one group: a run may pass the size)
        self._buf, self._buffered = [], 0

    def close(self) -> None:
        self._end_run()
        if self._parts == 0:  # an empty table is still a readable, typed part
            with open_writer(self._next(), self.schema) as w:
                w.write_table(as_written(self.schema.empty_table(), self.schema))


def _unchanged(path: Path, sha256: str) -> bool:
    """``path`` still holds the bytes of checksum ``sha256`` (False if it is gone)."""
    try:
        return file_sha256(path) == sha256
    except OSError:
        return False


def _link(path: Path, target: Path) -> None:
    try:
        os.link(path, target)
    except OSError:  # another filesystem, or one without hard links
        shutil.copyfile(path, target)


def run_id(schema: pa.Schema, keys: list[str]) -> str:
    """What a gathered part holds: its schema, the layout (and pyarrow, which encodes it)
    and the keys of its items, in order (an item's key names its tables exactly)."""
    h = hashlib.sha256(f"{_LAYOUT}\n{pa.__version__}\n".encode())
    h.update(_schema_bytes(schema))
    h.update("\n".join(keys).encode())
    return h.hexdigest()


@per_schema
def _schema_bytes(schema: pa.Schema) -> bytes:
    return schema.serialize().to_pybytes()
