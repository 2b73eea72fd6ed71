"""Reading demos; ``expand_entities`` rebuilds every entity row from the changes table."""

from .entities import count_entities, entities_at, expand_entities

__all__ = ["count_entities", "entities_at", "expand_entities"]
