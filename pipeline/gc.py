"""``pipeline gc``: drop versions and cached items the latest run no longer uses."""

from __future__ import annotations

import shutil
from pathlib import Path

from .hashcache import HashCache
from .layout import ITEMS, Warehouse
from .lock import warehouse_lock
from .manifest import read_manifest


def collect(wh: Warehouse, stage_names: list[str], dry_run: bool = False) -> list[Path]:
    """Remove every version but each stage's latest, unreferenced items, and ``_tmp``."""
    removed: list[Path] = []
    with warehouse_lock(wh.lock):
        keep_items: set[str] = set()
        for name in stage_names:
            latest = wh.latest_version(name)
            sdir = wh.stage_dir(name)
            if not sdir.is_dir():
                continue
            for v in sorted(p for p in sdir.iterdir() if p.is_dir()):
                if v.name == latest:
                    m = read_manifest(v)
                    keep_items.update(i.get("item_key", "") for i in (m.inputs if m else []))
                else:
                    removed.append(v)
        items_root = wh.root / ITEMS
        if items_root.is_dir():
            for d in sorted(items_root.glob("*/*/*")):
                if d.is_dir() and d.name not in keep_items:
                    removed.append(d)
        if wh.tmp.exists():
            removed.append(wh.tmp)
        if not dry_run:
            for p in removed:
                shutil.rmtree(p, ignore_errors=True)
            hashes = HashCache(wh.filehash)
            hashes.prune()  # (the checksums of files gone)
            hashes.save()
    return removed
