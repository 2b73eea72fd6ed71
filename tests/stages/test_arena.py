"""The arena: humanness measures, the spawn schedule, and the stage in game (the bot: client/test_bot.py)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

import stages
from pipeline.plan import plan, registry
from pipeline.params import REPO_PARAMS
from pipeline.runner import RunOptions, Runner
from schemas.arena import HUMANNESS_METRICS
from stages.client.mappoints import MapEntity
from stages.client.table1 import Schedule, Task, item_tasks, spawn_index
from stages.evaluation import humanness


def test_arena_is_opt_in():
    reg = registry(stages.STAGES)
    assert "arena" not in plan(reg, [])
    assert plan(reg, ["arena"])[-1] == "arena" and "evaluate" not in plan(reg, ["arena"])


def _frames(vx, vy, vz, yaw, pitch, demo="d"):
    n = len(vx)
    return pl.DataFrame({"demo_id": [demo] * n, "frame": list(range(1, n + 1)), "valid": [True] * n,
                         "pm_type": [0] * n, "velocity_x": vx, "velocity_y": vy, "velocity_z": vz,
                         "yaw": yaw, "pitch": pitch}, schema_overrides={
        c: pl.Float64 for c in ("velocity_x", "velocity_y", "velocity_z", "yaw", "pitch")})


def test_humanness_features_by_hand():
    f = _frames([300, 0, 0, 0], [0, 400, 0, 0], [0, 0, 270, 0], [0, 90, -170, -170], [1, 2, 3, 4])
    x = humanness.features(f, pl.DataFrame({"demo_id": ["d"] * 3, "frame": [1, 31, 101],
                                            "kind": ["pickup"] * 3, "item": ["a", "b", "c"]}))
    assert x["speed"].tolist() == [300, 400, 0, 0]
    # yaw 0 -> 90 -> -170 (a 100 degree turn the short way) -> -170, per 0.1 s
    assert np.allclose(x["yaw_rate"], [900, 1000, 0])
    assert x["pitch"].tolist() == [1, 2, 3, 4]
    assert x["jump_rate"].size == 0  # 4 frames: no full 10-s window
    assert np.allclose(x["pickup_interval"], [3.0, 7.0])


def test_humanness_distances():
    rng = np.random.default_rng(0)
    h = {m: rng.normal(0, 1, 500) for m in HUMANNESS_METRICS}
    same = humanness.arena_rows("m", h, h)
    assert [r["metric"] for r in same] == list(HUMANNESS_METRICS)
    assert all(r["ks"] == 0 and r["w1"] == 0 for r in same)
    shifted = humanness.arena_rows("m", {m: v + 2.0 for m, v in h.items()}, h)
    assert all(abs(r["w1"] - 2.0) < 1e-9 for r in shifted)  # W1 of a shift is the shift
    empty = humanness.arena_rows("m", {m: np.zeros(0) for m in h}, h)
    assert all(np.isnan(r["ks"]) and r["n_bot"] == 0 for r in empty)


def _item(cls, x, y, z=0.0):
    return MapEntity(cls, float(x), float(y), float(z), 0.0, 0)


def test_schedule_spreads_tasks_over_spawns_and_waits_for_items():
    shells, gun = _item("ammo_shells", 0, 0), _item("weapon_shotgun", 500, 0)
    tasks = [Task(0, "item", (shells,)), Task(1, "item", (gun,))]
    s = Schedule(tasks, spawns=2, item_respawn_s=30)
    assert s.pick(0, 0.0).task == 0
    s.ran(tasks[0], 0)
    s.picked_up([shells, gun], "Shells", np.array([10.0, 0, 0]), now_s=5.0)
    assert s.pick(0, 6.0).task == 1  # task 0 already ran from spawn 0
    assert s.pick(1, 6.0).task == 1  # the fewest runs first
    s.ran(tasks[1], 1)
    assert s.pick(1, 20.0) is None  # task 0 waits for the shells (back 30 s after 5 s)
    assert s.pick(1, 36.0).task == 0
    s.ran(tasks[0], 1)
    s.ran(tasks[1], 0)
    assert s.finished() and s.pick(-1, 0.0) is None


def test_item_tasks_nearest_to_the_waypoints_first_and_spawn_matching():
    far, near = _item("ammo_cells", 1000, 0), _item("ammo_slugs", 60, 0)
    tasks = item_tasks([far, near], np.array([[0.0, 0, 0], [50, 0, 0]]), max_tasks=1)
    assert [t.goals for t in tasks] == [(near,)]
    spawns = [_item("info_player_deathmatch", 0, 0), _item("info_player_deathmatch", 300, 0)]
    assert spawn_index(spawns, np.array([298.0, 10, 24])) == 1
    assert spawn_index(spawns, np.array([150.0, 0, 0])) == -1


def _q2ded() -> set[str]:
    return set(subprocess.run(["pgrep", "-x", "q2ded"], capture_output=True, text=True).stdout.split())


@pytest.fixture(scope="module")
def arena_run(q2ded, corpus_dir, maps_dir, tmp_path_factory):
    """terminal's guide demo -> model -> 1 task from 4 spawn points, a few seconds each."""
    before = _q2ded()
    tmp = tmp_path_factory.mktemp("arena")
    corpus = tmp / "corpus"
    corpus.mkdir()
    shutil.copy(corpus_dir / "aqtion-jumping-guide.dm2", corpus)
    sets = ["arena.max_tasks=1", "arena.limit_s=4", "arena.stuck_s=3", "arena.max_minutes=5"]
    opts = RunOptions(warehouse=tmp / "wh", corpus=corpus, sets=tuple(sets),
                      params_file=REPO_PARAMS, quiet=True, inputs={"maps": [maps_dir]})
    results = Runner(stages.STAGES, opts, echo=lambda s: None).run(["arena"])
    assert _q2ded() <= before, "a q2ded outlived the stage"
    return tmp / "wh", results


def test_arena_stage_in_game(arena_run):
    wh, results = arena_run
    assert results[-1].name == "arena" and results[-1].state == "ran"
    folder = wh / "arena" / results[-1].version
    runs = pl.read_parquet(folder / "runs.parquet")
    assert runs["map"].unique().to_list() == ["terminal"] and len(runs) == 4
    assert runs["spawn"].n_unique() == 4 and (runs["spawn"] >= 0).all()
    assert (runs["demo_status"] == "ok").all() and (runs["demo_frames"] > 20).all()
    assert all((folder / d).is_file() for d in runs["demo"])
    assert (runs["moves"] > 0).all() and runs["ended"].is_in(["solved", "stuck", "time limit", "died"]).all()
    hum = pl.read_parquet(folder / "humanness.parquet")
    assert hum["metric"].to_list() == list(HUMANNESS_METRICS) and (hum["map"] == "terminal").all()
    assert hum.filter(pl.col("metric") == "speed")["ks"][0] is not None
    manifest = json.loads((folder / "manifest.json").read_text())
    assert not [w for w in manifest["warnings"] if w.startswith("recording failed")]
    rerun = Path(sys.executable).with_name("rerun")
    res = subprocess.run([str(rerun), "rrd", "verify", str(folder / "arena.rrd")], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def test_pipeline_play_on_a_local_server(arena_run, maps_dir, tmp_path):
    from typer.testing import CliRunner

    from pipeline.cli import app
    from stages.client.server import LocalServer

    wh, results = arena_run
    model = next(r for r in results if r.name == "model")
    folder = wh / "model" / model.version / "terminal"
    with LocalServer(maps_dir / "terminal.bsp", timescale=5) as srv:
        res = CliRunner().invoke(app, ["play", str(folder), "--server", f"127.0.0.1:{srv.port}",
                                       "--seconds", "5", "--record", str(tmp_path / "play.dm2")])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output.strip().splitlines()[-1])
    assert summary["game_s"] >= 5 and summary["lives"] >= 1
    # the bot played with the model's own prototypes (what the arena loads), not degraded
    v = {r.name: r.version for r in results}
    prims = pl.read_parquet(wh / "extract" / v["extract"] / "primitives.parquet")
    cluster = wh / "cluster" / v["cluster"]
    sits, states = (pl.read_parquet(cluster / f"{t}.parquet").filter(pl.col("map") == "terminal")
                    for t in ("situations", "states"))
    assert min(len(prims), len(sits), len(states)) > 0
    assert summary["knowledge"] == {"primitives": len(prims), "situations": len(sits),
                                    "states": len(states)}
    from stages.demo.reader import read_demo

    t = read_demo(tmp_path / "play.dm2")
    assert t["demos"]["status"][0].as_py() == "ok" and t["frames"].num_rows >= 45


def test_sigint_mid_arena_leaves_no_server(arena_run, maps_dir):
    """Ctrl-C while the bots play: the pipeline stops and takes its q2ded along."""
    import signal
    import time

    wh, _ = arena_run
    before = _q2ded()
    cmd = [str(Path(sys.executable).with_name("pipeline")), "run", "arena", "--maps", str(maps_dir),
           "--warehouse", str(wh), "--quiet", "--force", "--set", "arena.max_tasks=1",
           "--set", "arena.limit_s=30"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while not (_q2ded() - before) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        assert _q2ded() - before, "the arena never started its server"
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    for _ in range(30):
        if _q2ded() <= before:
            break
        time.sleep(0.1)
    assert _q2ded() <= before, "q2ded outlived an interrupted arena"
    assert proc.returncode != 0
