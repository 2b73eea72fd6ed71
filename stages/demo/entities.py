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
    frames: not only the valid ones) and those of ``changes``. Given fewer frames, the
    rows at those it is given (and at the changes' own) are still exact.

    Returns the rows of the old every-row table: the columns of ``changes`` but
    ``removed``, ordered by ``demo_id``, ``frame``, ``number`` (``demo_id`` as text);
    lazy if ``changes`` is.

    Examples
    --------
    >>> every = expand_entities(pl.read_parquet("ingest/latest/entities"),
    ...                         pl.read_parquet("ingest/latest/frames", columns=_KEY))  # doctest: +SKIP
    """
    ch, seq = _frames(changes, frames)
    out = (_spans(ch, seq)
           .with_columns(k=pl.int_ranges("k", "until"))
           .explode("k")
           .drop("frame", "n", "until", "removed")
           .join(seq.select("demo_id", "k", "frame"), on=["demo_id", "k"])
           .sort("demo_id", "frame", "number")
           .select([c for c in changes.lazy().collect_schema().names() if c != "removed"]))
    return out if isinstance(changes, pl.LazyFrame) else out.collect()


def count_entities(changes: pl.DataFrame, frames: pl.DataFrame) -> pl.DataFrame:
    """Rows per demo (``demo_id``, ``rows``) that ``expand_entities`` would make, without
    making them."""
    ch, seq = _frames(changes, frames)
    return (_spans(ch, seq).group_by("demo_id")
            .agg(rows=(pl.col("until") - pl.col("k")).sum()).collect())


def _frames(changes, frames) -> tuple[pl.LazyFrame, pl.LazyFrame]:
    """The changes with ``demo_id`` as text, and each demo's frames: ``k`` its position
    among them, ``n`` how many."""
    ch = changes.lazy().with_columns(pl.col("demo_id").cast(pl.String))
    seq = (pl.concat([frames.lazy().select(pl.col("demo_id").cast(pl.String), "frame"),
                      ch.select(_KEY)])
           .unique().sort(_KEY)
           .with_columns(k=pl.int_range(pl.len(), dtype=pl.Int64).over("demo_id"),
                         n=pl.len().over("demo_id").cast(pl.Int64)))
    return ch, seq


def _spans(ch: pl.LazyFrame, seq: pl.LazyFrame) -> pl.LazyFrame:
    """The rows that are not ``removed``, each with the frames it holds in: positions
    ``k`` .. ``until`` - 1."""
    return (ch.join(seq, on=_KEY).sort("demo_id", "number", "k")
            .with_columns(until=pl.col("k").shift(-1).over("demo_id", "number").fill_null(pl.col("n")))
            .filter(~pl.col("removed")))
