"""Where things live in a warehouse. Every path pattern is a named constant here.

    <warehouse>/
      .lock                          held by the run that writes
      state.json                     corpus and options of the last run (for status)
      <stage>/<version>/             one complete version: manifest.json, tables, <stage>.rrd
      <stage>/latest                 text file naming the newest complete version
      _items/<stage>/<kk>/<key>/     per-item cache of item stages (kk = key[:2]): parquet, IPC
      _tmp/                          versions being written: never read, swept by the next run
      _cache/filehash.json           (inode, size, mtime, ctime) -> sha256: unchanged files are not rehashed
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

MANIFEST = "manifest.json"
LATEST = "latest"
LOCK = ".lock"
STATE = "state.json"
ITEMS = "_items"
TMP = "_tmp"
CACHE = "_cache"
FILEHASH = "filehash.json"
TABLE_FILE = "{table}.parquet"
PART_FILE = "{part}.parquet"
ITEM_TABLES_FILE = "tables.arrows"  # per-item cache: the small tables, Arrow IPC streams in a row
ITEM_PART_FILE = "{table}.parquet"  # per-item cache: a big table, already a part of the version
RECORDING = "{stage}.rrd"


@dataclass(frozen=True)
class Warehouse:
    root: Path

    def stage_dir(self, stage: str) -> Path:
        return self.root / stage

    def version_dir(self, stage: str, version: str) -> Path:
        return self.root / stage / version

    def latest_file(self, stage: str) -> Path:
        return self.root / stage / LATEST

    def item_dir(self, stage: str, key: str) -> Path:
        return self.root / ITEMS / stage / key[:2] / key

    @property
    def tmp(self) -> Path:
        return self.root / TMP

    @property
    def lock(self) -> Path:
        return self.root / LOCK

    @property
    def state(self) -> Path:
        return self.root / STATE

    @property
    def filehash(self) -> Path:
        return self.root / CACHE / FILEHASH

    @classmethod
    def of_version(cls, version_dir: Path) -> Warehouse:
        """The warehouse a version folder (``<warehouse>/<stage>/<version>``) belongs to."""
        return cls(Path(version_dir).parent.parent)

    def latest_version(self, stage: str) -> str | None:
        try:
            name = self.latest_file(stage).read_text().strip()
        except OSError:
            return None
        return name or None
