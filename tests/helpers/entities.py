"""The every-row entities of one demo's tables, as tests written against it read them."""

from __future__ import annotations

import polars as pl

from stages.demo import expand_entities


def every_row(tables: dict) -> pl.DataFrame:
    """``expand_entities`` of a demo's ``entities`` and ``frames`` (Arrow or polars tables)."""
    def df(t):
        return t if isinstance(t, pl.DataFrame) else pl.from_arrow(t)
    return expand_entities(df(tables["entities"]), df(tables["frames"]))
