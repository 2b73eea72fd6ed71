"""``expand_entities``: the ``entities`` table of changes -> one row per entity per frame."""

from __future__ import annotations

import numpy as np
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


def entities_at(changes: pl.DataFrame, frames: pl.DataFrame) -> pl.DataFrame:
    """The rows ``expand_entities`` makes at ``frames`` (``demo_id``, ``frame``) only: each
    entity's last row at or before each frame, unless it says ``removed``. Cheaper than
    expanding every frame when few are wanted (a recording's thinned frames)."""
    ch = changes.with_columns(pl.col("demo_id").cast(pl.String)).sort("frame")
    at = frames.select(pl.col("demo_id").cast(pl.String), pl.col("frame").cast(ch["frame"].dtype))
    grid = at.unique().join(ch.select("demo_id", "number").unique(), on="demo_id").sort("frame")
    rows = grid.join_asof(ch, on="frame", by=["demo_id", "number"], strategy="backward",
                          suffix="_row", check_sortedness=False)  # (both sorted by frame)
    return (rows.filter(pl.col("removed").not_(), pl.col("removed").is_not_null())
            .select([c for c in changes.columns if c != "removed"])
            .sort("demo_id", "frame", "number"))


def count_entities(changes: pl.DataFrame, frames: pl.DataFrame) -> pl.DataFrame:
    """Rows per demo (``demo_id``, ``rows``) that ``expand_entities`` would make, without
    making them: each row's frames until its entity's next row, counted by bisection."""
    ids = changes["demo_id"].cast(pl.String).unique(maintain_order=True).to_list()
    by_demo = changes.with_columns(pl.col("demo_id").cast(pl.String)).partition_by("demo_id", as_dict=True)
    fr = frames.with_columns(pl.col("demo_id").cast(pl.String)).partition_by("demo_id", as_dict=True)
    rows = []
    for demo in ids:
        ch = by_demo[(demo,)].sort("number", "frame")
        mine = fr.get((demo,))
        seq = np.union1d(mine["frame"].to_numpy() if mine is not None else [], ch["frame"].to_numpy())
        number, frame = ch["number"].to_numpy(), ch["frame"].to_numpy()
        until = np.append(frame[1:], seq[-1] + 1)
        until[np.append(number[1:] != number[:-1], True)] = seq[-1] + 1  # an entity's last row
        held = np.searchsorted(seq, until) - np.searchsorted(seq, frame)
        rows.append(int(held[~ch["removed"].to_numpy()].sum()))
    return pl.DataFrame({"demo_id": ids, "rows": rows}, schema={"demo_id": pl.String, "rows": pl.Int64})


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
