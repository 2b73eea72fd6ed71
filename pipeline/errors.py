"""Errors the CLI turns into one line of text (no traceback)."""

from __future__ import annotations

import errno

_NO_SPACE = (errno.ENOSPC, errno.EDQUOT)


class PipelineError(Exception):
    """A user-facing error: bad stage, parameter, corpus or warehouse state."""


class DiskFull(PipelineError):
    """The warehouse's device filled up while a stage wrote (what it had half-written is
    gone; what it finished, a version or an item, is kept and reused by the next run)."""

    def __init__(self, stage: str, path: object) -> None:
        super().__init__(f"{stage}: no space left on the device writing {path}; "
                         "free some and run again (finished work is kept)")


def no_space(exc: BaseException) -> bool:
    """Whether ``exc`` says the device (or a quota) is full, also as pyarrow words it."""
    return isinstance(exc, OSError) and (exc.errno in _NO_SPACE
                                         or "No space left on device" in str(exc))
