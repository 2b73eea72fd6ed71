"""The evaluate stage end to end on planted corridors (MemoryContext), answers by hand."""

from __future__ import annotations

import dataclasses

import math

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from pipeline.schema import conform
from pipeline.testing import MemoryContext
from schemas import evaluate as schema
from schemas.cluster import ASSIGNMENTS
from stages import evaluate as E
from stages import graph
from tests.helpers.params import PARAMS
from tests.helpers.planted import walk

EPS = E.Params().eps
# a fixed smoothing strength, so the numbers below follow by hand
FIXED = {**PARAMS, "graph": graph.Params(alpha=1.0)}


def cluster_tables(assign: pl.DataFrame, n: int = 10) -> dict[str, pa.Table]:
    ids = np.arange(n, dtype=np.int32)
    pos = {"x": ids * 100.0, "y": np.zeros(n), "z": np.zeros(n)}
    m = [assign["map"][0]] * n
    return {
        "assignments": assign.select(ASSIGNMENTS.names).to_arrow(),
        "waypoints": pl.DataFrame({"map": m, "waypoint": ids, **pos, "wins": np.ones(n)}).to_arrow(),
        "states": pl.DataFrame({"map": m, "state": ids, **pos, "has_weapon": np.zeros(n),
                                "armor": np.zeros(n), "wins": np.ones(n)}).to_arrow(),
        "situations": pl.DataFrame({"map": m[:1], "situation": [0], "health": [100.0],
                                    "armor": [0.0], "wins": [1]}).to_arrow(),
    }


def extract_tables(assign: pl.DataFrame, k: int = 2) -> dict[str, pa.Table]:
    """extract.states / actions / primitives for planted frames; the action is the
    walk's primitive (1 when about to leave a node) as a distinct motion."""
    states = assign.select("demo_id", "client", "frame", "map", "time_s", "segment", "x", "y", "z",
                           pl.lit(100, pl.Int16).alias("health"), pl.lit(0, pl.Int16).alias("armor"),
                           pl.lit([], pl.List(pl.String)).alias("inventory"),
                           pl.lit(False).alias("has_weapon"), "alive")
    a = assign.select("demo_id", "client", "frame", pl.col("primitive").cast(pl.Float32).alias("yaw"),
                      pl.lit(0.0, pl.Float32).alias("pitch"),
                      (pl.col("primitive") * 300.0).cast(pl.Float32).alias("forward"),
                      pl.lit(0.0, pl.Float32).alias("side"), pl.lit(0.0, pl.Float32).alias("up"),
                      pl.lit(False).alias("terminal"))
    return {"states": states.to_arrow(), "actions": a.to_arrow(),
            "primitives": pa.table({"primitive": pa.array(range(k), pa.int32())})}


def events(rows) -> pa.Table:
    """ingest.events rows (demo, client, frame, kind, item[, text])."""
    rows = [(*r, None) if len(r) == 5 else r for r in rows]
    return pl.DataFrame(rows, schema={"demo_id": pl.String, "client": pl.Int16, "frame": pl.Int32,
                                      "kind": pl.String, "item": pl.String, "text": pl.String},
                        orient="row").to_arrow()


def corridor_demos(n_demos: int = 3, extra: pl.DataFrame | None = None) -> pl.DataFrame:
    parts = [walk(f"d{d}", list(range(10)), segment=10 * d + w, start_frame=1000 * w)
             for d in range(n_demos) for w in range(2)]
    a = pl.concat(parts + ([extra] if extra is not None else []))
    return a.with_columns(alive=pl.lit(True))


def pickups_of(a: pl.DataFrame) -> list[tuple]:
    """Every walk picks up a Shotgun entering node 3 and a Railgun entering node 6."""
    first = a.group_by("demo_id", "client", "segment").agg(pl.col("frame").min())
    out = []
    for d, c, _s, f in first.iter_rows():
        out += [(d, c, f + 9, "pickup", "Shotgun"), (d, c, f + 18, "pickup", "Railgun")]
    return sorted(out)


def stage_context(assign: pl.DataFrame, params=FIXED, pickups=True) -> MemoryContext:
    demos = assign.select("demo_id").unique().sort("demo_id").with_columns(
        path=pl.col("demo_id") + ".dm2")
    return MemoryContext({"cluster": cluster_tables(assign), "extract": extract_tables(assign),
                          "ingest": {"demos": demos.to_arrow(),
                                     "events": events(pickups_of(assign) if pickups else [])}},
                         params=params)


def run_stage(assign: pl.DataFrame, **params):
    params.setdefault("min_demo_frames", 0)   # planted demos are short; judge every demo
    params.setdefault("bootstrap", 200)
    ctx = stage_context(assign)
    out = E.run(ctx, E.Params(**params))
    return {k: pl.from_arrow(v) for k, v in out.items()}, ctx


def value(metrics: pl.DataFrame, metric: str, model: str, demo: str = schema.ALL) -> pl.DataFrame:
    return metrics.filter((pl.col("metric") == metric) & (pl.col("model") == model)
                          & (pl.col("test_demo") == demo))


@pytest.fixture(scope="module")
def corridor_run():
    return run_stage(corridor_demos())


def test_outputs_conform_and_use_the_contract_names(corridor_run):
    out, ctx = corridor_run
    for name, sch in schema.TABLES.items():
        conform(out[name].to_arrow(), sch, name)
    m = out["metrics"]
    assert set(m["metric"]) <= set(schema.METRICS_NAMES) and set(m["model"]) <= set(schema.MODEL_NAMES)
    assert {"kernel", "graph2", "eq4_fit", *schema.AGENTS} <= set(m["model"])
    assert set(m["test_demo"]) == {"d0", "d1", "d2", schema.ALL}
    assert "report.md" in ctx.written
    wp = out["waypoints"].select("test_demo", "waypoint")
    used = out["runs"].select("test_demo", pl.col("path").alias("waypoint")).explode("waypoint")
    assert used.join(wp, on=["test_demo", "waypoint"], how="anti").height == 0


def test_corridor_next_waypoint_by_hand(corridor_run):
    m = corridor_run[0]["metrics"]
    # support of a corridor node: its neighbours (reach 1.5 x 100 qu); kernel 1/2 each way.
    # Training (2 demos x 2 walks) counts 4 forward moves per node: with alpha = 1,
    # P(forward) = (4 + 1/2) / 5 = 0.9 inside, 1 at node 0 (one neighbour)
    f = lambda p: -math.log2((1 - EPS) * p + EPS / 9)  # noqa: E731
    g = value(m, "next_waypoint_nll", "graph")
    assert g["steps"][0] == 3 * 2 * 9
    assert g["value"][0] == pytest.approx((f(1.0) + 8 * f(0.9)) / 9)
    assert value(m, "next_waypoint_top1", "graph")["value"][0] == 1.0
    k = value(m, "next_waypoint_nll", "kernel")["value"][0]
    assert k == pytest.approx((f(1.0) + 8 * f(0.5)) / 9)
    assert value(m, "next_waypoint_top1", "kernel")["value"][0] == pytest.approx((1 + 8 * 0.5) / 9)
    c = corridor_run[0]["comparisons"]
    v = c.filter((pl.col("metric") == "next_waypoint_nll") & (pl.col("model") == "graph")
                 & (pl.col("baseline") == "kernel"))
    assert v["verdict"][0] == "better"


def test_corridor_actions_by_hand(corridor_run):
    m = corridor_run[0]["metrics"]
    # per walk 30 frames: the first has no predecessor, the last run of 3 no later state
    assert value(m, "action_nll", "eq4")["steps"][0] == 3 * 2 * 26
    # primitives: 0 while dwelling, 1 when leaving; after a 0 comes 0 or 1 (1 : 1 per
    # dwell of 3), after a 1 always a 0. prev_only knows that; the prior does not
    prev = value(m, "action_nll", "prev_only")["value"][0]
    prior = value(m, "action_nll", "prior")["value"][0]
    assert prev < prior < 1.0
    for model in ("eq4", "eq4_fit", "state_only", "prev_only", "prior"):
        top1 = value(m, "action_top1", model)["value"][0]
        assert 0.0 <= top1 <= 1.0


def test_corridor_table1_by_hand(corridor_run):
    out = corridor_run[0]
    runs = out["runs"]
    # each held-out walk: one task (Shotgun at 3, Railgun at 6); every walk starts at node 0,
    # so the data shows one spawn point: SP 0 and SP 1, for each of the five agents
    assert set(runs["model"]) == set(schema.AGENTS)
    assert set(runs["protocol"]) == {"held_out", "paper"}
    runs = runs.filter(pl.col("protocol") == "held_out")
    assert runs.height == 3 * 2 * 2 * 5
    assert set(runs["spawn"]) == {0, 1}
    assert all(g == ["Shotgun", "Railgun"] for g in runs["goal_items"].to_list())
    assert out["spawns"]["source"].unique().to_list() == ["respawn"]
    sp = runs.filter(pl.col("model") == "shortest_path")
    assert sp["solved"].all()
    # six 100-qu moves at the humans' 1000 qu/s, against the human's 1.8 s
    assert np.allclose(sp["time_s"].to_numpy(), 0.6) and np.allclose(sp["human_s"].to_numpy(), 1.8)
    ratio = value(out["metrics"], "table1_time_ratio", "shortest_path")
    assert ratio["value"][0] == pytest.approx(1 / 3)
    pf = runs.filter(pl.col("model") == "potential_field")
    assert pf["solved"].all()   # the field of the one situation climbs the corridor
    # the default bayes rows walk the paper's P(s'|s), and the folds and the report say so
    assert out["folds"]["bayes_forward"].to_list() == ["graph"] * 3
    report = corridor_run[1].written["report.md"]
    report = report.decode() if isinstance(report, bytes) else report
    assert "P(s'|s): graph (the paper’s state graph) in 3 of 3 folds" in report


def test_corridor_paper_protocol_by_hand(corridor_run):
    out = corridor_run[0]
    runs = out["runs"].filter(pl.col("protocol") == "paper")
    # all six walks demonstrate one task (Shotgun at 3, then Railgun at 6): the last walk is
    # held out, its bot learns the other five; the walks show one spawn point (node 0), SP 1
    assert runs.height == 5 and set(runs["spawn"]) == {1}
    assert not runs["in_sample"].any() and runs["demonstrations"].unique().to_list() == [5]
    assert runs["test_demo"].unique().to_list() == ["d2"]
    assert runs.filter(pl.col("model").is_in(["potential_field", "shortest_path"]))["solved"].all()
    ratio = value(out["metrics"], "table1_paper_time_ratio", "shortest_path")
    assert ratio["value"][0] == pytest.approx(0.6 / 1.8)   # six moves at 1000 qu/s against 1.8 s
    solved = value(out["metrics"], "table1_paper_solved", "potential_field")
    assert solved["value"][0] == 1.0 and solved["steps"][0] == 1
    assert out["potentials"].height == 0   # no field bot failed: no field kept for the recording


def test_a_failed_paper_task_keeps_its_field_per_situation():
    # 0.3 s is three moves: the bot cannot reach the Shotgun (node 3), so the task fails, and
    # its field is kept, in each situation (before the Shotgun, after it), at every waypoint
    out, _ctx = run_stage(corridor_demos(), limit_s=0.3, learning_curve=False, free_play=False)
    paper = out["runs"].filter(pl.col("protocol") == "paper")
    assert not paper.filter(pl.col("model") == "potential_field")["solved"].any()
    pots = out["potentials"]
    assert set(pots["task"]) == {0} and set(pots["situation"]) == {0, 1}
    n = out["waypoints"].filter(pl.col("test_demo") == "paper").height
    assert pots.group_by("situation").len()["len"].to_list() == [n, n]
    # each situation's field peaks at its goal: the Shotgun's spot first, then the Railgun's
    goals = paper["goals"][0].to_list()
    top = pots.sort("potential", descending=True).group_by("situation", maintain_order=True).first()
    assert dict(top.select("situation", "waypoint").iter_rows()) == {0: goals[0], 1: goals[1]}


def test_paper_protocol_keeps_the_held_out_demonstration_out_of_every_fit(monkeypatch):
    from stages.evaluation import paper

    fields, policies = [], []
    patterns_of, tables_for = paper.task_patterns, paper.tables_for
    monkeypatch.setattr(paper, "task_patterns",
                        lambda task, m: fields.append(task) or patterns_of(task, m))
    monkeypatch.setattr(paper, "tables_for",
                        lambda rows, *a, **k: policies.append(rows) or tables_for(rows, *a, **k))
    extra = walk("d3", [0, 1, 2, 3, 4, 5, 6, 7], segment=99, start_frame=5000)  # a third walk
    out, _ctx = run_stage(corridor_demos(extra=extra))
    assert len(fields) == len(policies) == 1
    held = fields[0].held_out
    shown = {(d.demo_id, d.segment) for d in fields[0].train}
    assert (held.demo_id, held.segment) not in shown and len(shown) == 6
    seen = policies[0].select("demo_id", "segment").unique().rows()
    assert (held.demo_id, held.segment) not in seen and set(seen) == shown
    assert out["runs"].filter(pl.col("protocol") == "paper")["test_demo"].unique().to_list() == [held.demo_id]


def test_a_demo_without_pickups_yields_no_task_and_the_report_says_so():
    a = corridor_demos()
    ctx = stage_context(a, pickups=False)
    out = E.run(ctx, E.Params(min_demo_frames=0, bootstrap=100))
    assert out["runs"].num_rows == 0
    assert "no item pickups" in ctx.written["report.md"].decode()


def test_a_degenerate_map_does_not_stop_the_others():
    still = walk("s0", [0], dwell=50, map_name="still").with_columns(alive=pl.lit(True))
    a = pl.concat([corridor_demos(), still])
    ctx = stage_context(a)
    t = ctx._tables["cluster"]
    for name in ("waypoints", "states", "situations"):
        x = pl.from_arrow(t[name])
        t[name] = pl.concat([x, x.head(1).with_columns(map=pl.lit("still"))]).to_arrow()
    out = {k: pl.from_arrow(v) for k, v in E.run(ctx, E.Params(min_demo_frames=0, bootstrap=100)).items()}
    assert value(out["metrics"], "next_waypoint_top1", "graph")["value"][0] == 1.0
    still_rows = out["metrics"].filter((pl.col("map") == "still")
                                       & (pl.col("metric") == "next_waypoint_nll"))
    assert still_rows["steps"].sum() == 0


@pytest.mark.slow
def test_same_seed_same_tables_and_report():
    a, ca = run_stage(corridor_demos(), seed=3)
    b, cb = run_stage(corridor_demos(), seed=3)
    for k in a:
        assert a[k].equals(b[k]), k
    assert ca.written["report.md"] == cb.written["report.md"]


def test_a_single_demo_map_is_split_by_tails():
    fwd, back = list(range(10)), list(range(9, -1, -1))
    solo = pl.concat([walk("solo", fwd if s % 2 == 0 else back, segment=s, start_frame=100 * s)
                      for s in range(4)]).with_columns(alive=pl.lit(True))
    out, _ = run_stage(solo)
    m = out["metrics"]
    assert set(m["split"]) == {"tail"}
    # 20% of each 30-frame walk = its last 6 frames = two nodes: one move per walk held out
    g = value(m, "next_waypoint_top1", "graph", "solo")
    assert g["steps"][0] == 4


def test_a_folds_cost_counts_its_refit_its_curve_and_its_table1_runs():
    from types import SimpleNamespace

    from stages.evaluation import splits as S
    from stages.evaluation.fold import FoldJob

    p, source = E.Params(), SimpleNamespace(folds=2)
    frames, demos = {"a": 100, "b": 300, "c": 200}, {"a", "b", "c"}
    fold = FoldJob(("m", 0, ("a",), S.FOLDS), source, p, None, False)
    # no pickup held out: the refit on b and c only
    assert E._cost(fold, frames, demos, {}) == 500
    # 7 pickups: 3 tasks of up to 3 goals, each run from 1 + 4 starts by 5 agents
    assert E._cost(fold, frames, demos, {"a": 7}) == 500 + E.RUN_FRAMES * 3 * 5 * 5
    # the map's budget of 40 tasks over its 2 folds caps them at 20; the curve refits again
    curve = dataclasses.replace(fold, with_curve=True)
    assert E._cost(curve, frames, demos, {"a": 300}) == 1000 + E.RUN_FRAMES * 20 * 5 * 5
    # a one-demo map: its tails are held out, so are a fifth of its pickups
    tail = FoldJob(("m", 0, ("a",), S.TAIL), source, p, None, False)
    assert E._cost(tail, {"a": 1000}, {"a"}, {"a": 30}) == 800 + E.RUN_FRAMES * 2 * 5 * 5
