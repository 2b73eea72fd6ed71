"""``pipeline export``: read the fresh versions, plan, build each data file in a job, write
them in order into a hidden folder, and rename it to ``out`` last.

A killed export leaves only ``.<out>.partial-<pid>`` beside ``out`` (removed when it
fails in any other way), never a folder that looks complete: ``info.json`` is the last
file written and the rename the last step.
"""

from __future__ import annotations

import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import polars as pl

from pipeline.errors import PipelineError
from pipeline.executor import ExecutorSpec, open_executor
from pipeline.fresh import fresh_folders
from pipeline.manifest import read_manifest
from pipeline.runner import Runner

from . import plan, steps
from .flat import FlatWriter
from .lerobot_writer import LeRobotWriter

FORMATS = ("lerobot", "episodes")
READS = "cluster"  # and, through it, extract and ingest


@dataclass(frozen=True)
class Exported:
    out: Path
    format: str
    episodes: int
    steps: int
    tasks: int
    files: int
    seconds: float


def check_out(out: Path) -> None:
    """``out`` may not exist, or be an empty folder."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise PipelineError(f"{out} exists and is not an empty folder")


def sources(runner: Runner) -> steps.Sources:
    """The fresh ingest, extract and cluster versions; PipelineError if one is not."""
    folders = fresh_folders(runner, [READS])
    angles = (read_manifest(folders["extract"]).params or {}).get("angles", "delta")
    if angles != "delta":
        raise PipelineError(f"extract.angles is {angles!r}: the export's action is the view-angle "
                            f"change, run extract with angles = \"delta\"")
    return steps.Sources(folders["ingest"], folders["extract"], folders["cluster"])


def export(runner: Runner, out: Path, fmt: str = "lerobot", workers: int | None = None,
           steps_per_file: int = plan.STEPS_PER_FILE,
           echo: Callable[[str], None] = lambda msg: None) -> Exported:
    """Write the warehouse of ``runner`` as ``fmt`` into ``out`` (see docs/export.md)."""
    t0 = time.perf_counter()
    if fmt not in FORMATS:
        raise PipelineError(f"--format {fmt!r}: expected {' or '.join(FORMATS)}")
    if workers is not None and workers < 1:
        raise PipelineError("--workers must be >= 1")
    out = out.expanduser().absolute()
    check_out(out)
    src = sources(runner)
    states = src.scan("extract", "states")
    eps = plan.episodes(states)
    if not eps.height:
        raise PipelineError(f"extract's states in {src.extract} hold no living frame to export")
    picked = plan.pickup_tasks(eps, src.scan("ingest", "events"))
    tasks = plan.task_table(picked)
    eps = eps.join(picked, on="episode_index").join(tasks, on="task").sort("episode_index")
    items = plan.inventory_items(states)
    batches = plan.files(eps, steps_per_file)
    echo(f"export: {eps.height:,} episodes, {int(eps['length'].sum()):,} steps, "
         f"{tasks.height:,} tasks in {len(batches)} files")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    writer = FlatWriter(tmp) if fmt == "episodes" else LeRobotWriter(tmp, items)
    try:
        with open_executor(ExecutorSpec("process", workers), len(batches)) as ex:
            futures = [ex.submit(steps.build, src, b) for b in batches]
            for number, (batch, fut) in enumerate(zip(batches, futures)):
                writer.add(number, batch, fut.result())
        writer.close(eps, tasks)
        if out.exists():
            out.rmdir()  # (empty, checked above)
        os.rename(tmp, out)
    except BaseException:
        writer.abort()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return Exported(out, fmt, eps.height, int(eps["length"].sum()), tasks.height, len(batches),
                    time.perf_counter() - t0)
