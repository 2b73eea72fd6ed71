"""evaluate recording: metric bars per model, the Table-1 runs, and the report.

Per map (at most ``max_maps``; pooled ``test_demo = all`` rows):

* ``/bars/<map>/<metric>/<model>``: one bar per model with a value, at x = 0,
  1, ... in ``schemas.evaluate.MODEL_NAMES`` order, in the model's named colour
  (``MODEL_STYLE``), so a bar chart per metric compares the models with the
  baselines at a glance; ``/docs/metrics/<map>``: the colour key and the values;
* ``/docs/table1/<map>``: the Table-1 analogue, one row per (model, task):
  seconds per spawn point SP1-SP4, ``-`` when unsolved, and the human's time;
* ``/world/<map>/paper/<model>/t<task>s<spawn>/{path,human_path,goals}``: the
  paper protocol's runs (one bot per task, SP 1-4), the potential field's failures
  first, against the held-out demonstration, on the map's waypoints (``test_demo =
  paper`` in ``evaluate.waypoints``): where a task's bot went wrong;
* ``/world/<map>/paper/fields/t<task>/s<situation>``: the potentials of a task whose
  field bot failed (``evaluate.potentials``), per situation (items taken so far), one
  point per waypoint coloured and sized by its rank in the field; each failed run's view
  shows the field of the situation it failed in;
* ``/world/<map>/runs/<fold>/<model>/t<task>/{path,human_path,goals}``: the
  agent's waypoint path (orange) against the human's (white) for the same
  pickups, goals numbered in order, for at most ``max_runs`` runs from the
  human's own start (``spawn`` 0), on the fold's refit waypoints
  (``evaluate.waypoints``, drawn grey under ``/world/<map>/folds/<fold>``);
* ``/docs/report``: the stage's ``report.md``.
* ``/world/<map>/level``: the map's geometry from the ``world`` stage, when its
  BSP was given (:func:`stages.views.worldmesh.world_mesh`; nothing otherwise).
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import recording as R
from schemas.evaluate import AGENTS, ALL, METRICS_NAMES, MODEL_NAMES

from . import path, tables, xyz
from .worldmesh import world_mesh

MAX_MAPS = 4
MAX_RUNS = 8
SPAWNS = (0, 1, 2, 3, 4)   # 0: the human's own start of the task; 1-4: SP 1-4
HUMAN, BOT, GOAL = (235, 235, 235), (255, 140, 30), (250, 220, 40)


# A named colour per model, so the bar charts need no legend (rerun's legend
# shows whole entity paths and hides the bars); the key is in the metrics doc.
MODEL_STYLE = {
    "graph": ((235, 185, 40), "yellow"), "graph2": ((255, 230, 140), "cream"),
    "kernel": ((90, 200, 230), "sky"), "uniform": ((150, 90, 230), "purple"),
    "frequency": ((70, 200, 100), "green"), "eq4": ((225, 60, 60), "red"),
    "eq4_fit": ((255, 150, 150), "pink"),
    "state_only": ((60, 120, 230), "blue"), "prev_only": ((170, 210, 50), "lime"),
    "prior": ((215, 80, 200), "magenta"), "potential_field": ((60, 200, 170), "teal"),
    "bayes": ((240, 140, 50), "orange"), "random_walk": ((120, 120, 130), "grey"),
    "pheromone_only": ((180, 140, 100), "brown"), "shortest_path": ((245, 245, 245), "white"),
    "ppm": ((200, 160, 0), "gold"), "bc": ((40, 80, 200), "navy"),
    "bc_action": ((250, 110, 90), "coral"), "entropy_rate": ((128, 128, 0), "olive"),
}


def model_colors() -> dict[str, np.ndarray]:
    return {m: np.array(MODEL_STYLE.get(m, ((200, 200, 200), ""))[0], np.uint8)
            for m in MODEL_NAMES}


def pooled(metrics: pl.DataFrame, m: str) -> pl.DataFrame:
    """A map's pooled rows (``test_demo = all``), else the mean over its folds."""
    mm = metrics.filter(pl.col("map") == m)
    pool = mm.filter(pl.col("test_demo") == ALL)
    if len(pool):
        return pool
    return mm.group_by(["metric", "model"]).agg(pl.col("value").mean(), pl.col("steps").sum())


def table1(runs: pl.DataFrame, m: str) -> str:
    """Markdown Table 1: per model and task, seconds from the human's own start and
    from SP1..SP4, '-' when not solved (empty: not run)."""
    r = runs.filter(pl.col("map") == m)
    if not len(r):
        return f"## {m}\nno runs"
    if "protocol" not in r.columns:
        r = r.with_columns(protocol=pl.lit("held_out"))
    cell = pl.when(pl.col("solved").fill_null(False)).then(
        pl.col("time_s").round(1).cast(pl.String)).otherwise(pl.lit("-"))
    r = r.with_columns(cell.alias("cell"))
    lines = [f"## {m}: time to reach all goals in order (s), '-' = not within the limit", "",
             "| protocol | model | fold | task | goals | "
             + " | ".join("own" if s == 0 else f"SP{s}" for s in SPAWNS) + " | human |",
             "|---|---|---|---:|---:|" + "---:|" * (len(SPAWNS) + 1)]
    keys = ["protocol", "model", "test_demo", "task"]
    for (protocol, model, demo, task), g in r.sort(keys).group_by(keys, maintain_order=True):
        by = dict(zip(g["spawn"].to_list(), g["cell"].to_list()))
        goals = g["goals"][0]
        human = g["human_s"].drop_nulls()
        lines.append(f"| {protocol} | {model} | {R.short_id(demo)} | {task} | "
                     f"{len(goals) if goals is not None else 0} | "
                     + " | ".join(by.get(s, "") for s in SPAWNS)
                     + (f" | {human[0]:.1f} |" if len(human) else " | |"))
    solved = r["solved"].fill_null(False).mean()
    lines.append(f"\nsolved: {solved:.0%} of {len(r)} runs")
    return "\n".join(lines)


def metrics_doc(df: pl.DataFrame, m: str) -> str:
    """Markdown: the colour key, then one row per (metric, model) with its steps."""
    key = " · ".join(f"{x} = {MODEL_STYLE[x][1]}" for x in MODEL_NAMES if x in MODEL_STYLE)
    lines = [f"## {m}: held-out metrics", "", f"Bar colours: {key}", "",
             "| metric | model | value | steps |", "|---|---|---:|---:|"]
    order = {x: i for i, x in enumerate(MODEL_NAMES)}
    for metric in METRICS_NAMES:
        sub = df.filter(pl.col("metric") == metric).to_dicts()
        for r in sorted(sub, key=lambda r: order.get(r["model"], len(order))):
            v = r["value"]
            lines.append(f"| {metric} | {r['model']} | {'' if v is None else f'{v:.3g}'} | "
                         f"{r.get('steps') or ''} |")
    lines.append("\n*_nll in bits/step (lower is better); *_top1 and table1_solved are shares; "
                 "table1_time_ratio is bot / human time; visit_jsd in bits (lower = closer to the humans).")
    return "\n".join(lines)


def _log_bars(rec: R.Recording, m: str, df: pl.DataFrame) -> dict[str, list[str]]:
    """One bar per model at x = 0, 1, ... in ``MODEL_NAMES`` order; returns metric -> models."""
    colors = model_colors()
    shown: dict[str, list[str]] = {}
    for metric in METRICS_NAMES:
        sub = df.filter(pl.col("metric") == metric)
        ok = {model: v for model, v in sub.select(["model", "value"]).iter_rows()
              if model in colors and v is not None and np.isfinite(v)}
        models = [x for x in MODEL_NAMES if x in ok]
        for i, model in enumerate(models):
            rec.bars_at(path("bars", m, metric, model), [i], [ok[model]], color=colors[model])
        if models:
            shown[metric] = models
    rec.document(path("docs", "metrics", m), metrics_doc(df, m))
    return shown


def pick_runs(runs: pl.DataFrame, m: str, n: int) -> pl.DataFrame:
    """Runs to draw: from the human's own start (spawn 0) where there are such, else SP1;
    the waypoint agent first, then the others; at most ``n``."""
    r = runs.filter(pl.col("map") == m)
    if "protocol" in r.columns:
        r = r.filter(pl.col("protocol") == "held_out")
    if not {"path", "human_path"} <= set(r.columns) or not len(r):
        return r.head(0)
    spawn = 0 if (r["spawn"] == 0).any() else 1
    order = {x: i for i, x in enumerate(AGENTS)}
    r = r.filter(pl.col("spawn") == spawn).with_columns(
        pl.col("model").replace_strict(order, default=len(order), return_dtype=pl.Int32).alias("_o"))
    return r.sort(["_o", "test_demo", "task"]).drop("_o").head(n)


def pick_paper(runs: pl.DataFrame, m: str, n: int) -> pl.DataFrame:
    """The paper protocol's potential-field runs to draw: the failed ones first, at most ``n``."""
    if "protocol" not in runs.columns:
        return runs.head(0)
    r = runs.filter((pl.col("map") == m) & (pl.col("protocol") == "paper")
                    & (pl.col("model") == "potential_field"))
    return r.sort(["solved", "task", "spawn"]).head(n).with_columns(test_demo=pl.lit("paper"))


def _fold_lut(wps: pl.DataFrame, m: str, demo: str) -> np.ndarray:
    """(max id + 2, 3) coordinates of a fold's refit waypoints; the last row is NaN."""
    w = wps.filter((pl.col("map") == m) & (pl.col("test_demo") == demo))
    ids = w["waypoint"].to_numpy()
    lut = np.full((int(ids.max(initial=-1)) + 2, 3), np.nan, np.float32)
    lut[ids] = xyz(w.to_arrow())
    return lut


def _log_fields(rec: R.Recording, m: str, runs: pl.DataFrame, wps: pl.DataFrame,
                pots: pl.DataFrame | None) -> dict[tuple[int, int], str]:
    """The fields of the drawn paper runs' tasks, one point cloud per (task, situation);
    returns their entity paths. The potentials of eq. 1 span decades near a source, so
    colour and size follow the rank of a waypoint's potential in its field."""
    out: dict[tuple[int, int], str] = {}
    if pots is None or not len(runs) or not len(pots):
        return out
    lut = _fold_lut(wps, m, "paper")
    mine = pots.filter((pl.col("map") == m) & pl.col("task").is_in(runs["task"].unique().implode()))
    for (task, sit), g in mine.sort("task", "situation").group_by(["task", "situation"],
                                                                  maintain_order=True):
        ids = g["waypoint"].to_numpy()
        ok = (ids < len(lut) - 1) & np.isfinite(lut[np.minimum(ids, len(lut) - 1)]).all(axis=1)
        pot = g["potential"].to_numpy()[ok]
        rank = (np.argsort(np.argsort(pot)) / max(len(pot) - 1, 1)) if len(pot) else pot
        entity = path("world", m, "paper", "fields", f"t{task}", f"s{sit}")
        rec.static_points(entity, lut[ids[ok]], colors=R.colormap(rank, 0.0, 1.0, low=0.05),
                          radii=R.ui_radius(1.0 + 4.0 * rank ** 4))
        out[(int(task), int(sit))] = entity
    return out


def _log_paths(rec: R.Recording, m: str, runs: pl.DataFrame, wps: pl.DataFrame,
               fields: dict[tuple[int, int], str] | None = None) -> list[tuple]:
    """Bot (orange) against human (white) waypoint paths, goals in yellow; one entity
    folder per run. Returns (folder, title, camera, the field it failed in or None) per
    run, for the blueprint."""
    folders, luts = [], {}
    for row in runs.iter_rows(named=True):
        demo = row["test_demo"]
        if demo not in luts:
            luts[demo] = _fold_lut(wps, m, demo)
            ok = np.isfinite(luts[demo]).all(axis=1)
            rec.static_points(path("world", m, "folds", R.short_id(demo), "waypoints"),
                              luts[demo][ok], colors=[(110, 110, 120)], radii=R.ui_radius(1.5))
        lut = luts[demo]
        base = (path("world", m, "paper", row["model"], f"t{row['task']}s{row['spawn']}")
                if demo == "paper" else
                path("world", m, "runs", R.short_id(demo), row["model"], f"t{row['task']}"))
        for who, color in (("human_path", HUMAN), ("path", BOT)):
            idx = np.asarray(row[who] or [], np.int64)
            idx = np.where((idx >= 0) & (idx < len(lut) - 1), idx, -1)
            if len(idx) > 1:
                rec.static_strips(f"{base}/{who}", [lut[idx]], colors=[color],
                                  radii=R.ui_radius(1.0 if who == "path" else 2.0))
        goals = np.asarray(row["goals"] or [], np.int64)
        goals = np.where((goals >= 0) & (goals < len(lut) - 1), goals, -1)
        if len(goals):
            rec.static_points(f"{base}/goals", lut[goals], colors=[GOAL], radii=R.ui_radius(6),
                              labels=[str(i + 1) for i in range(len(goals))])
        solved = "solved" if row["solved"] else f"{row['goals_reached']}/{len(goals)} goals"
        where = f"SP {row['spawn']}" if demo == "paper" else R.short_id(demo)
        failed_in = None if row["solved"] else (fields or {}).get((row["task"], row["goals_reached"]))
        folders.append((base, f"{row['model']} task {row['task']} ({where}): {solved}",
                        R.eye_over(lut[np.isfinite(lut).all(axis=1)]), failed_in))
    return folders


def log(ctx, rec: R.Recording, params=None, *, max_maps: int = MAX_MAPS,
        max_runs: int = MAX_RUNS) -> None:
    """Log metric bars, Table 1, run paths and the report (bounds: defaults above)."""
    metrics = pl.from_arrow(ctx.table("evaluate", "metrics"))
    runs = pl.from_arrow(ctx.table("evaluate", "runs"))
    wps = tables(ctx, "evaluate", ["waypoints"]).get("waypoints")
    wps = pl.from_arrow(wps) if wps is not None else None
    pots = tables(ctx, "evaluate", ["potentials"]).get("potentials")
    pots = pl.from_arrow(pots) if pots is not None else None
    # maps whose numbers rest on most held-out steps first
    steps = metrics.group_by("map").agg(pl.col("steps").sum()).sort(
        ["steps", "map"], descending=[True, False], nulls_last=True)["map"].to_list()
    maps = (steps + sorted(set(runs["map"].to_list()) - set(steps)))[:max_maps]
    per_map = {}
    for m in maps:
        bars = _log_bars(rec, m, pooled(metrics, m))
        rec.document(path("docs", "table1", m), table1(runs, m))
        drawn = [] if wps is None else _log_paths(rec, m, pick_runs(runs, m, max_runs), wps)
        chosen = pick_paper(runs, m, max_runs)
        fields = {} if wps is None else _log_fields(rec, m, chosen, wps, pots)
        paper = [] if wps is None else _log_paths(rec, m, chosen, wps, fields)
        world_mesh(ctx, rec, m)
        per_map[m] = (bars, drawn, paper)
    try:
        report = ctx.files("evaluate") / "report.md"
        if report.is_file():
            rec.document("/docs/report", report.read_text())
    except (KeyError, TypeError):
        pass
    rec.set_blueprint(blueprint(per_map))


def blueprint(per_map: dict[str, tuple]):
    """Per map: tabs of metric bar charts (models coloured as keyed in the metrics
    table) and of bot-vs-human run paths (both protocols), beside the metrics, Table 1
    and the report."""
    tabs = []
    for m, (metrics, drawn, paper) in per_map.items():
        bars = [R.view_bars(path("bars", m, metric), legend=False, name=metric)
                for metric in metrics]
        left = [R.grid(*bars, columns=3, name="metrics")] if bars else []
        if drawn:
            fold = drawn[0][0].split("/runs/")[1].split("/")[0]
            context = path("world", m, "folds", fold, "waypoints")
            views = [R.view_3d(base, name=title, contents=[f"{base}/**", context,
                                                                 path("world", m, "level")], eye=eye)
                     for base, title, eye, _field in drawn]
            left.append(R.grid(*views, columns=2, name="runs: agent (orange) vs human (white)"))
        if paper:
            context = path("world", m, "folds", R.short_id("paper"), "waypoints")
            views = [R.view_3d(base, name=title + (" (its field there)" if field_ else ""),
                               contents=[f"{base}/**", field_ or context, path("world", m, "level")],
                               eye=eye)
                     for base, title, eye, field_ in paper]
            left.append(R.grid(*views, columns=2, name="paper protocol: a task's bot (orange) vs "
                                                       "the held-out demonstration (white)"))
        docs = R.tabs(R.view_doc(path("docs", "metrics", m), name="metrics"),
                      R.view_doc(path("docs", "table1", m), name="Table 1"),
                      R.view_doc("/docs/report", name="report"))
        main = R.tabs(*left) if left else R.view_doc("/docs/report")
        tabs.append(R.row(main, docs, shares=[3, 2], name=m))
    root = (tabs[0] if len(tabs) == 1 else R.tabs(*tabs)) if tabs else R.view_doc("/docs/report")
    return R.layout(root, timeline=None)
