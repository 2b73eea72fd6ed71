"""Placeholder for the `extract` stage (being written)."""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.stage import Stage


@dataclass(frozen=True)
class Params:
    pass


def run(ctx, params):
    raise NotImplementedError("extract stage is not written yet")


STAGE = Stage(name="extract", version="0", params=Params, outputs={}, upstream=("ingest",), run=run)
