"""``ingest``: each demo file -> demos, frames, entities, events, configstrings, errors.

``entities`` holds changes (an entity's row where it appears, changes or leaves), not a
row per entity per frame: most of those repeat an item standing still.

An item stage: the framework calls ``run_item`` once per corpus file, caches
the result by the file's content hash (``item.sha256``, which is also the
``demo_id``), so a renamed or duplicated file is not parsed again. A bad file
never stops the run: it yields an ``errors`` row and ``demos.status``
``partial`` or ``error`` (see ``stages/demo/reader.py``).

Cost: linear in the corpus bytes (one compiled pass per demo, items in
parallel through ``ctx.map``); memory is one demo's tables per worker. A rerun
hashes the files and parses only new ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl
import pyarrow as pa

from pipeline.stage import Item, Stage
from schemas.ingest import TABLES


@dataclass(frozen=True)
class Params:
    """``max_inflated_mb``: cap on the inflated size of a gzip demo (a bomb stops there)."""

    max_inflated_mb: int = 512


def run_item(item: Item, params: Params) -> dict[str, pa.Table]:
    """Decode one demo file into the six ingest tables (never raises on bad input)."""
    from stages.demo.reader import read_demo  # (here: deciding what to run needs no decoder)

    return read_demo(item.path, max_inflated_bytes=params.max_inflated_mb * 1024 * 1024,
                     demo_id=item.sha256, dictionary=True)


def summarize(ctx, params: Params) -> None:
    """One warning per demo that did not decode cleanly (file, byte offset, what), so a
    corpus run says what failed while its exit status stays 0."""
    demos = pl.from_arrow(ctx.table("ingest", "demos", columns=["demo_id", "status", "invalid_frames"]))
    errors = pl.from_arrow(ctx.table("ingest", "errors", columns=["demo_id", "path", "offset", "message"]))
    bad = demos.filter(pl.col("status") != "ok").join(errors, on="demo_id", how="left")
    first = bad.group_by("demo_id", maintain_order=True).first()
    for row in first.head(MAX_LISTED).iter_rows(named=True):
        ctx.warn(f"{row['path']}: {row['status']} at byte {row['offset']}: {row['message']}")
    if first.height > MAX_LISTED:
        ctx.warn(f"... and {first.height - MAX_LISTED} more demos not ok (see the errors table)")
    invalid = int(demos["invalid_frames"].sum() or 0)
    if first.height or invalid:
        ctx.warn(f"{demos.height - first.height} of {demos.height} demos ok; "
                 f"{invalid} frames marked invalid (missing delta base)")


MAX_LISTED = 10

STAGE = Stage(
    name="ingest",
    version="6",  # 6: entities as changes (a row where an entity appears, changes or leaves,
    #              ``removed``; ``stages.demo.expand_entities`` rebuilds every row); 5: columns the decoders always fill are declared non-null (written as
    #              required parquet columns: no definition levels to encode); 4: sound names
    #              and muzzle-flash clients as of the message (fast path)
    params=Params,
    outputs=TABLES,
    run_item=run_item,
    summarize=summarize,
    corpus_patterns=("*.dm2", "*.dm2.gz", "*.mvd2", "*.mvd2.gz"),
    view_reads=("world",),  # the recording draws the map under the paths
    doc=__doc__.splitlines()[0],
)
