"""Arrow schemas of every table the pipeline writes, one module per stage.

Units live in field metadata (``unit``); the framework enforces these schemas
when it writes a table (``pipeline.schema.conform``).
"""

from pipeline.schema import f

__all__ = ["f"]
