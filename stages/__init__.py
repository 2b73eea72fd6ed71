"""The stages of the pipeline, in order. Each module defines ``STAGE``."""

from __future__ import annotations

from dataclasses import replace

from pipeline.stage import Stage, lazy

from . import cluster, evaluate, extract, graph, ingest, model

# Each stage's recording lives apart from its computation (stages/views/), bound here
# lazily, so that deciding what to run never imports rerun.
STAGES: tuple[Stage, ...] = tuple(
    replace(m.STAGE, log=lazy(f"stages.views.{m.STAGE.name}", "log"))
    for m in (ingest, extract, cluster, graph, model, evaluate)
)

__all__ = ["STAGES", "default_corpus", "write_corpus"]


def write_corpus(*args, **kwargs):
    """``pipeline synth``: write a synthetic corpus (see ``stages.synth.corpus.write_corpus``)."""
    from .synth.corpus import write_corpus as write

    return write(*args, **kwargs)


def default_corpus(folder):
    """The embedded corpus: synthetic demos written once into ``folder``."""
    from pathlib import Path

    folder = Path(folder)
    done = folder / ".complete"
    if not done.exists():
        folder.mkdir(parents=True, exist_ok=True)
        write_corpus(folder)
        done.write_text("ok\n")
    return folder
