"""The stages of the pipeline, in order. Each module defines ``STAGE``."""

from __future__ import annotations

from dataclasses import replace

from pipeline.stage import Stage

from . import cluster, evaluate, extract, graph, ingest, model
from .views import cluster as cluster_view
from .views import evaluate as evaluate_view
from .views import extract as extract_view
from .views import graph as graph_view
from .views import ingest as ingest_view
from .views import model as model_view

# Each stage's recording lives apart from its computation (stages/views/), bound here.
STAGES: tuple[Stage, ...] = (
    replace(ingest.STAGE, log=ingest_view.log),
    replace(extract.STAGE, log=extract_view.log),
    replace(cluster.STAGE, log=cluster_view.log),
    replace(graph.STAGE, log=graph_view.log),
    replace(model.STAGE, log=model_view.log),
    replace(evaluate.STAGE, log=evaluate_view.log),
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
