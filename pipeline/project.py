"""The project the framework runs: its stages, its embedded corpus and its own commands.

The framework names no project. A project declares one object in its ``pyproject.toml``::

    [project.entry-points."pipeline.project"]
    myproject = "mypackage"            # or "mypackage.module:object"

The object (a module will do) has ``STAGES``, a tuple of ``Stage`` in order, and may have
``default_corpus(folder) -> folder`` (the corpus of ``pipeline run --embedded``) and
``add_commands(app)`` (adds its own typer commands, and may set the help text).

``PIPELINE_PROJECT=module:object`` overrides the declaration: tests use it to run a toy project.
A source checkout on ``PYTHONPATH`` whose installed metadata predates its entry point is read
from the ``pyproject.toml`` beside this package, so a stale install does not hide the project.
"""

from __future__ import annotations

import functools
import os
import tomllib
from collections.abc import Callable
from importlib.metadata import EntryPoint, entry_points
from pathlib import Path
from typing import Any, Protocol

from .errors import PipelineError
from .stage import Stage

GROUP = "pipeline.project"
ENV = "PIPELINE_PROJECT"
SOURCE_PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"


class Project(Protocol):
    """What the framework reads from a project; only ``STAGES`` is required."""

    STAGES: tuple[Stage, ...]
    default_corpus: Callable[[Path], Path]

    def add_commands(self, app: Any) -> None: ...


def declared(pyproject: Path = SOURCE_PYPROJECT) -> str | None:
    """The ``module:object`` of the project: the environment, else the entry point, else the source."""
    if os.environ.get(ENV):
        return os.environ[ENV]
    found = {ep.value for ep in entry_points(group=GROUP)}
    if not found and pyproject.is_file():
        table = tomllib.loads(pyproject.read_text()).get("project", {}).get("entry-points", {})
        found = set(table.get(GROUP, {}).values())
    if len(found) > 1:
        raise PipelineError(f"several projects declare {GROUP!r} ({', '.join(sorted(found))}): "
                            f"choose one with {ENV}=module:object")
    return found.pop() if found else None


def load_project(spec: str | None = None) -> Project:
    """Import the project ``spec`` names (default: the declared one); PipelineError if none is."""
    spec = spec or declared()
    if spec is None:
        raise PipelineError(f"no project: install one that declares a {GROUP!r} entry point, "
                            f"or set {ENV}=module:object")
    return _load(spec)


@functools.cache
def _load(spec: str) -> Project:
    project = EntryPoint(name="project", value=spec, group=GROUP).load()
    if not isinstance(getattr(project, "STAGES", None), tuple):
        raise PipelineError(f"project {spec!r}: has no STAGES tuple")
    return project
