"""What the export tests share: a runner without recordings, the gold living frames, the
check that Rerun's own importer loads an export one recording per episode."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import polars as pl

import stages
from pipeline.context import read_table
from pipeline.executor import ExecutorSpec
from pipeline.params import REPO_PARAMS
from pipeline.recording import import_path, rows_by_recording
from pipeline.runner import RunOptions, Runner


def runner(wh: Path, corpus: Path | None = None, sets=()) -> Runner:
    """A quiet runner of the real stages that writes no recordings (an export reads tables)."""
    opts = RunOptions(warehouse=wh, corpus=corpus, sets=tuple(sets), params_file=REPO_PARAMS,
                      quiet=True, recordings=False, executor=ExecutorSpec("process", 1))
    return Runner(stages.STAGES, opts, echo=lambda s: None)


def latest(wh: Path, stage: str) -> Path:
    return wh / stage / (wh / stage / "latest").read_text().strip()


def living(wh: Path) -> pl.DataFrame:
    """extract's living frames, in segment and frame order: the gold of every export check."""
    states = pl.from_arrow(read_table(latest(wh, "extract"), "states"))
    return states.filter(pl.col("alive")).sort("segment", "frame")


def data(out: Path) -> pl.DataFrame:
    return pl.read_parquet(out / "data" / "*" / "*.parquet")


def episodes(out: Path) -> pl.DataFrame:
    return pl.read_parquet(out / "meta" / "episodes" / "*" / "*.parquet")


def info(out: Path) -> dict:
    return json.loads((out / "meta" / "info.json").read_text())


def assert_rerun_loads(out: Path, rrd: Path) -> dict[str, dict[str, int]]:
    """Rerun's LeRobot importer makes one recording per episode, with the state and action
    series at every step, and ``rerun rrd verify`` passes on the saved file."""
    import_path(out, rrd)
    meta = episodes(out)
    rows = {k: v for k, v in rows_by_recording(rrd).items() if k.startswith("episode_")}
    assert sorted(rows) == sorted(f"episode_{i}" for i in meta["episode_index"])
    for i, n in zip(meta["episode_index"], meta["length"]):
        assert rows[f"episode_{i}"]["/observation.state"] == n, i
        assert rows[f"episode_{i}"]["/action"] == n, i
    rerun = Path(sys.executable).with_name("rerun")
    res = subprocess.run([str(rerun), "rrd", "verify", str(rrd)], capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    return rows
