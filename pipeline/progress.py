"""Progress bars for long work; silent under ``CI=true`` or ``--quiet``."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


class _Bar:
    def __init__(self, progress=None, task=None) -> None:
        self._p, self._t = progress, task

    def advance(self, n: float) -> None:
        if self._p is not None:
            self._p.advance(self._t, n)


class Progress:
    def __init__(self, quiet: bool = False) -> None:
        ci = os.environ.get("CI", "").lower() in ("1", "true", "yes")
        self.enabled = not quiet and not ci and sys.stderr.isatty()

    @contextmanager
    def bytes(self, label: str, total: int) -> Iterator[_Bar]:
        if not self.enabled:
            yield _Bar()
            return
        from rich.progress import (BarColumn, DownloadColumn, Progress as RichProgress,
                                   TimeElapsedColumn, TransferSpeedColumn)

        cols = ("[bold]{task.description}", BarColumn(), DownloadColumn(), TransferSpeedColumn(),
                TimeElapsedColumn())
        with RichProgress(*cols, transient=True) as p:
            yield _Bar(p, p.add_task(label, total=total))

    @contextmanager
    def task(self, label: str) -> Iterator[None]:
        if not self.enabled:
            yield
            return
        from rich.console import Console

        with Console(stderr=True).status(label):
            yield
