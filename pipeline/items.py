"""Item stages: one cached result per corpus file, keyed by its content.

Each item is written by whichever worker ran it into ``_items/<stage>/<kk>/<key>/``
(via a temporary folder and a rename), so a run killed halfway keeps every item
it finished, and a renamed or duplicated file maps to the same key.

Each table of an item is written once. One of at least ``LINK_ROWS`` rows is a
parquet file that the stage's version takes as one of its parts by a hard link
(``parts.PartWriter.add_file``): never decoded or encoded again. The smaller ones are
Arrow IPC streams, one after another in one file (``item.json`` says where each is: a
file a table cost more to write and to open than the table itself, for a small demo),
and the version gathers consecutive small ones into large parquet parts, which is what
later stages read fastest (where those parts end is told by the items' keys, and a part
of the stage's previous version that holds the same items is linked, not written
again: ``parts.PartWriter``).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import time
import uuid
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from fnmatch import fnmatch
from pathlib import Path
from typing import Any

import pyarrow as pa

from .errors import PipelineError
from .hashcache import HashCache, checksum
from .layout import ITEM_PART_FILE, ITEM_TABLES_FILE
from .parts import PartWriter, conform_held, parquet_bytes, write_options  # noqa: F401 (runner)
from .stage import Item, Stage

ITEM_META = "item.json"
ITEM_FORMAT = 3  # 3: the small tables in one file; 2: an IPC file each; 1: IPC only
IPC_OPTS = pa.ipc.IpcWriteOptions(compression=None)  # lz4 costs ~0.5 ms a table, 10x the write
#: an item table of this many rows is a parquet part of its own; a smaller one is IPC,
#: written, hashed, read back and encoded into a gathered part. Measured (CPU s, stage of
#: 200 synthetic duels, whose frames are 12,000 rows each): 6.8-7.3 at 16,384 rows, 6.1-6.5
#: at 8,192 or 4,096; on 160 real-demo prefixes (frames 3,400 rows, entities 9,700 on
#: average) 3.6-3.9 at 4,096-16,384, 4.1 at 1,024 (a file's own cost, ~1 ms, is then paid
#: by more tables than it saves)
LINK_ROWS = 8_192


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


@dataclass(frozen=True)
class ItemResult:
    sha256: str
    rows: dict[str, int]
    seconds: float
    error: str | None = None


def read_item_meta(folder: Path, hashes: HashCache | None = None,
                   verify: bool = True) -> dict[str, Any] | None:
    """The item's metadata when its folder is complete, of this format, and (``verify``)
    its checksums hold (``hashes``: as remembered, else every file read); an item of
    another format is redone, as if it were missing. (``verify=False`` is for items this
    run just published: their folder appears only once complete.)"""
    try:
        meta = json.loads((folder / ITEM_META).read_text())
        if meta.get("format") != ITEM_FORMAT:
            return None
        for name, sha in meta["files"].items():
            path = folder / name
            if not verify:
                if not path.is_file():
                    return None
            elif not path.is_file() or checksum(path, hashes) != sha:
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
    files, rows, streams, at = {}, {}, {}, 0
    written: dict[str, list[int]] = {}  # file -> (inode, size, mtime_ns) as written
    small: list[pa.Buffer] = []
    for name, schema in stage.outputs.items():
        if name not in tables:
            raise ValueError(f"stage {stage.name}: item {item.path} returned no table {name!r}")
        table = conform_held(tables[name], schema, f"{stage.name}.{name}")
        rows[name] = table.num_rows
        if table.num_rows >= LINK_ROWS:
            fname, data = ITEM_PART_FILE.format(table=name), parquet_bytes(table, schema)
            with open(tmp / fname, "wb") as f:  # hashed in memory, not read back from disk
                f.write(data)
            files[fname] = hashlib.sha256(data).hexdigest()
            written[fname] = _as_written(tmp / fname)
        else:
            small.append(_ipc_stream(table))
            streams[name] = [at, small[-1].size]
            at += small[-1].size
    if small:  # (one stream after another: not joined into one more copy first)
        digest = hashlib.sha256()
        with open(tmp / ITEM_TABLES_FILE, "wb") as f:
            for buf in small:
                f.write(buf)
                digest.update(buf)
        files[ITEM_TABLES_FILE] = digest.hexdigest()
        written[ITEM_TABLES_FILE] = _as_written(tmp / ITEM_TABLES_FILE)
    meta = {"sha256": item.sha256, "path": str(item.path), "rows": rows, "files": files,
            "written": written, "streams": streams, "format": ITEM_FORMAT,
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


def _as_written(path: Path) -> list[int]:
    """What the file is as its checksum was taken (the parent remembers it with that
    checksum only if it is still so: ``HashCache.remember``)."""
    st = os.stat(path)
    return [st.st_ino, st.st_size, st.st_mtime_ns]


def _ipc_stream(table: pa.Table) -> pa.Buffer:
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema, options=IPC_OPTS) as writer:
        writer.write_table(table)
    return sink.getvalue()


def read_item_tables(folder: Path, meta: dict[str, Any]) -> dict[str, Callable[[], pa.Table] | Path]:
    """The tables of a complete item (``meta``: its ``item.json``): each small one as a
    function that reads it as its stage handed it over (the item's one file is mapped at
    the first call: a gathered part linked from the previous version reads none of its
    items), each big one as the path of its parquet file."""
    out: dict[str, Callable[[], pa.Table] | Path] = {}
    if ITEM_TABLES_FILE in meta["files"]:
        streams = _Streams(folder / ITEM_TABLES_FILE, meta["streams"])
        out.update((name, functools.partial(streams.table, name)) for name in meta["streams"])
    for name in meta["rows"]:
        if name not in out:
            out[name] = folder / ITEM_PART_FILE.format(table=name)
    return out


class _Streams:
    """The IPC streams of an item's small tables, one after another in one file."""

    def __init__(self, path: Path, streams: dict[str, list[int]]) -> None:
        self.path, self.streams, self._buf = path, streams, None

    def table(self, name: str) -> pa.Table:
        if self._buf is None:
            with pa.memory_map(str(self.path)) as src:
                self._buf = src.read_buffer()  # (the tables keep the mapping alive)
        at, size = self.streams[name]
        return pa.ipc.open_stream(self._buf.slice(at, size)).read_all()


def add_item(writers: dict[str, PartWriter], folder: Path, meta: dict[str, Any],
             item: int | None = None) -> None:
    """The item in ``folder`` (``meta``: its ``item.json``; the folder is named by the
    item's key; ``item``: its position in the stage's items) as the next rows of each
    table's ``writers``."""
    for name, t in read_item_tables(folder, meta).items():
        if isinstance(t, Path):
            writers[name].add_file(t, meta["files"].get(t.name), item)
        else:
            writers[name].add(t, folder.name, rows=meta["rows"][name], item=item)
