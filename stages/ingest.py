"""Placeholder for the `ingest` stage (being written)."""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.stage import Item, Stage
from schemas.ingest import TABLES


@dataclass(frozen=True)
class Params:
    max_inflated_mb: int = 512


def run_item(item: Item, params: Params):
    raise NotImplementedError("ingest stage is not written yet")


STAGE = Stage(name="ingest", version="0", params=Params, outputs=TABLES, run_item=run_item,
              corpus_patterns=("*.dm2", "*.dm2.gz", "*.mvd2", "*.mvd2.gz"))
