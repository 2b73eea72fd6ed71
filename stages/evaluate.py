"""Placeholder for the `evaluate` stage (being written)."""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.stage import Stage


@dataclass(frozen=True)
class Params:
    pass


def run(ctx, params):
    raise NotImplementedError("evaluate stage is not written yet")


STAGE = Stage(name="evaluate", version="0", params=Params, outputs={}, upstream=("model",), run=run)
