"""demonstrator: seeded tasks of reachable items with distinct names and their spawns; bad
input to ``pipeline demonstrate``; (q2ded) one short demonstration on terminal whose demo
ingests ``ok``, names its task in a print the paper protocol reads, and starts at its spawn."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest
from typer.testing import CliRunner

from pipeline.cli import app
from stages.client.demonstrator import MapPlan, Spot, draw_tasks
from stages.client.mappoints import MapEntity
from stages.client.navigate import Navigator


def _plan(classes, n_spawns=4) -> MapPlan:
    items = [Spot(MapEntity(c, 100.0 * i, 0, 0, 0, 0), (100.0 * i, 0, 0))
             for i, c in enumerate(classes)]
    spawns = [Spot(MapEntity("info_player_deathmatch", 0, 50.0 * i, 0, 90, 0), (0, 50.0 * i, 0))
              for i in range(n_spawns)]
    nav = Navigator(np.zeros((1, 3)), np.array([0]), np.array([0]), np.array([1.0]), ["walk"])
    return MapPlan("fake", Path("fake.bsp"), nav, spawns, items, list(range(len(classes))))


def test_tasks_repeat_for_a_seed_and_hold_distinct_reachable_items():
    classes = ["weapon_shotgun", "ammo_shells", "ammo_shells", "ammo_cells", "weapon_railgun"]
    plan = _plan(classes)
    plan.candidates = [0, 1, 2, 3]  # the railgun is out of reach
    a = draw_tasks(np.random.default_rng(5), plan, 6, 3)
    assert a == draw_tasks(np.random.default_rng(5), plan, 6, 3)
    assert a != draw_tasks(np.random.default_rng(6), plan, 6, 3)
    assert len({t.items for t in a}) == 6 and [t.task for t in a] == list(range(6))
    for t in a:
        assert 1 <= len(t.items) <= 3 and set(t.items) <= {0, 1, 2, 3}
        names = plan.names(t)
        assert len(set(names)) == len(names)  # items 1 and 2 (both Shells) never together
        assert len(set(t.spawns)) == 3  # 3 repeats, 4 spawn points: all different


def test_too_few_items_for_the_tasks_is_an_error():
    with pytest.raises(ValueError, match="cannot draw 5 distinct tasks"):
        draw_tasks(np.random.default_rng(0), _plan(["ammo_shells"]), 5, 1)  # only one task exists


@pytest.mark.parametrize("args, says", [
    (["--maps", "/nonexistent"], "not a folder"),
    (["--tasks", "0"], "--tasks"),
    (["--map", "nomap"], "no nomap.bsp"),
])
def test_bad_input_is_one_error_line_and_exit_2(tmp_path, args, says):
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "a.bsp").write_bytes(b"")
    base = ["demonstrate", "--maps", str(tmp_path / "m"), "--out", str(tmp_path / "o")]
    res = CliRunner().invoke(app, base + args)
    assert res.exit_code == 2
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and says in lines[0]


@pytest.mark.maps
def test_one_short_demonstration_on_q2ded(q2ded, maps_dir, tmp_path):
    from stages.client.demonstrator import demonstrate, load_map
    from stages.demo.reader import read_demo
    from stages.evaluation.paper import announced

    bsp = maps_dir / "terminal.bsp"
    summary = demonstrate([bsp], tmp_path, tasks=1, repeats=1, seed=0, max_minutes=5)
    run = __import__("json").loads((tmp_path / "demonstrations.json").read_text())["runs"][0]
    assert summary["runs"] == 1 and run["demo_status"] == "ok" and run["announced"]
    assert run["goals_reached"] == run["goals"]
    t = read_demo(tmp_path / run["demo"])
    assert t["demos"]["status"][0].as_py() == "ok"
    lines = announced(pl.from_arrow(t["events"]))
    assert lines["items"].to_list() == [run["items"]]  # the paper protocol reads the task
    plan = load_map(bsp)
    want = draw_tasks(np.random.default_rng([0, plan.key]), plan, 1, 1)[0]
    assert run["items"] == list(plan.names(want)) and run["spawn"] == want.spawns[0]
    f = pl.from_arrow(t["frames"]).sort("frame")
    start = f.select("origin_x", "origin_y").row(0)
    spawn = plan.spawns[run["spawn"]].rest
    assert np.hypot(start[0] - spawn[0], start[1] - spawn[1]) < 16  # it started on its spawn


def test_nodes_by_a_brush_entity_are_left_out():
    from stages.client.demonstrator import BRUSH_MARGIN_QU, _outside

    box = np.array([[[0.0, 0, 0], [64, 8, 96]]])
    xyz = np.array([[32, 8 + BRUSH_MARGIN_QU - 1, 24], [32, 8 + BRUSH_MARGIN_QU + 1, 24],
                    [32, 4, 96 + 64 + 1]])
    assert _outside(xyz, box).tolist() == [False, True, True]  # beside it; clear of it; above


@pytest.mark.maps
def test_city_spawn_behind_its_rotating_door_leaves_by_its_ladder_and_goals_are_unambiguous(maps_dir):
    """Spawn 0's room on city has a rotating door (not in the demonstrator's graph) and a
    ladder down its side, which the merged ladder brushes link: the spawn is used, and its
    way out is that ladder (walked in q2ded: 384 qu down in 18 frames)."""
    from stages.client.demonstrator import AMBIGUOUS_QU, load_map

    plan = load_map(maps_dir / "city.bsp")
    door = np.array([-1921.0, -143.0])  # func_door_rotating
    behind = [i for i, s in enumerate(plan.spawns)
              if np.hypot(*(np.array(s.entity.origin[:2]) - door)) < 400]
    assert behind and set(behind) <= set(plan.spawn_ok)
    for i in behind:
        out = plan.nav.route(np.array(plan.spawns[i].entity.origin, float),
                             np.array(plan.spawns[plan.spawn_ok[-1]].entity.origin, float))
        assert out is not None and "ladder" in out.kinds and "door" not in out.kinds
    assert plan.spawn_ok and plan.candidates
    for i in plan.candidates:
        e = plan.items[i].entity
        assert all(o.entity is e or o.entity.pickup != e.pickup
                   or np.linalg.norm(np.subtract(o.entity.origin, e.origin)) >= AMBIGUOUS_QU
                   for o in plan.items)


def _offline_server(monkeypatch, fail_at: dict[int, int]):
    """The demonstrator's server, connection and runner replaced: server ``n`` (from 1) loses
    its connection at its ``fail_at[n]``-th run. Returns the (task, repeat, server) made."""
    from stages.client import connection, demonstrator, play, server

    servers: list[int] = []
    made: list[tuple[int, int, int]] = []

    class Server:
        def __init__(self, bsp, **kw):
            servers.append(len(servers) + 1)
            self.port = 27910

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

    class Conn(Server):
        def __init__(self, *a, **kw):
            pass

        def connect(self):
            pass

    class Player:
        def __init__(self, conn, bot):
            pass

        def wait_alive(self):
            pass

    class Runner:
        def __init__(self, *a):
            self.server, self.runs = servers[-1], 0

        def run(self, task, repeat, out):
            self.runs += 1
            if fail_at.get(self.server) == self.runs:
                raise connection.ClientError("no frame from 127.0.0.1:27910 for 5 s")
            made.append((task.task, repeat, self.server))
            return {"task": task.task, "repeat": repeat}

    monkeypatch.setattr(server, "LocalServer", Server)
    monkeypatch.setattr(connection, "Connection", Conn)
    monkeypatch.setattr(play, "Player", Player)
    monkeypatch.setattr(demonstrator, "_Runner", Runner)
    return made


def _demonstrate(tmp_path, notes):
    import time

    from stages.client.demonstrator import DemoTask, demonstrate_map

    tasks = [DemoTask(t, (t,), (0, 1)) for t in range(3)]
    return demonstrate_map(_plan(["weapon_shotgun"] * 3), tmp_path, tasks, 2, seed=0,
                           timescale=10.0, limit_s=1.0, stuck_s=1.0,
                           deadline=time.monotonic() + 60, note=notes.append)


def test_a_lost_connection_costs_the_run_it_cut_and_a_fresh_server_makes_the_rest(monkeypatch,
                                                                                    tmp_path):
    made, notes = _offline_server(monkeypatch, {1: 2}), []  # the first server fails its 2nd run
    rows = _demonstrate(tmp_path, notes)
    every = [(t, r) for r in range(2) for t in range(3)]
    assert [(x["task"], x["repeat"]) for x in rows] == every
    assert made == [(0, 0, 1)] + [(t, r, 2) for t, r in every[1:]]  # the cut run made again
    assert notes == ["fake: the connection failed after 1 runs: no frame from 127.0.0.1:27910 "
                     "for 5 s; a fresh server makes the rest"]


def test_a_connection_lost_on_every_server_keeps_the_runs_made_and_stops(monkeypatch, tmp_path):
    made, notes = _offline_server(monkeypatch, {1: 3, 2: 1}), []
    rows = _demonstrate(tmp_path, notes)
    assert [(x["task"], x["repeat"]) for x in rows] == [(0, 0), (1, 0)]
    assert len(notes) == 2 and notes[-1].endswith("for 5 s")  # no third server
