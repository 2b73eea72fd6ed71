"""Every table of a warehouse's latest versions, to compare two runs."""

from __future__ import annotations

from pathlib import Path

import polars as pl

from pipeline.context import read_table
from pipeline.layout import Warehouse
from pipeline.manifest import read_manifest


def latest_tables(root: Path) -> dict[str, pl.DataFrame]:
    """``stage.table`` -> the table of the stage's latest version, for every stage in
    ``root`` that has one."""
    wh, out = Warehouse(root), {}
    for stage in sorted(p.name for p in root.iterdir() if (p / "latest").is_file()):
        folder = wh.version_dir(stage, wh.latest_version(stage))
        for name in read_manifest(folder).tables:
            out[f"{stage}.{name}"] = pl.from_arrow(read_table(folder, name))
    return out


def differences(a: Path, b: Path) -> list[str]:
    """The tables that differ between two warehouses' latest versions (or one lacks)."""
    ta, tb = latest_tables(a), latest_tables(b)
    return sorted(k for k in ta.keys() | tb.keys()
                  if k not in ta or k not in tb or not ta[k].equals(tb[k]))
