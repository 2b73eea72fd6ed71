"""``expand_entities``: the ``entities`` table of changes -> one row per entity per frame."""

from __future__ import annotations

import polars as pl

_KEY = ["demo_id", "frame"]


def expand_entities(changes: pl.DataFrame | pl.LazyFrame,
                    frames: pl.DataFrame | pl.LazyFrame) -> pl.DataFrame | pl.LazyFrame:
    """Every entity in every frame, rebuilt from the ``entities`` changes.

    An entity's row holds from its frame until its next row (its next change, or the
    ``removed`` row where it leaves), in every frame of the demo between: those of
    ``frames`` (the ``frames`` table, or its ``demo_id`` and ``frame``, all of a demo's
    frames: not only the valid ones) and those of ``changes``.

    Returns the rows of the old every-row table: the columns of ``changes`` but
    ``removed``, ordered by ``demo_id``, ``frame``, ``number`` (``demo_id`` as text);
    lazy if ``changes`` is.

    Examples
    --------
    >>> every = expand_entities(pl.read_parquet("ingest/latest/entities"),
    ...                         pl.read_parquet("ingest/latest/frames", columns=_KEY))  # doctest: +SKIP
    """
    ch = changes.lazy().with_columns(pl.col("demo_id").cast(pl.String))
    seq = (pl.concat([frames.lazy().select(pl.col("demo_id").cast(pl.String), "frame"),
                      ch.select(_KEY)])
           .unique().sort(_KEY)
           .with_columns(k=pl.int_range(pl.len(), dtype=pl.Int64).over("demo_id"),
                         n=pl.len().over("demo_id").cast(pl.Int64)))
    out = (ch.join(seq, on=_KEY).sort("demo_id", "number", "k")
           .with_columns(until=pl.col("k").shift(-1).over("demo_id", "number").fill_null(pl.col("n")))
           .filter(~pl.col("removed"))
           .with_columns(k=pl.int_ranges("k", "until"))
           .explode("k")
           .drop("frame", "n", "until", "removed")
           .join(seq.select("demo_id", "k", "frame"), on=["demo_id", "k"])
           .sort("demo_id", "frame", "number")
           .select([c for c in changes.lazy().collect_schema().names() if c != "removed"]))
    return out if isinstance(changes, pl.LazyFrame) else out.collect()
