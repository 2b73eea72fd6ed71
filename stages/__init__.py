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


#: the embedded corpus: 10 synthetic matches and, as in the 2004 paper's Table 1, 20 pickup
#: tasks each demonstrated 4 times from different spawns (``pipeline synth --tasks``)
EMBEDDED = {"demos": 10, "tasks": 20, "repeats": 4}


def default_corpus(folder):
    """The embedded corpus (``EMBEDDED``): synthetic demos written once into ``folder``, and
    again when ``EMBEDDED`` changes (a folder written for another one is emptied first)."""
    import json
    from pathlib import Path

    from .synth.corpus import write_corpus

    folder = Path(folder)
    done = folder / ".complete"
    spec = json.dumps(EMBEDDED, sort_keys=True) + "\n"
    if not done.exists() or done.read_text() != spec:
        folder.mkdir(parents=True, exist_ok=True)
        for old in [*folder.glob("*.dm2"), *folder.glob("*.mvd2"), *folder.glob("*.gz")]:
            old.unlink()
        write_corpus(folder, **EMBEDDED)
        done.write_text(spec)
    return folder
