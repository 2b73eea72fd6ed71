"""Task demonstrations: one player repeats a pickup task from new spawns, and says so in the demo."""

from __future__ import annotations

import hashlib

import numpy as np
import polars as pl
import pytest
from typer.testing import CliRunner

from pipeline.cli import app
from stages.demo.reader import read_demo
from stages.synth.corpus import TASK_SEED, synth_task, write_corpus
from stages.synth.level import ITEM_SPOTS, SPAWNS, VIEW_HEIGHT
from stages.synth.players import DETOUR_CLEARANCE, PICKUP_REACH, detour, resample
from stages.synth.tasks import (TASK_PRINT_LEVEL, TaskLine, draw_tasks, feasible, format_task_line,
                                parse_task_line, task_items)

REPEATS = 4
PMF_TIME_TELEPORT = 32

# sha256 over (file name, file bytes) of each file of write_corpus(tmp, demos=2, frames=100), in
# order, computed with the code of commit bfcc82a (before task demos existed): the default
# corpus must stay byte for byte what it was.
DEFAULT_2x100_SHA256 = "832d3a59270338d6e32568d6cafa360e3e5b5ecd6c35efca4a7f90e0a2d6bbee"


def test_default_corpus_is_byte_identical_to_before_tasks(tmp_path, monkeypatch):
    """(With issue 33's needs off: they change the matches on purpose, ``test_players``;
    with them off, nothing else changed.)"""
    from stages.synth import players

    monkeypatch.setattr(players.Player, "need", lambda self: None)
    h = hashlib.sha256()
    for p in write_corpus(tmp_path, demos=2, frames=100):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    assert h.hexdigest() == DEFAULT_2x100_SHA256
    assert not list(tmp_path.glob("*task*"))


@pytest.fixture(scope="module")
def task_corpus(tmp_path_factory):
    """3 task demos of 4 repeats, decoded by our own reader: (tasks, paths, {path: tables})."""
    out = tmp_path_factory.mktemp("tasks")
    paths = write_corpus(out, demos=0, seed=2, tasks=3, repeats=REPEATS)
    tasks = draw_tasks(np.random.default_rng([2, TASK_SEED]), 3)
    return tasks, paths, {p: read_demo(p) for p in paths}


def _repeats(tables) -> list[tuple[TaskLine, list[str]]]:
    """Each task line with the pickups that follow it up to the next one."""
    ev = pl.from_arrow(tables["events"]).filter(pl.col("kind").is_in(["print", "pickup"])).sort("frame")
    out: list[tuple[TaskLine, list[str]]] = []
    for kind, text, item in ev.select("kind", "text", "item").iter_rows():
        line = parse_task_line(text) if kind == "print" else None
        if line is not None:
            out.append((line, []))
        elif kind == "pickup":
            out[-1][1].append(item)
    return out


def test_task_demos_print_the_task_and_take_its_items_in_order(task_corpus):
    tasks, paths, decoded = task_corpus
    assert [p.name for p in paths] == [f"synth1-s2-task{j:04d}.dm2" for j in range(3)]
    for j, (spots, path) in enumerate(zip(tasks, paths)):
        tables = decoded[path]
        demo = tables["demos"].to_pylist()[0]
        assert (demo["status"], demo["invalid_frames"], demo["players"]) == ("ok", 0, 1)
        reps = _repeats(tables)
        assert [r[0].repeat for r in reps] == list(range(REPEATS))
        for line, picked in reps:
            assert (line.task, line.items) == (j, task_items(spots))
            assert picked == list(line.items), (line, picked)
        prints = pl.from_arrow(tables["events"]).filter(pl.col("kind") == "print")
        assert prints["level"].to_list() == [TASK_PRINT_LEVEL] * REPEATS


def test_repeats_start_teleported_at_new_spawns_with_a_fresh_inventory(task_corpus):
    _, paths, decoded = task_corpus
    for path in paths:
        tables = decoded[path]
        fr = pl.from_arrow(tables["frames"]).sort("frame")
        lines = [r[0] for r in _repeats(tables)]
        starts = fr.filter((pl.col("pm_flags") & PMF_TIME_TELEPORT) > 0)
        assert starts.height == REPEATS  # the teleports are the repeats' first frames
        spawns = [ln.spawn for ln in lines]
        assert len(set(spawns)) == REPEATS  # <= 5 repeats: every one from another spawn point
        want = np.asarray([SPAWNS[s][0] for s in spawns], float) + (0, 0, VIEW_HEIGHT)
        got = starts.select("origin_x", "origin_y", "origin_z").to_numpy()
        np.testing.assert_allclose(got, want, atol=0.125)
        assert starts["health"].to_list() == [100] * REPEATS
        assert starts["armor"].to_list() == [0] * REPEATS
        assert set(starts["weapon"].to_list()) == {"models/weapons/v_blast/tris.md2"}  # blaster
        # the line arrives just before its repeat's first frame (-1: before the demo's first)
        ev = pl.from_arrow(tables["events"]).filter(pl.col("kind") == "print").sort("frame")
        first = fr["frame"][0]
        assert ev["frame"].to_list() == [-1] + [f - 1 for f in starts["frame"].to_list()[1:]]
        assert starts["frame"][0] == first


def test_every_repeat_of_many_tasks_takes_only_the_task(tmp_path):
    """Ground truth over 20 tasks x 4 repeats: no item off the task is ever taken on the way."""
    tasks = draw_tasks(np.random.default_rng([7, TASK_SEED]), 20)
    lengths = []
    for j, spots in enumerate(tasks):
        demo = synth_task((7, j, TASK_SEED), j, spots, REPEATS)
        assert pl.from_arrow(demo.pickups)["spot"].to_list() == list(spots) * REPEATS
        rep = pl.from_arrow(demo.repeats)
        assert rep["line"].to_list() == [format_task_line(j, r, s, task_items(spots))
                                         for r, s in zip(rep["repeat"], rep["spawn"])]
        assert (rep["spawn"].to_numpy()[1:] != rep["spawn"].to_numpy()[:-1]).all()
        lengths += (rep["end_index"] - rep["frame_index"]).to_list()
        step = np.linalg.norm(np.diff(demo.origins[:, 0, :2], axis=0), axis=1) / 0.1
        moved = ~np.isin(np.arange(1, len(step) + 1), rep["frame_index"].to_numpy())
        assert step[moved].max() < 450  # run speed, bends included; teleports aside
    assert 50 < np.mean(lengths) < 300  # 5-30 s a repeat on this small map


def test_detour_keeps_off_items_at_every_pass_and_keeps_the_ends():
    # a leg out along y=0 and back along y=40: it passes the spot between twice, within reach
    poly = np.array([[0, 0, 0], [400, 0, 0], [400, 40, 0], [0, 40, 0]], float)
    route = resample(poly, np.full(200, 30.0))
    spots = np.array([[200.0, 20.0, 0.0], [100.0, 130.0, 0.0], [300.0, -90.0, 0.0]])
    out = detour(route, spots)
    r_before = np.hypot(*(route[:, None, :2] - spots[None, :, :2]).transpose(2, 0, 1))
    r_after = np.hypot(*(out[:, None, :2] - spots[None, :, :2]).transpose(2, 0, 1))
    near = r_before[:, 0] < PICKUP_REACH
    assert near[:len(route) // 2].any() and near[len(route) // 2:].any()  # without: taken twice
    assert r_after.min() > 0.9 * DETOUR_CLEARANCE  # bent away, yet not into the spots beside
    np.testing.assert_array_equal(out[[0, -1]], route[[0, -1]])
    assert np.linalg.norm(np.diff(out[:, :2], axis=0), axis=1).max() < 1.3 * 30.0
    far = np.array([[200.0, 400.0, 0.0], [200.0, 20.0, 256.0]])  # far off; on the other floor
    np.testing.assert_array_equal(detour(route, far), route)


def test_task_line_round_trip_and_other_prints():
    line = format_task_line(3, 1, 4, ("Railgun", "Body Armor", "Health"))
    assert line == "task 3 repeat 1 spawn 4: Railgun > Body Armor > Health\n"
    assert parse_task_line(line) == TaskLine(3, 1, 4, ("Railgun", "Body Armor", "Health"))
    for other in ("Ana was railed by Boris\n", "task x repeat 1 spawn 0: Slugs", "", None):
        assert parse_task_line(other) is None


def test_tasks_are_feasible_distinct_and_seeded():
    names = {s: ITEM_SPOTS[s].item for s in range(len(ITEM_SPOTS))}
    by_name = {v: k for k, v in names.items()}
    assert not feasible((by_name["Health"],))  # refused at a spawn's 100 health
    assert not feasible((by_name["Body Armor"], by_name["Jacket Armor"]))  # 100 armor: refused
    assert not feasible((by_name["Railgun"],) * 2)
    assert feasible((by_name["Jacket Armor"], by_name["Body Armor"], by_name["Mega Health"]))
    tasks = draw_tasks(np.random.default_rng([1, TASK_SEED]), 40)
    assert tasks == draw_tasks(np.random.default_rng([1, TASK_SEED]), 40)
    assert tasks != draw_tasks(np.random.default_rng([2, TASK_SEED]), 40)
    assert all(feasible(t) for t in tasks)
    assert len({task_items(t) for t in tasks}) == 40
    assert {len(t) for t in tasks} == {1, 2, 3}


def test_task_demos_are_deterministic_in_the_seed(tmp_path):
    a = [p.read_bytes() for p in write_corpus(tmp_path / "a", demos=0, seed=5, tasks=2, repeats=2)]
    b = [p.read_bytes() for p in write_corpus(tmp_path / "b", demos=0, seed=5, tasks=2, repeats=2,
                                              workers=2)]
    c = [p.read_bytes() for p in write_corpus(tmp_path / "c", demos=0, seed=6, tasks=2, repeats=2)]
    assert a == b and a[0] != c[0]


def test_task_mvd2_records_the_same_run():
    spots = draw_tasks(np.random.default_rng([0, TASK_SEED]), 1)[0]
    dm2 = synth_task((0, 0, TASK_SEED), 0, spots, 2)
    mvd = synth_task((0, 0, TASK_SEED), 0, spots, 2, fmt="mvd2")
    np.testing.assert_array_equal(mvd.origins, dm2.origins)
    assert mvd.pickups.drop(["serverframe"]).equals(dm2.pickups.drop(["serverframe"]))
    assert mvd.pickups.num_rows == 2


runner = CliRunner()


def test_cli_synth_tasks(tmp_path):
    res = runner.invoke(app, ["synth", "--out", str(tmp_path), "--demos", "1", "--frames", "50",
                              "--tasks", "2", "--repeats", "3"])
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "synth1-s0-0000.dm2", "synth1-s0-task0000.dm2", "synth1-s0-task0001.dm2"]
    assert len(_repeats(read_demo(tmp_path / "synth1-s0-task0001.dm2"))) == 3
    res = runner.invoke(app, ["synth", "--out", str(tmp_path / "d"), "--demos", "0", "--tasks", "1"])
    assert res.exit_code == 0, res.output
    assert len(_repeats(read_demo(tmp_path / "d" / "synth1-s0-task0000.dm2"))) == 4  # default


@pytest.mark.parametrize("args, match", [
    (["--repeats", "3"], "--repeats needs --tasks"),
    (["--tasks", "0"], "must be >= 1"),
    (["--tasks", "2", "--repeats", "0"], "must be >= 1"),
    (["--demos", "0"], "--demos"),
])
def test_cli_synth_task_options_are_checked(tmp_path, args, match):
    res = runner.invoke(app, ["synth", "--out", str(tmp_path)] + args)
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], res.output
    assert not list(tmp_path.iterdir())
