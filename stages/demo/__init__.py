"""Reading demos; ``expand_entities`` rebuilds every entity row from the changes table."""

from .entities import expand_entities

__all__ = ["expand_entities"]
