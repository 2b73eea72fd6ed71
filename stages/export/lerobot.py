"""The LeRobot v3.0 layout (``stages.export.layout``): what each file holds and how it is written.

Rerun's importer and LeRobot's reader each read a few things exactly: ``info.json`` with
integer ``fps``, ``features`` of LeRobot dtypes and the ``data_path`` template; episode
rows with int64 ``episode_index``, ``data/chunk_index``, ``data/file_index``; a data file
whose episodes lie in one run of rows each, ``frame_index`` int64, vectors as fixed-size
lists (their ``names`` label the plotted series); tasks as pandas writes a frame
indexed by the task text. There is no video: no feature has dtype ``video``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.schema import conform
from schemas.export import EPISODES, LEROBOT_EPISODE_FILES, LEROBOT_TASKS

from .layout import (CHUNKS_SIZE, CODEBASE_VERSION, DATA_FILES_SIZE_MB, DATA_PATH, EPISODES_PATH,
                     FPS, INFO_PATH, README, ROBOT_TYPE, STATS_PATH, TASKS_PATH,
                     VIDEO_FILES_SIZE_MB, chunk_file)
from .steps import ACTION_NAMES

PARQUET = {"compression": "zstd"}  # files meant to travel (the Hub): small over fast
#: a data file's dictionaries and statistics only where they pay: the ids rows are looked up
#: by (a float vector's dictionary is never used and costs a third of the write)
DATA_PARQUET = {**PARQUET, "use_dictionary": ["episode_index", "task_index"],
                "write_statistics": ["episode_index", "index"]}
_SCALAR = {"shape": [1], "names": None}


def features(state_names: Sequence[str]) -> dict[str, dict]:
    """``info.json``'s ``features``: the vectors with a name per component, then the indices."""
    return {
        "observation.state": {"dtype": "float32", "shape": [len(state_names)],
                              "names": list(state_names)},
        "action": {"dtype": "float32", "shape": [len(ACTION_NAMES)], "names": list(ACTION_NAMES)},
        "action.primitive": {"dtype": "int64", **_SCALAR},
        "timestamp": {"dtype": "float32", **_SCALAR},
        "frame_index": {"dtype": "int64", **_SCALAR},
        "episode_index": {"dtype": "int64", **_SCALAR},
        "index": {"dtype": "int64", **_SCALAR},
        "task_index": {"dtype": "int64", **_SCALAR},
    }


def info(feats: dict[str, dict], episodes: int, frames: int, tasks: int) -> dict:
    """``meta/info.json``."""
    return {"codebase_version": CODEBASE_VERSION, "robot_type": ROBOT_TYPE,
            "total_episodes": episodes, "total_frames": frames, "total_tasks": tasks,
            "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": DATA_FILES_SIZE_MB,
            "video_files_size_in_mb": VIDEO_FILES_SIZE_MB, "fps": FPS,
            "splits": {"train": f"0:{episodes}"}, "data_path": DATA_PATH, "video_path": None,
            "features": feats}


def write_data(out: Path, file_number: int, table: pa.Table) -> None:
    """A data file: one row group per file keeps Rerun's single read of it one batch run."""
    path = out / chunk_file(DATA_PATH, file_number)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, row_group_size=max(1, table.num_rows), **DATA_PARQUET)


def episode_rows(eps: pl.DataFrame, file_number: int) -> pa.Table:
    """The ``meta/episodes`` rows of one data file's episodes (their rows sit in the same
    numbered file of ``meta/episodes``), LeRobot's columns first, then ours."""
    chunk, index = divmod(file_number, CHUNKS_SIZE)
    ours = [fld for fld in EPISODES if fld.name not in LEROBOT_EPISODE_FILES.names]
    schema = pa.schema([*LEROBOT_EPISODE_FILES, *ours])
    df = eps.with_columns(pl.concat_list("task").alias("tasks"),
                          pl.lit(chunk, pl.Int64).alias("data/chunk_index"),
                          pl.lit(index, pl.Int64).alias("data/file_index"),
                          pl.lit(chunk, pl.Int64).alias("meta/episodes/chunk_index"),
                          pl.lit(index, pl.Int64).alias("meta/episodes/file_index"))
    return conform(df.select(schema.names).to_arrow(), schema, "export.meta.episodes")


def write_episodes(out: Path, file_number: int, rows: pa.Table) -> None:
    path = out / chunk_file(EPISODES_PATH, file_number)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(rows, path, **PARQUET)


def write_tasks(out: Path, tasks: pl.DataFrame) -> None:
    """``meta/tasks.parquet`` as pandas writes ``DataFrame({"task_index": ...}, index=tasks)``."""
    table = tasks.select("task_index", pl.col("task").alias("__index_level_0__")).to_arrow()
    table = conform(table, LEROBOT_TASKS, "export.meta.tasks")
    pandas = {"index_columns": ["__index_level_0__"],
              "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode",
                                  "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
              "columns": [{"name": "task_index", "field_name": "task_index",
                           "pandas_type": "int64", "numpy_type": "int64", "metadata": None},
                          {"name": None, "field_name": "__index_level_0__",
                           "pandas_type": "unicode", "numpy_type": "object", "metadata": None}],
              "creator": {"library": "q2imitate"}, "pandas_version": "2.2.0"}
    table = table.replace_schema_metadata({b"pandas": json.dumps(pandas).encode()})
    path = out / TASKS_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, **PARQUET)


def write_meta(out: Path, info_dict: dict, stats: dict) -> None:
    """``stats.json``, the README, then ``info.json``: the file a reader opens first, last."""
    (out / STATS_PATH).write_text(json.dumps(stats, indent=1))
    (out / README).write_text(readme(info_dict))
    (out / INFO_PATH).write_text(json.dumps(info_dict, indent=1))


def readme(info_dict: dict) -> str:
    names = info_dict["features"]["observation.state"]["names"]
    return (f"# Quake II demonstrations (LeRobot {CODEBASE_VERSION})\n\n"
            f"Written by q2imitate's `pipeline export --format lerobot`: "
            f"{info_dict['total_episodes']:,} episodes, {info_dict['total_frames']:,} steps at "
            f"{FPS} fps, {info_dict['total_tasks']:,} tasks.\n\n"
            "An episode is one player's life in one demo (cut at teleports and frame gaps); a "
            "task is the items picked up in it, in order, or `free play`.\n\n"
            f"- `observation.state`: {', '.join(names)}\n"
            f"- `action`: {', '.join(ACTION_NAMES)}; `action.primitive`: the k-means movement "
            "primitive (-1 on an episode's last step)\n\n"
            "There is no video: the features would allow one, the demos hold none.\n")
