"""What each stage shows in its Rerun recording: ``log(ctx, rec, params)`` per stage.

Each module reads the stage's just-written tables (and upstream ones) through
``ctx``, sends them column-wise through :mod:`pipeline.recording` and sets a
default blueprint built by its ``blueprint(...)`` function. Limits on how many
demos, points or edges go into a recording are keyword arguments of ``log``
with documented defaults; the tables themselves always keep the full data.

Entity paths share one layout so that views line up across stages::

    /world/<map>/...        3D, in Quake units (z up); one 3D view per map
    /plots/...              time series on the ``frame`` / ``time`` timelines
    /log/...                text log entries
    /graph/<map>/...        node-link graphs
    /bars/..., /docs/...    bar charts and text documents
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pyarrow as pa

from pipeline.recording import part


def path(*parts: object) -> str:
    """An absolute entity path from raw parts (each escaped)."""
    return "/" + "/".join(part(p) for p in parts)


def xyz(table: pa.Table, names: Iterable[str] = ("x", "y", "z")) -> np.ndarray:
    """An (n, 3) float32 array of three columns (nulls become NaN)."""
    cols = [table.column(n).to_numpy(zero_copy_only=False).astype(np.float32) for n in names]
    return np.stack(cols, axis=1) if cols[0].size else np.zeros((0, 3), np.float32)


def col(table: pa.Table, name: str, dtype=None) -> np.ndarray:
    """A column as numpy (nulls -> NaN for floats)."""
    arr = table.column(name).to_numpy(zero_copy_only=False)
    return arr.astype(dtype) if dtype is not None else arr


def tables(ctx, stage: str, names: Iterable[str]) -> dict[str, pa.Table]:
    """The named tables of ``stage`` that exist (a missing optional table is skipped)."""
    out = {}
    for name in names:
        try:
            out[name] = ctx.table(stage, name)
        except (KeyError, FileNotFoundError):
            continue
    return out
