"""The stages of the pipeline, in order. Each module defines ``STAGE``."""

from __future__ import annotations

from pipeline.stage import Stage

from . import cluster, evaluate, extract, graph, ingest, model

STAGES: tuple[Stage, ...] = (
    ingest.STAGE,
    extract.STAGE,
    cluster.STAGE,
    graph.STAGE,
    model.STAGE,
    evaluate.STAGE,
)

__all__ = ["STAGES"]
