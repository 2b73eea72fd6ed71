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
    expanding every frame when few are wanted (a recording's thinned frames).

    Per demo, one bisection of every (entity, frame) asked into the changes sorted by
    entity and frame (a polars ``join_asof`` by a text key cost 5x as much: the recording's
    largest part)."""
    ch = changes.with_columns(pl.col("demo_id").cast(pl.String))
    cols = [c for c in changes.columns if c != "removed"]
    at = frames.select(pl.col("demo_id").cast(pl.String), pl.col("frame").cast(ch["frame"].dtype))
    asked = {k[0]: part["frame"].to_numpy() for k, part in at.partition_by("demo_id", as_dict=True).items()}
    out = [ch.clear().select(cols)]
    for (demo,), mine in sorted(ch.partition_by("demo_id", as_dict=True).items()):
        if demo in asked:
            out.append(_rows_at(mine, np.unique(asked[demo]), cols))
    return pl.concat(out)


def _rows_at(ch: pl.DataFrame, want: np.ndarray, cols: list[str]) -> pl.DataFrame:
    """One demo's rows (``ch``: its changes) at the frames ``want`` (ascending, distinct),
    by frame, then number."""
    rows, grid_frame = rows_at(ch["frame"].to_numpy(), ch["number"].to_numpy(),
                               ch["removed"].to_numpy(), want)
    return ch.select(cols)[rows].with_columns(pl.Series("frame", grid_frame).cast(ch["frame"].dtype))


def rows_at(frame: np.ndarray, number: np.ndarray, removed: np.ndarray,
            want: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``entities_at`` of one demo in numpy: of its changes (columns ``frame``, ``number``,
    ``removed``), the row held by each entity at each frame of ``want`` (ascending,
    distinct), unless it says ``removed``; (rows, the frame each is at), by frame, then
    number."""
    frame, number = frame.astype(np.int64), number.astype(np.int64)
    order = np.lexsort((frame, number))
    frame, number = frame[order], number[order]
    numbers = np.unique(number)
    want = want.astype(np.int64)
    lo = min(int(frame.min()), int(want.min())) if len(want) and len(frame) else 0
    span = max(int(frame.max()) if len(frame) else 0, int(want.max()) if len(want) else 0) - lo + 2
    keys = number * span + (frame - lo)  # (entity, frame), ascending
    grid_frame = np.repeat(want, len(numbers))
    grid_number = np.tile(numbers, len(want))
    idx = np.searchsorted(keys, grid_number * span + (grid_frame - lo), side="right") - 1
    ok = idx >= 0
    ok[ok] = number[idx[ok]] == grid_number[ok]
    ok[ok] = ~removed[order[idx[ok]]]
    return order[idx[ok]], grid_frame[ok]


def held_count(frame: np.ndarray, number: np.ndarray, removed: np.ndarray,
               frames: np.ndarray) -> int:
    """Rows ``expand_entities`` makes of one demo's changes (columns ``frame``, ``number``,
    ``removed``), ``frames`` the demo's frames: each row's frames until its entity's next
    row, counted by bisection."""
    if not len(frame):
        return 0
    order = np.lexsort((frame, number))
    frame, number = frame[order], number[order]
    seq = np.union1d(frames, frame)
    until = np.append(frame[1:], seq[-1] + 1)
    until[np.append(number[1:] != number[:-1], True)] = seq[-1] + 1  # an entity's last row
    held = np.searchsorted(seq, until) - np.searchsorted(seq, frame)
    return int(held[~removed[order]].sum())


def count_entities(changes: pl.DataFrame, frames: pl.DataFrame) -> pl.DataFrame:
    """Rows per demo (``demo_id``, ``rows``) that ``expand_entities`` would make, without
    making them: each row's frames until its entity's next row, counted by bisection."""
    ids = changes["demo_id"].cast(pl.String).unique(maintain_order=True).to_list()
    by_demo = changes.with_columns(pl.col("demo_id").cast(pl.String)).partition_by("demo_id", as_dict=True)
    fr = frames.with_columns(pl.col("demo_id").cast(pl.String)).partition_by("demo_id", as_dict=True)
    rows = []
    for demo in ids:
        ch, mine = by_demo[(demo,)], fr.get((demo,))
        rows.append(held_count(ch["frame"].to_numpy(), ch["number"].to_numpy(), ch["removed"].to_numpy(),
                               mine["frame"].to_numpy() if mine is not None else np.zeros(0, np.int64)))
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
