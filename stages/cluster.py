"""Placeholder for the `cluster` stage (being written)."""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.stage import Stage


@dataclass(frozen=True)
class Params:
    pass


def run(ctx, params):
    raise NotImplementedError("cluster stage is not written yet")


STAGE = Stage(name="cluster", version="0", params=Params, outputs={}, upstream=("extract",), run=run)
