"""``pipeline export`` on a warehouse of synthetic matches and task demos: the episodes are
extract's living segments, the stats the data's, and Rerun's own importer loads it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.context import read_table
from stages.export import run as export_run
from stages.export.run import export
from tests.helpers.export import assert_rerun_loads, data, episodes, latest, runner
from tests.helpers.export import living as living_frames

STEPS_PER_FILE = 400  # several data files, and episodes of one file spread over jobs


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[Path, Path]:
    """A warehouse up to cluster: 2 matches and 2 pickup tasks shown twice each."""
    from stages.synth.corpus import write_corpus

    root = tmp_path_factory.mktemp("export")
    corpus = root / "corpus"
    write_corpus(corpus, demos=2, frames=400, tasks=2, repeats=2)
    runner(root / "wh", corpus).run(["cluster"])
    return root / "wh", corpus


@pytest.fixture(scope="module")
def living(built) -> pl.DataFrame:
    return living_frames(built[0])


@pytest.fixture(scope="module")
def lerobot_dir(built, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("out") / "lerobot"
    export(runner(built[0]), out, "lerobot", workers=1, steps_per_file=STEPS_PER_FILE)
    return out


def test_episodes_are_the_living_trajectories_of_extract(lerobot_dir, living):
    info = json.loads((lerobot_dir / "meta" / "info.json").read_text())
    lengths = living.group_by("segment").len().sort("segment")["len"].to_list()
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10
    assert info["total_episodes"] == len(lengths) and info["total_frames"] == living.height
    meta = episodes(lerobot_dir)
    assert meta["episode_index"].to_list() == list(range(len(lengths)))
    assert meta["length"].to_list() == lengths
    assert meta["segment"].to_list() == living["segment"].unique().sort().to_list()
    d = data(lerobot_dir)
    assert d.group_by("episode_index", maintain_order=True).len()["len"].to_list() == lengths
    assert d["index"].to_list() == list(range(living.height))
    assert d.select((pl.col("frame_index") == pl.int_range(pl.len()).over("episode_index")).all()).item()
    files = sorted((lerobot_dir / "data" / "chunk-000").glob("file-*.parquet"))
    assert len(files) > 2 and meta["data/file_index"].n_unique() == len(files)
    for feat in info["features"].values():
        assert feat["names"] is None or len(feat["names"]) == feat["shape"][0]


def test_the_state_and_action_are_extract_and_clusters_values(lerobot_dir, living, built):
    info = json.loads((lerobot_dir / "meta" / "info.json").read_text())
    names = info["features"]["observation.state"]["names"]
    d = data(lerobot_dir)
    state = np.stack(d["observation.state"].to_numpy())
    gold = living
    assert state[:, names.index("x")].tolist() == gold["x"].to_list()
    assert state[:, names.index("health")].tolist() == gold["health"].to_list()
    held = gold["inventory"].list.contains("Blaster").cast(pl.Float32).to_list()
    assert state[:, names.index("inventory.Blaster")].tolist() == held
    asg = pl.from_arrow(read_table(latest(built[0], "cluster"), "assignments")).join(
        gold.select("demo_id", "client", "frame"), on=["demo_id", "client", "frame"], how="semi")
    asg = asg.sort("segment", "frame")
    assert state[:, names.index("waypoint")].tolist() == asg["waypoint"].cast(pl.Float32).to_list()


def test_stats_means_equal_a_polars_recomputation(lerobot_dir):
    stats = json.loads((lerobot_dir / "meta" / "stats.json").read_text())
    info = json.loads((lerobot_dir / "meta" / "info.json").read_text())
    d = data(lerobot_dir)
    for key in ("observation.state", "action"):
        n = info["features"][key]["shape"][0]
        means = [d[key].arr.get(i).cast(pl.Float64).fill_nan(None).mean() for i in range(n)]
        assert stats[key]["mean"] == pytest.approx(means, rel=1e-9, abs=1e-9), key
        assert stats[key]["count"] == [d.height]
    assert stats["frame_index"]["mean"] == pytest.approx([d["frame_index"].mean()])
    assert stats["action.primitive"]["max"] == [float(d["action.primitive"].max())]


def test_tasks_are_the_pickup_sequences(lerobot_dir, built):
    tasks = pl.read_parquet(lerobot_dir / "meta" / "tasks.parquet")
    assert tasks.columns == ["task_index", "__index_level_0__"]
    text = dict(zip(tasks["task_index"], tasks["__index_level_0__"]))
    assert text[0] == "free play" and len(text) == tasks.height > 1
    meta = episodes(lerobot_dir)
    assert [text[i] for i in meta["task_index"]] == [t[0] for t in meta["tasks"]]
    ev = pl.from_arrow(read_table(latest(built[0], "ingest"), "events")).filter(pl.col("kind") == "pickup")
    # every item of every task was announced to its player in that demo
    for row in meta.filter(pl.col("task") != "free play").iter_rows(named=True):
        mine = ev.filter((pl.col("demo_id") == row["demo_id"]) & (pl.col("client") == row["client"]))
        assert set(row["task"].split(" > ")) <= set(mine["item"])


def test_rerun_importer_loads_one_recording_per_episode(lerobot_dir, tmp_path):
    rows = assert_rerun_loads(lerobot_dir, tmp_path / "export.rrd")
    assert len(rows) == episodes(lerobot_dir).height


def test_the_episodes_format_holds_the_same_steps_with_two_workers(lerobot_dir, built, tmp_path):
    out = tmp_path / "flat"
    done = export(runner(built[0]), out, "episodes", workers=2, steps_per_file=STEPS_PER_FILE)
    steps = pl.read_parquet(out / "steps.parquet")
    eps = pl.read_parquet(out / "episodes.parquet")
    d = data(lerobot_dir)
    assert done.steps == steps.height == d.height and done.episodes == eps.height
    assert steps["index"].to_list() == d["index"].to_list()
    assert steps["forward"].to_list() == d["action"].arr.get(0).to_list()
    assert steps["primitive"].fill_null(-1).to_list() == d["action.primitive"].to_list()
    assert eps["length"].sum() == steps.height
    assert pl.read_parquet(out / "tasks.parquet").columns == ["task_index", "task"]


def test_an_interrupted_export_leaves_no_folder(built, tmp_path, monkeypatch):
    calls = []

    def fail_second(src, batch):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return build(src, batch)

    build = export_run.steps.build
    monkeypatch.setattr(export_run.steps, "build", fail_second)
    with pytest.raises(KeyboardInterrupt):
        export(runner(built[0]), tmp_path / "out", "lerobot", workers=1, steps_per_file=STEPS_PER_FILE)
    assert list(tmp_path.iterdir()) == []


def one_line_error(args: list[str], match: str) -> None:
    res = CliRunner().invoke(app, ["export", *args])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], res.output


def test_bad_input_is_one_line_and_exit_2(built, tmp_path):
    wh, corpus = built
    base = ["--warehouse", str(wh), "--corpus", str(corpus)]
    one_line_error(["--out", str(tmp_path / "o"), "--warehouse", str(tmp_path / "none")],
                   "no warehouse at")
    one_line_error(["--out", str(tmp_path / "o"), *base, "--set", "cluster.waypoints=7"],
                   "stage cluster is stale (params changed: waypoints)")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    one_line_error(["--out", str(tmp_path / "full"), *base], "exists and is not an empty folder")
    one_line_error(["--out", str(tmp_path / "o"), *base, "--format", "hdf5"], "expected lerobot")
    assert not (tmp_path / "o").exists()


def test_the_cli_writes_into_an_empty_folder(built, tmp_path):
    wh, corpus = built
    (tmp_path / "empty").mkdir()
    res = CliRunner().invoke(app, ["export", "--out", str(tmp_path / "empty"), "--warehouse", str(wh),
                                   "--corpus", str(corpus), "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "empty" / "meta" / "info.json").is_file()


KILLED = """
import sys, time
from pathlib import Path
from stages.export import run
from tests.helpers.export import runner

build = run.steps.build
def slow(src, batch, _calls=[]):
    _calls.append(1)
    if len(_calls) == 2:
        time.sleep(60)  # killed here, one data file written
    return build(src, batch)
run.steps.build = slow
run.export(runner(Path(sys.argv[1])), Path(sys.argv[2]), "lerobot", workers=1, steps_per_file=400)
"""


def test_a_killed_export_leaves_only_a_hidden_partial_folder(built, tmp_path):
    out = tmp_path / "out"
    repo = Path(__file__).resolve().parents[3]
    proc = subprocess.Popen([sys.executable, "-c", KILLED, str(built[0]), str(out)], cwd=repo,
                            env={**os.environ, "PYTHONPATH": str(repo)})
    try:
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob(".out.partial-*/data/*/file-000.parquet")):
            assert proc.poll() is None and time.monotonic() < deadline, "the export did not start"
            time.sleep(0.2)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not out.exists()
    (partial,) = tmp_path.glob(".out.partial-*")
    assert not (partial / "meta" / "info.json").exists()
