"""Where a LeRobot v3.0 dataset keeps its parts. Every path pattern is a named constant here.

    <out>/
      README.md                                  what the dataset holds (no video)
      meta/info.json                             version, fps, features, path templates, totals
      meta/stats.json                            per-feature min, max, mean, std, count
      meta/tasks.parquet                         task_index and its text (the pandas index)
      meta/episodes/chunk-XXX/file-YYY.parquet   one row per episode: length, tasks, its data file
      data/chunk-XXX/file-YYY.parquet            the steps of many episodes, episode after episode

``--format episodes`` writes ``episodes.parquet``, ``steps.parquet`` and ``tasks.parquet``.
"""

from __future__ import annotations

CODEBASE_VERSION = "v3.0"
FPS = 10  # Quake II's server frame rate: one step per serverframe
CHUNKS_SIZE = 1000  # files per chunk folder, as LeRobot's writer
DATA_FILES_SIZE_MB = 100  # LeRobot's default, recorded in info.json
VIDEO_FILES_SIZE_MB = 200
ROBOT_TYPE = "quake2_player"

INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
README = "README.md"
CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
DATA_PATH = "data/" + CHUNK_FILE
EPISODES_PATH = "meta/episodes/" + CHUNK_FILE

FLAT_STEPS = "steps.parquet"
FLAT_EPISODES = "episodes.parquet"
FLAT_TASKS = "tasks.parquet"

FREE_PLAY = "free play"  # the task of an episode without a pickup
TASK_SEPARATOR = " > "

#: steps per data file (and per job of a worker): bounds the memory of one job
STEPS_PER_FILE = 500_000


def chunk_file(pattern: str, file_number: int) -> str:
    """``pattern`` for the ``file_number``-th file of the export (chunks of CHUNKS_SIZE files)."""
    chunk, index = divmod(file_number, CHUNKS_SIZE)
    return pattern.format(chunk_index=chunk, file_index=index)
