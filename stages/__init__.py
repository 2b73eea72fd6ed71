"""The stages of the pipeline, in order. Each module defines ``STAGE``.

``arena`` is opt-in (``Stage.default = False``): it plays the models in a real
server, so it runs only when named (``pipeline run arena --maps DIR``).
"""

from __future__ import annotations

from dataclasses import replace

from pipeline.stage import Stage, lazy

from . import arena, cluster, evaluate, extract, graph, ingest, model, world

# Each stage's recording lives apart from its computation (stages/views/), bound here
# lazily, so that deciding what to run never imports rerun.
STAGES: tuple[Stage, ...] = tuple(
    replace(m.STAGE, log=lazy(f"stages.views.{m.STAGE.name}", "log"))
    for m in (ingest, world, extract, cluster, graph, model, evaluate, arena)
)

__all__ = ["STAGES", "add_commands", "default_corpus"]


def add_commands(app) -> None:
    """The framework's hook (``pipeline.project``): add ``pipeline synth`` and ``pipeline play``."""
    from .commands import add_commands as add

    add(app)


def default_corpus(folder):
    """The embedded corpus: synthetic demos written once into ``folder``."""
    from pathlib import Path

    from .synth.corpus import write_corpus

    folder = Path(folder)
    done = folder / ".complete"
    if not done.exists():
        folder.mkdir(parents=True, exist_ok=True)
        write_corpus(folder)
        done.write_text("ok\n")
    return folder
