"""arena recording: the bots' paths in the game against the humans', Table 1, humanness.

Per map (at most ``max_maps``):

* ``/world/<map>/human``: the humans' paths on the map (white, downsampled to
  ``max_points`` per map), ``/world/<map>/items`` and ``/spawns`` from the
  runs' goals and spawn positions;
* ``/world/<map>/runs/r<NNN>``: each run's path (green: solved, orange: not),
  static, and ``/world/<map>/bot`` the bot's position on the ``time`` timeline
  (each run starts at 0: the runs replay on top of each other);
* ``/docs/arena/<map>``: the in-game Table 1 (seconds per task and spawn,
  ``-`` unsolved, the reason) and the humanness distances.

The map's mesh is not drawn yet: the BSP reader of the ``world`` stage is not
on this branch.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import recording as R

from . import path

MAX_MAPS = 4
MAX_RUNS = 40
MAX_POINTS = 50_000
HUMAN, SOLVED, FAILED, SPAWN = (235, 235, 235), (80, 220, 90), (255, 140, 30), (90, 160, 255)


def table1_doc(runs: pl.DataFrame, scores: pl.DataFrame, m: str) -> str:
    r = runs.filter(pl.col("map") == m).sort("task", "spawn")
    spawns = sorted(set(r["spawn"].to_list()))
    lines = [f"## {m}: time to pick up every goal in order (game s), '-' = not solved", "",
             "| task | goals | " + " | ".join(f"spawn {s}" for s in spawns) + " | human |",
             "|---:|---|" + "---:|" * (len(spawns) + 1)]
    for (task,), g in r.group_by(["task"], maintain_order=True):
        cells = {s: (f"{t:.1f}" if ok else "-") for s, ok, t in
                 zip(g["spawn"].to_list(), g["solved"].to_list(), g["time_s"].to_list())}
        human = g["human_s"][0]
        lines.append(f"| {task} | {', '.join(g['goal_items'][0])} | "
                     + " | ".join(cells.get(s, "") for s in spawns)
                     + f" | {'' if human is None else f'{human:.1f}'} |")
    lines += ["", f"solved {int(r['solved'].sum())} of {len(r)} runs", "", "### why runs failed", ""]
    lines += [f"- run {x['run']} (task {x['task']}, spawn {x['spawn']}): {x['reason']}"
              for x in r.filter(~pl.col("solved")).iter_rows(named=True)]
    s = scores.filter(pl.col("map") == m)
    lines += ["", "### humanness (bot vs human)", "", "| metric | KS | W1 | bot median | human median |",
              "|---|---:|---:|---:|---:|"]
    for x in s.iter_rows(named=True):
        def fmt(v):
            return "" if v is None else f"{v:.3g}"
        lines.append(f"| {x['metric']} ({x['unit']}) | {fmt(x['ks'])} | {fmt(x['w1'])} | "
                     f"{fmt(x['bot_median'])} | {fmt(x['human_median'])} |")
    return "\n".join(lines)


def log(ctx, rec: R.Recording, params=None, *, max_maps: int = MAX_MAPS, max_runs: int = MAX_RUNS,
        max_points: int = MAX_POINTS) -> None:
    runs = pl.from_arrow(ctx.table("arena", "runs"))
    paths = pl.from_arrow(ctx.table("arena", "paths"))
    scores = pl.from_arrow(ctx.table("arena", "humanness"))
    demos = pl.from_arrow(ctx.table("ingest", "demos", columns=["demo_id", "map"]))
    shown = []
    for m in sorted(set(runs["map"].to_list()))[:max_maps]:
        ids = demos.filter(pl.col("map") == m)["demo_id"]
        human = pl.from_arrow(ctx.table("ingest", "frames", columns=[
            "demo_id", "frame", "valid", "origin_x", "origin_y", "origin_z"])).filter(
            pl.col("demo_id").is_in(ids.to_list()) & pl.col("valid")).sort("demo_id", "frame")
        pts = human.select("origin_x", "origin_y", "origin_z").to_numpy()
        if len(pts):
            strips = [g.select("origin_x", "origin_y", "origin_z").to_numpy()[R.downsample(len(g), max_points)]
                      for _, g in human.group_by("demo_id", maintain_order=True)]
            rec.static_strips(path("world", m, "human"), strips, colors=[HUMAN], radii=R.ui_radius(1.0))
        r = runs.filter(pl.col("map") == m).head(max_runs)
        rec.static_points(path("world", m, "spawns"), r.select("spawn_x", "spawn_y", "spawn_z").to_numpy(),
                          colors=[SPAWN], radii=R.ui_radius(5.0))
        for x in r.iter_rows(named=True):
            p = paths.filter((pl.col("map") == m) & (pl.col("run") == x["run"])).sort("time_s")
            if not len(p):
                continue
            xyz = p.select("x", "y", "z").to_numpy()
            rec.static_strips(path("world", m, "runs", f"r{x['run']:03d}"), [xyz],
                              colors=[SOLVED if x["solved"] else FAILED], radii=R.ui_radius(1.5),
                              labels=[f"task {x['task']} spawn {x['spawn']}"])
            color = np.tile(np.array(SOLVED if x["solved"] else FAILED, np.uint8), (len(xyz), 1))
            rec.points(path("world", m, "bot"), xyz, times=p["time_s"].to_numpy(), colors=color,
                       radii=R.ui_radius(4.0))
        rec.document(path("docs", "arena", m), table1_doc(runs, scores, m))
        shown.append((m, pts if len(pts) else paths.select("x", "y", "z").to_numpy()))
    rec.set_blueprint(blueprint(shown))


def blueprint(per_map: list[tuple[str, np.ndarray]]):
    """Per map: the 3D paths beside the Table-1 document."""
    tabs = [R.row(R.view_3d(path("world", m), name=f"{m}: humans (white), bot runs (green solved, "
                            "orange not)", eye=R.eye_over(pts) if len(pts) else None),
                  R.view_doc(path("docs", "arena", m), name="Table 1 in game"), shares=[3, 2], name=m)
            for m, pts in per_map]
    root = (tabs[0] if len(tabs) == 1 else R.tabs(*tabs)) if tabs else R.view_3d("/world")
    return R.layout(root)
