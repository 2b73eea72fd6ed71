"""What an export holds before a step is read: its episodes, their tasks and files, the inventory.

Everything here reads one row per segment or per pickup, never per frame into memory:
the per-frame passes are streamed group-bys over extract's ``states``. Episodes are
extract's living segments in segment order; a data file takes whole episodes until it
holds ``steps_per_file`` steps, so every job reads a bounded slice of the warehouse.
"""

from __future__ import annotations

import polars as pl

from .layout import FREE_PLAY, STEPS_PER_FILE, TASK_SEPARATOR

PLAYER = ["demo_id", "client"]


def episodes(states: pl.LazyFrame) -> pl.DataFrame:
    """One row per living segment of ``states`` (extract), in segment order.

    Columns: ``episode_index``, ``demo_id``, ``client``, ``map``, ``segment``, ``life``,
    ``break_reason``, ``first_frame``, ``last_frame``, ``start_time_s``, ``length``,
    ``dataset_from_index``, ``dataset_to_index``.
    """
    segs = (states.select(*PLAYER, "map", "segment", "frame", "time_s", "break_reason", "alive")
            .group_by("segment")
            .agg(pl.col("demo_id").first(), pl.col("client").first(), pl.col("map").first(),
                 pl.col("break_reason").drop_nulls().first(),
                 pl.col("frame").min().alias("first_frame"), pl.col("frame").max().alias("last_frame"),
                 pl.col("time_s").min().alias("start_time_s"), pl.len().cast(pl.Int64).alias("length"),
                 pl.col("alive").fill_null(False).all().alias("alive"))
            .collect(engine="streaming").sort("segment"))
    new_life = pl.col("break_reason").is_in(["start", "respawn"]).fill_null(False)
    live = (segs.with_columns(new_life.cast(pl.Int32).cum_sum().over(PLAYER).alias("life"))
            .filter(pl.col("alive")))
    to_index = pl.col("length").cum_sum()
    return live.select(
        pl.int_range(pl.len(), dtype=pl.Int64).alias("episode_index"), *PLAYER, "map", "segment",
        "life", "break_reason", "first_frame", "last_frame", "start_time_s", "length",
        (to_index - pl.col("length")).alias("dataset_from_index"), to_index.alias("dataset_to_index"))


def pickup_tasks(eps: pl.DataFrame, events: pl.LazyFrame) -> pl.DataFrame:
    """``episode_index``, ``task``: the items picked up in each episode, in order, joined by
    `` > `` (ingest ``events`` of kind ``pickup``), or ``free play`` if none."""
    picks = (events.filter((pl.col("kind") == "pickup") & pl.col("item").is_not_null()
                           & (pl.col("item") != "") & pl.col("client").is_not_null())
             .select(*PLAYER, "frame", "item").collect(engine="streaming")
             .cast({"client": eps.schema["client"], "frame": eps.schema["first_frame"]}))
    spans = eps.select(*PLAYER, "first_frame", "last_frame", "episode_index").sort("first_frame")
    # each pickup to the episode of its player that started last at or before it
    inside = (picks.sort("frame")
              .join_asof(spans, left_on="frame", right_on="first_frame", by=PLAYER,
                         strategy="backward", check_sortedness=False)  # (sorted: by frame)
              .filter(pl.col("frame") <= pl.col("last_frame")))
    seqs = (inside.sort("episode_index", "frame").group_by("episode_index", maintain_order=True)
            .agg(pl.col("item").str.join(TASK_SEPARATOR).alias("task")))
    return (eps.select("episode_index").join(seqs, on="episode_index", how="left")
            .with_columns(pl.col("task").fill_null(FREE_PLAY)).sort("episode_index"))


def task_table(tasks: pl.DataFrame) -> pl.DataFrame:
    """``task_index``, ``task``: ``free play`` first, then each task as episodes first show it."""
    order = pl.concat([pl.DataFrame({"task": [FREE_PLAY]}), tasks.select("task")])
    return (order.unique("task", keep="first", maintain_order=True)
            .with_row_index("task_index").cast({"task_index": pl.Int64}).select("task_index", "task"))


def inventory_items(states: pl.LazyFrame) -> tuple[str, ...]:
    """Every item some living frame holds, sorted: the components of the inventory vector."""
    held = (states.filter(pl.col("alive").fill_null(False)).select(pl.col("inventory").explode())
            .drop_nulls().unique().collect(engine="streaming"))
    return tuple(sorted(held.to_series().to_list()))


def files(eps: pl.DataFrame, steps_per_file: int = STEPS_PER_FILE) -> list[pl.DataFrame]:
    """The episodes of each data file, in order: whole episodes, a new file once the steps
    before an episode fill ``steps_per_file`` (one longer episode is a file alone)."""
    if not eps.height:
        return []
    bucket = (eps["dataset_from_index"] // steps_per_file).rle_id()
    return eps.with_columns(bucket.alias("_file")).partition_by("_file", maintain_order=True,
                                                                include_key=False)
