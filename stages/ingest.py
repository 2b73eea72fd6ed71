"""``ingest``: each demo file -> demos, frames, entities, events, configstrings, errors.

An item stage: the framework calls ``run_item`` once per corpus file, caches
the result by the file's content hash (``item.sha256``, which is also the
``demo_id``), so a renamed or duplicated file is not parsed again. A bad file
never stops the run: it yields an ``errors`` row and ``demos.status``
``partial`` or ``error`` (see ``stages/demo/reader.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import pyarrow as pa

from pipeline.stage import Item, Stage
from schemas.ingest import TABLES
from stages.demo.reader import read_demo


@dataclass(frozen=True)
class Params:
    """``max_inflated_mb``: cap on the inflated size of a gzip demo (a bomb stops there)."""

    max_inflated_mb: int = 512


def run_item(item: Item, params: Params) -> dict[str, pa.Table]:
    """Decode one demo file into the six ingest tables (never raises on bad input)."""
    return read_demo(item.path, max_inflated_bytes=params.max_inflated_mb * 1024 * 1024,
                     demo_id=item.sha256)


STAGE = Stage(
    name="ingest",
    version="2",
    params=Params,
    outputs=TABLES,
    run_item=run_item,
    corpus_patterns=("*.dm2", "*.dm2.gz", "*.mvd2", "*.mvd2.gz"),
    doc=__doc__.splitlines()[0],
)
