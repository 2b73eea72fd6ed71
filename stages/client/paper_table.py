"""Table 1 of the 2004 paper from the arena's runs: outcomes read from demos, table, report.

* :func:`demo_outcome`: whether a run solved its task, read from the run's own
  recorded demo (what the server sent: its pickup messages and the player's
  origin at each), not from what the bot believed: every goal item picked up
  in order, each within ``GOAL_RADIUS_QU`` of the goal's entity, within the
  run's time limit.
* :func:`table1_rows`: one row per (map, task) as the paper printed Table 1:
  the time of each spawn point's run (None where it failed), runs solved of
  runs, and the demonstrations' own times beside them.
* :func:`render`: the arena's ``report.md``: per map Table 1, where the frames
  came from (navigation or model), the failures' reasons and humanness
  against the demonstrator and the human guides, kept apart.
"""

from __future__ import annotations

import math

import numpy as np
import polars as pl

from .mappoints import MapEntity
from .play import GOAL_RADIUS_QU

STAND_IN = ("The demonstrator's demos are a scripted stand-in for the paper's human "
            "demonstrations (`pipeline demonstrate`), not human play.")


def demo_outcome(frames: pl.DataFrame, events: pl.DataFrame, goals: list[MapEntity] | tuple,
                 limit_s: float) -> dict:
    """``solved``, ``goals_reached`` and ``time_s`` (game s from the demo's first frame to the
    last goal, or None) of one run's demo: ``frames`` (``frame, time_s, origin_x/y/z``) and
    ``events`` (``frame, kind, item``) of that demo alone."""
    if not frames.height:
        return {"solved": False, "goals_reached": 0, "time_s": None}
    t0 = float(frames["time_s"].min())
    picks = (events.filter(pl.col("kind") == "pickup").select("frame", "item")
             .join(frames.select("frame", "time_s", "origin_x", "origin_y", "origin_z")
                   .unique("frame", keep="first"), on="frame", how="inner").sort("frame"))
    reached, last = 0, None
    for _f, item, t, x, y, z in picks.iter_rows():
        if reached == len(goals):
            break
        g = goals[reached]
        if item == g.pickup and math.dist((x, y, z), g.origin) < GOAL_RADIUS_QU:
            reached, last = reached + 1, float(t) - t0
    solved = bool(goals) and reached == len(goals) and last is not None and last <= limit_s
    return {"solved": solved, "goals_reached": reached, "time_s": last if solved else None}


def table1_rows(runs: pl.DataFrame, tasks: dict[str, list], n_spawns: int) -> list[dict]:
    """Rows of the ``table1`` table (``schemas.arena.TABLE1``): per map and task, its runs in
    play order (at most ``n_spawns``), each run's time where solved, and the demonstrations'."""
    out = []
    for m, ts in sorted(tasks.items()):
        mine = runs.filter(pl.col("map") == m) if runs.height else runs
        for t in ts:
            r = mine.filter(pl.col("task") == t.task).sort("run") if mine.height else mine
            solved = r["solved"].to_list() if r.height else []
            times = [float(x) if ok and x is not None else None
                     for ok, x in zip(solved, r["time_s"].to_list() if r.height else [])]
            done = [x for x in times if x is not None]
            out.append({
                "map": m, "task": t.task, "paper_task": t.paper_task, "source": t.source,
                "goal_items": [e.pickup for e in t.goals],
                "spawns": r["spawn"].to_list()[:n_spawns] if r.height else [],
                "times_s": times[:n_spawns], "runs": len(times[:n_spawns]),
                "solved": sum(x is not None for x in times[:n_spawns]),
                "mean_s": float(np.mean(done)) if done else None,
                "demo_s": list(t.demo_s),
                "demo_mean_s": float(np.mean(t.demo_s)) if t.demo_s else None,
                "held_out_s": t.human_s})
    return out


def _s(x, digits: int = 1) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _table(rows: list[dict], n_spawns: int) -> list[str]:
    head = ["task", "items", *[f"SP{i + 1}" for i in range(n_spawns)], "solved",
            "demonstrations (s)", "mean demo (s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        sp = [_s(x) for x in r["times_s"]] + ["not run"] * (n_spawns - len(r["times_s"]))
        lines.append("| " + " | ".join([str(r["task"]), " > ".join(r["goal_items"]), *sp,
                                        f"{r['solved']} / {r['runs']}",
                                        ", ".join(_s(x) for x in r["demo_s"]) or "-",
                                        _s(r["demo_mean_s"])]) + " |")
    return lines


def render(table1: list[dict], runs: pl.DataFrame, humanness: pl.DataFrame, n_spawns: int,
           protocol: str, notes: list[str]) -> str:
    """The arena's ``report.md`` (module docstring)."""
    out = [f"# Arena: Table 1 in game (protocol `{protocol}`)", ""]
    if protocol == "paper":
        out += ["One bot per demonstrated task (the evaluate stage's paper protocol: the task's "
                "own potential field on the graph of all the map's demos), run from "
                f"{n_spawns} deathmatch spawn points on a real q2ded. A run is solved when its "
                "recorded demo shows every goal item picked up in order within the limit. "
                + STAND_IN, ""]
    for m in sorted({r["map"] for r in table1}):
        rows = [r for r in table1 if r["map"] == m]
        mr = runs.filter(pl.col("map") == m)
        solved, total = sum(r["solved"] for r in rows), sum(r["runs"] for r in rows)
        out += [f"## {m}", "", f"Runs solved: {solved} / {total}"
                + (f" ({solved / total:.2f})" if total else ""), ""]
        out += _table(rows, n_spawns) + [""]
        if mr.height:
            nav, model = int(mr["nav_frames"].sum()), int(mr["model_frames"].sum())
            stuck_off = mr.filter((pl.col("ended") == "stuck") & ~pl.col("reached_graph")).height
            out += [f"Frames steered by the navigation graph: {nav}; by the model: {model} "
                    f"({model / max(nav + model, 1):.2f} of all). Runs that never reached the "
                    f"learned graph: {mr.filter(~pl.col('reached_graph')).height}; of them ended "
                    f"stuck on geometry: {stuck_off}.", ""]
            fails = (mr.filter(~pl.col("solved")).group_by("reason").agg(pl.len().alias("n"))
                     .sort("n", "reason", descending=[True, False]))
            if fails.height:
                out += ["Failures (`runs.reason`):", ""]
                out += [f"- {n} x {why or 'solved by the client, not in its demo'}"
                        for why, n in fails.iter_rows()] + [""]
        h = humanness.filter(pl.col("map") == m) if humanness.height else humanness
        for ref, title in (("demonstrator", "against the demonstrator's demos (scripted stand-in)"),
                           ("human", "against the human demos (guides)")):
            hr = h.filter(pl.col("reference") == ref) if h.height else h
            if not hr.height:
                out += [f"Humanness {title}: no such demos on {m}.", ""]
                continue
            out += [f"Humanness (KS) {title}:", "", "| metric | KS | W1 | n bot | n ref |",
                    "|---|---|---|---|---|"]
            out += [f"| {r['metric']} | {_s(r['ks'], 3)} | {_s(r['w1'])} | {r['n_bot']} "
                    f"| {r['n_human']} |" for r in hr.iter_rows(named=True)] + [""]
    if notes:
        out += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    return "\n".join(out)
