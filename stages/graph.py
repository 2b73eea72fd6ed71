"""Placeholder for the `graph` stage (being written)."""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.stage import Stage


@dataclass(frozen=True)
class Params:
    pass


def run(ctx, params):
    raise NotImplementedError("graph stage is not written yet")


STAGE = Stage(name="graph", version="0", params=Params, outputs={}, upstream=("cluster",), run=run)
