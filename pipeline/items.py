"""Item stages: one cached result per corpus file, keyed by its content.

Each item is written by whichever worker ran it into ``_items/<stage>/<kk>/<key>/``
(via a temporary folder and a rename), so a run killed halfway keeps every item
it finished, and a renamed or duplicated file maps to the same key. Items are
Arrow IPC files (a write costs a tenth of a small parquet file's); the stage's
version gathers them into a few large parquet parts (``PartWriter``), which is
also what downstream stages read fastest.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
import uuid
from collections.abc import Iterable
from dataclasses import dataclass
from fnmatch import fnmatch
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from .schema import conform

from .errors import PipelineError
from .keys import file_sha256
from .layout import ITEM_TABLE_FILE, PART_FILE
from .stage import Item, Stage

ITEM_META = "item.json"
WRITE_OPTS = {"compression": "zstd"}


def write_options(schema: pa.Schema) -> dict[str, Any]:
    """Parquet options for a table of ``schema``: zstd, and dictionary encoding for its
    text columns only (numeric columns gain little from a dictionary: measured on the
    ingest tables, they read back 2-3x slower for a file about 20% smaller)."""
    text = [f.name for f in schema if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)]
    return {**WRITE_OPTS, "use_dictionary": text}
IPC_OPTS = pa.ipc.IpcWriteOptions(compression="lz4")
ROW_GROUP_ROWS = 262_144  # rows buffered before a parquet row group is written
PART_ROWS = 4_194_304  # rows per parquet part before the next part starts


def discover(corpus: Path, patterns: Iterable[str]) -> list[Path]:
    """Corpus files matching ``patterns`` (recursive, sorted, links followed once)."""
    if not corpus.exists():
        raise PipelineError(f"corpus folder {corpus} does not exist")
    if not corpus.is_dir():
        raise PipelineError(f"corpus {corpus} is not a folder")
    patterns = tuple(patterns)
    found = sorted(p for p in corpus.rglob("*")
                   if p.is_file() and any(fnmatch(p.name.lower(), pat) for pat in patterns))
    if not found:
        raise PipelineError(f"corpus folder {corpus} holds no demos ({', '.join(patterns)})")
    return found


def discover_all(folders: Iterable[Path], patterns: Iterable[str]) -> list[Path]:
    """Files matching ``patterns`` under each folder, in folder order (none found is fine).

    A named input (``Stage.inputs``) is optional: no folder, or folders without a
    match, give an empty list; a folder that does not exist is an error.
    """
    patterns = tuple(p.lower() for p in patterns)
    out: list[Path] = []
    for folder in folders:
        folder = Path(folder).expanduser()
        if not folder.is_dir():
            raise PipelineError(f"input folder {folder} does not exist or is not a folder")
        out += sorted(p for p in folder.rglob("*")
                      if p.is_file() and any(fnmatch(p.name.lower(), pat) for pat in patterns))
    return out


class HashCache:
    """(path, size, mtime_ns) -> sha256, persisted, so unchanged files are hashed once."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self._data: dict[str, list[Any]] = json.loads(path.read_text())
        except (OSError, ValueError):
            self._data = {}
        self._dirty = False

    def sha256(self, p: Path) -> tuple[str, int]:
        st = p.stat()
        key = str(p.resolve())
        hit = self._data.get(key)
        if hit and hit[0] == st.st_size and hit[1] == st.st_mtime_ns:
            return hit[2], st.st_size
        sha = file_sha256(p)
        self._data[key] = [st.st_size, st.st_mtime_ns, sha]
        self._dirty = True
        return sha, st.st_size

    def save(self) -> None:
        if self._dirty:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps(self._data))
            tmp.replace(self.path)


@dataclass(frozen=True)
class ItemResult:
    sha256: str
    rows: dict[str, int]
    seconds: float
    error: str | None = None


def read_item_meta(folder: Path) -> dict[str, Any] | None:
    """The item's metadata when its folder is complete and its checksums hold."""
    try:
        meta = json.loads((folder / ITEM_META).read_text())
        for name, sha in meta["files"].items():
            if file_sha256(folder / name) != sha:
                return None
        return meta
    except (OSError, ValueError, KeyError, TypeError):
        return None


def run_item_job(stage: Stage, params: Any, item: Item, dest: str, tmp_root: str) -> ItemResult:
    """Run one item and publish it at ``dest``. Runs in a worker process."""
    t0 = time.perf_counter()
    tables = stage.run_item(item, params)
    tmp = Path(tmp_root) / f"item-{uuid.uuid4().hex}"
    tmp.mkdir(parents=True)
    files, rows = {}, {}
    for name, schema in stage.outputs.items():
        if name not in tables:
            raise ValueError(f"stage {stage.name}: item {item.path} returned no table {name!r}")
        table = conform(tables[name], schema, f"{stage.name}.{name}")
        fname = ITEM_TABLE_FILE.format(table=name)
        sink = pa.BufferOutputStream()  # hashed in memory, not read back from disk
        with pa.ipc.new_file(sink, table.schema, options=IPC_OPTS) as writer:
            writer.write_table(table)
        data = sink.getvalue()
        (tmp / fname).write_bytes(data)
        files[fname] = hashlib.sha256(data).hexdigest()
        rows[name] = table.num_rows
    meta = {"sha256": item.sha256, "path": str(item.path), "rows": rows, "files": files,
            "seconds": time.perf_counter() - t0}
    (tmp / ITEM_META).write_text(json.dumps(meta, sort_keys=True))
    final = Path(dest)
    final.parent.mkdir(parents=True, exist_ok=True)
    if final.exists():
        shutil.rmtree(final)
    try:
        os.rename(tmp, final)
    except OSError:  # another worker published the same content first
        shutil.rmtree(tmp, ignore_errors=True)
    return ItemResult(item.sha256, rows, meta["seconds"])


def read_item_table(folder: Path, name: str) -> pa.Table:
    with pa.memory_map(str(folder / ITEM_TABLE_FILE.format(table=name))) as src:
        return pa.ipc.open_file(src).read_all()


class PartWriter:
    """Streams many small tables into ``part-NNNNN.parquet`` files of one folder.

    Memory stays bounded (one row group's buffer); row groups and parts have
    fixed sizes, so the same tables in the same order give the same files.
    """

    def __init__(self, folder: Path, schema: pa.Schema) -> None:
        self.folder, self.schema = folder, schema
        self._buf: list[pa.Table] = []
        self._buffered = self._in_part = self._parts = 0
        self._writer: pq.ParquetWriter | None = None
        folder.mkdir(parents=True, exist_ok=True)

    def add(self, table: pa.Table) -> None:
        if table.num_rows:
            self._buf.append(table)
            self._buffered += table.num_rows
            if self._buffered >= ROW_GROUP_ROWS:
                self._flush()

    def _flush(self) -> None:
        if not self._buf:
            return
        if self._writer is None:
            name = PART_FILE.format(part=f"part-{self._parts:05d}")
            self._writer = pq.ParquetWriter(self.folder / name, self.schema, **write_options(self.schema))
            self._parts += 1
        self._writer.write_table(pa.concat_tables(self._buf), row_group_size=ROW_GROUP_ROWS)
        self._in_part += self._buffered
        self._buf, self._buffered = [], 0
        if self._in_part >= PART_ROWS:
            self._writer.close()
            self._writer, self._in_part = None, 0

    def close(self) -> None:
        self._flush()
        if self._writer is not None:
            self._writer.close()
        if self._parts == 0:  # an empty table is still a readable, typed part
            pq.write_table(self.schema.empty_table(), self.folder / PART_FILE.format(part="part-00000"),
                           **write_options(self.schema))
