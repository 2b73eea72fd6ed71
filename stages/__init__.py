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

__all__ = ["STAGES", "default_corpus", "play", "write_corpus"]


def write_corpus(*args, **kwargs):
    """``pipeline synth``: write a synthetic corpus (see ``stages.synth.corpus.write_corpus``)."""
    from .synth.corpus import write_corpus as write

    return write(*args, **kwargs)


def play(model_dir, host: str, port: int, *, name: str, seconds: float, record, motion: str,
         note=lambda msg: None) -> dict:
    """``pipeline play``: one bot driven by a model on a server; ValueError on any failure."""
    from .client.bot import BotParams
    from .client.connection import ClientError
    from .client.knowledge import beside_model
    from .client.play import play_session

    try:
        knowledge = beside_model(model_dir)
        bot = BotParams(motion=motion)
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{model_dir}: not a model folder ({exc})") from None
    for msg in knowledge.notes:
        note(msg)
    try:
        return play_session(knowledge, host, port, name=name, seconds=seconds, record=record,
                            bot_params=bot)
    except ClientError as exc:
        raise ValueError(str(exc)) from None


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
