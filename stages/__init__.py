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


def default_corpus(folder):
    """The embedded corpus: synthetic demos written once into ``folder``."""
    from pathlib import Path

    from .demo.synth import write_corpus

    folder = Path(folder)
    done = folder / ".complete"
    if not done.exists():
        folder.mkdir(parents=True, exist_ok=True)
        write_corpus(folder)
        done.write_text("ok\n")
    return folder
