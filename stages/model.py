"""Placeholder for the `model` stage (being written)."""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.stage import Stage


@dataclass(frozen=True)
class Params:
    pass


def run(ctx, params):
    raise NotImplementedError("model stage is not written yet")


STAGE = Stage(name="model", version="0", params=Params, outputs={}, upstream=("graph",), run=run)
