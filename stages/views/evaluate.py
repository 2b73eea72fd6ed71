"""evaluate recording: metric bars per model, the Table-1 runs, and the report.

Per map (at most ``max_maps``; pooled ``test_demo = all`` rows):

* ``/bars/<map>/<metric>/<model>``: one bar per model at x = its index in
  ``schemas.evaluate.MODEL_NAMES``, coloured per model, so a bar chart view per
  metric compares the models with the baselines at a glance (legend = entity);
* ``/docs/table1/<map>``: the Table-1 analogue, one row per (model, task):
  seconds per spawn point SP1-SP4, ``-`` when unsolved, and the human's time;
* ``/world/<map>/runs/...``: bot path against human path per task, drawn only
  if ``runs`` carries waypoint lists ``path`` and ``human_path`` (at most
  ``max_runs``), on the graph stage's node coordinates;
* ``/docs/report``: the stage's ``report.md``.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import recording as R
from schemas.evaluate import ALL, METRICS_NAMES, MODEL_NAMES

from . import path, tables, xyz

MAX_MAPS = 4
MAX_RUNS = 8
SPAWNS = (1, 2, 3, 4)
HUMAN, BOT = (235, 235, 235), (255, 140, 30)


def model_colors() -> dict[str, np.ndarray]:
    return dict(zip(MODEL_NAMES, R.palette(np.arange(len(MODEL_NAMES)))))


def pooled(metrics: pl.DataFrame, m: str) -> pl.DataFrame:
    """A map's pooled rows (``test_demo = all``), else the mean over its folds."""
    mm = metrics.filter(pl.col("map") == m)
    pool = mm.filter(pl.col("test_demo") == ALL)
    if len(pool):
        return pool
    return mm.group_by(["metric", "model"]).agg(pl.col("value").mean(), pl.col("steps").sum())


def table1(runs: pl.DataFrame, m: str) -> str:
    """Markdown Table 1: per model and task, seconds from SP1..SP4 or '-'."""
    r = runs.filter(pl.col("map") == m)
    if not len(r):
        return f"## {m}\nno runs"
    cell = pl.when(pl.col("solved").fill_null(False)).then(
        pl.col("time_s").round(1).cast(pl.String)).otherwise(pl.lit("-"))
    r = r.with_columns(cell.alias("cell"))
    lines = [f"## {m}: time to reach all goals in order (s), '-' = not within the limit", "",
             "| model | fold | task | goals | " + " | ".join(f"SP{s}" for s in SPAWNS) + " | human |",
             "|---|---|---:|---:|" + "---:|" * (len(SPAWNS) + 1)]
    keys = ["model", "test_demo", "task"]
    for (model, demo, task), g in r.sort(keys).group_by(keys, maintain_order=True):
        by = dict(zip(g["spawn"].to_list(), g["cell"].to_list()))
        goals = g["goals"][0]
        human = g["human_s"].drop_nulls()
        lines.append(f"| {model} | {R.short_id(demo)} | {task} | {len(goals) if goals is not None else 0} | "
                     + " | ".join(by.get(s, "") for s in SPAWNS)
                     + (f" | {human[0]:.1f} |" if len(human) else " | |"))
    solved = r["solved"].fill_null(False).mean()
    lines.append(f"\nsolved: {solved:.0%} of {len(r)} runs")
    return "\n".join(lines)


def _log_bars(rec: R.Recording, m: str, df: pl.DataFrame) -> list[str]:
    colors = model_colors()
    shown = []
    for metric in METRICS_NAMES:
        sub = df.filter(pl.col("metric") == metric)
        if not len(sub):
            continue
        shown.append(metric)
        for model, value in sub.select(["model", "value"]).iter_rows():
            if model not in colors or value is None or not np.isfinite(value):
                continue
            rec.bars_at(path("bars", m, metric, model), [MODEL_NAMES.index(model)], [value],
                        color=colors[model])
    return shown


def _log_paths(rec: R.Recording, m: str, runs: pl.DataFrame, nodes: pl.DataFrame, n: int) -> None:
    if not {"path", "human_path"} <= set(runs.columns) or not len(nodes):
        return
    ids = nodes["waypoint"].to_numpy()
    lut = np.full((int(ids.max()) + 2, 3), np.nan, np.float32)
    lut[ids] = xyz(nodes.to_arrow())
    r = runs.filter((pl.col("map") == m) & (pl.col("spawn") == 1)).head(n)
    for row in r.iter_rows(named=True):
        base = path("world", m, "runs", row["model"], f"t{row['task']}")
        for who, color in (("human_path", HUMAN), ("path", BOT)):
            idx = np.asarray(row[who] or [], np.int64)
            idx = np.where((idx >= 0) & (idx < len(lut) - 1), idx, -1)
            if len(idx) > 1:
                rec.static_strips(f"{base}/{who}", [lut[idx]], colors=[color], radii=3.0)


def log(ctx, rec: R.Recording, params=None, *, max_maps: int = MAX_MAPS,
        max_runs: int = MAX_RUNS) -> None:
    """Log metric bars, Table 1 and the report (bounds: defaults above)."""
    metrics = pl.from_arrow(ctx.table("evaluate", "metrics"))
    runs = pl.from_arrow(ctx.table("evaluate", "runs"))
    nodes = tables(ctx, "graph", ["nodes"]).get("nodes")
    nodes = pl.from_arrow(nodes) if nodes is not None else pl.DataFrame()
    maps = sorted(set(metrics["map"].to_list()) | set(runs["map"].to_list()))[:max_maps]
    per_map = {}
    for m in maps:
        per_map[m] = _log_bars(rec, m, pooled(metrics, m))
        rec.document(path("docs", "table1", m), table1(runs, m))
        _log_paths(rec, m, runs, nodes.filter(pl.col("map") == m) if len(nodes) else nodes, max_runs)
    try:
        report = ctx.files("evaluate") / "report.md"
        if report.is_file():
            rec.document("/docs/report", report.read_text())
    except (KeyError, TypeError):
        pass
    rec.set_blueprint(blueprint(per_map))


def blueprint(per_map: dict[str, list[str]]):
    """Per map: a grid of metric bar charts (models side by side) beside Table 1."""
    tabs = []
    for m, metrics in per_map.items():
        bars = [R.view_bars(path("bars", m, metric), name=metric) for metric in metrics]
        left = R.grid(*bars, columns=3) if bars else R.view_doc("/docs/report")
        tabs.append(R.row(left, R.tabs(R.view_doc(path("docs", "table1", m), name="Table 1"),
                                       R.view_doc("/docs/report", name="report")),
                          shares=[3, 2], name=m))
    root = (tabs[0] if len(tabs) == 1 else R.tabs(*tabs)) if tabs else R.view_doc("/docs/report")
    return R.layout(root, timeline=None)
