"""Errors the CLI turns into one line of text (no traceback)."""


class PipelineError(Exception):
    """A user-facing error: bad stage, parameter, corpus or warehouse state."""
