"""The arena's paper protocol in game: one demonstrated task on terminal, one spawn, a short limit.

The demonstration is recorded by ``pipeline demonstrate`` (the scripted stand-in for the paper's
human demonstrations) on a real q2ded; the pipeline learns from it, and the arena plays the task's
own bot. What Table 1 says must be what the server's pickups say: the recorded demo's and the
live client's reads agree, and the goal items are among the pickups, in order, exactly when the
run is solved."""

from __future__ import annotations

import json

import polars as pl
import pytest

import stages
from pipeline.params import REPO_PARAMS
from pipeline.runner import RunOptions, Runner


def _in_order(goals: list[str], pickups: list[str]) -> bool:
    it = iter(pickups)
    return all(any(p == g for p in it) for g in goals)


@pytest.mark.maps
def test_paper_protocol_table1_matches_the_servers_pickups(q2ded, maps_dir, tmp_path):
    from stages.client.demonstrator import demonstrate

    maps = tmp_path / "maps"
    maps.mkdir()
    (maps / "terminal.bsp").symlink_to(maps_dir / "terminal.bsp")
    corpus = tmp_path / "corpus"
    summary = demonstrate([maps / "terminal.bsp"], corpus, tasks=1, repeats=2, seed=0,
                          max_minutes=5)
    shown = json.loads((corpus / "demonstrations.json").read_text())["runs"]
    assert summary["runs"] == 2
    items = shown[0]["items"]
    sets = ["arena.protocol=paper", "arena.spawns=1", "arena.paper_limit_s=40", "arena.stuck_s=8",
            "arena.paper_max_tasks=1", "arena.timescale=10", "arena.max_minutes=5",
            "evaluate.paper_protocol=false"]
    opts = RunOptions(warehouse=tmp_path / "wh", corpus=corpus, sets=tuple(sets),
                      params_file=REPO_PARAMS, quiet=True, inputs={"maps": [maps]})
    results = Runner(stages.STAGES, opts, echo=lambda s: None).run(["arena"])
    assert results[-1].name == "arena" and results[-1].state == "ran"
    folder = tmp_path / "wh" / "arena" / results[-1].version
    runs = pl.read_parquet(folder / "runs.parquet")
    table = pl.read_parquet(folder / "table1.parquet")
    solved_shown = sum(r["goals_reached"] == r["goals"] for r in shown)
    if not solved_shown:
        pytest.skip("the demonstrator solved neither run of its task: no task to play")
    assert len(runs) == 1 and (runs["protocol"] == "paper").all()
    r = runs.row(0, named=True)
    assert r["demo_status"] == "ok" and r["paper_task"] is not None and r["limit_s"] == 40
    assert [g for g in table["goal_items"][0]] == items  # the announced task
    # Table 1's success is the recorded demo's, and agrees with the live server messages
    assert r["solved"] == r["client_solved"] == _in_order(items, r["pickups"])
    assert table["runs"][0] == 1 and table["solved"][0] == int(r["solved"])
    assert (table["times_s"][0][0] is not None) == r["solved"]
    assert len(table["demo_s"][0]) == solved_shown and all(t > 0 for t in table["demo_s"][0])
    assert r["nav_frames"] + r["model_frames"] > 0
    assert not (r["ended"] == "stuck" and not r["reached_graph"]), r["reason"]
    report = (folder / "report.md").read_text()
    assert "## terminal" in report and "scripted stand-in" in report
    hum = pl.read_parquet(folder / "humanness.parquet")
    assert hum["reference"].unique().to_list() == ["demonstrator"]
