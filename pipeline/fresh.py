"""The versions a reader outside a run may trust: what a run would produce now, already complete.

A command that reads a warehouse without running stages (an export, a report) must not
read a version that a run with the current code, parameters and corpus would replace:
``fresh_folders`` plans the stages it reads, as ``status`` does, and refuses with the
first stale stage and why. It writes nothing into the warehouse (not even the hash
cache), so it also reads warehouses it may not write to.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from .errors import PipelineError
from .runner import Runner, read_state
from .versions import complete_version


def fresh_folders(runner: Runner, stages: Sequence[str]) -> dict[str, Path]:
    """Version folder of each of ``stages`` and their upstream, upstream first.

    Raises ``PipelineError`` when the warehouse does not exist, no corpus is known
    (none given and no run recorded one), or a stage is missing or stale; the message
    names the stage, why, and the command that brings it up to date.
    """
    wh = runner.wh
    if not wh.root.is_dir():
        raise PipelineError(f"no warehouse at {wh.root}")
    corpus = runner.opts.corpus
    if corpus is None:
        last = read_state(wh).get("corpus")
        if not last:
            raise PipelineError(f"warehouse {wh.root} records no run: pass --corpus, or run "
                                f"`pipeline run` first")
        corpus = Path(last)
    planned = runner.planned(list(stages), corpus.expanduser())
    out: dict[str, Path] = {}
    for name, p in planned.items():
        m, why = complete_version(wh, p, runner.hashes)
        if m is None:
            state = "missing" if why == "never run" else f"stale ({why})"
            raise PipelineError(f"stage {name} is {state} in {wh.root}: run `pipeline run {name}` "
                                f"first")
        out[name] = wh.version_dir(name, p.version)
    return out
