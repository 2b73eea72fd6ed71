"""The evaluate stage end to end on planted corridors (MemoryContext)."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from pipeline.testing import MemoryContext
from schemas import evaluate as schema
from schemas.cluster import ASSIGNMENTS
from stages import evaluate as E
from tests.stages.helpers import PARAMS
from tests.stages.test_evaluate_planted import walk

SITS = [0, 0, 0, 1, 1, 1, 2, 2, 2, 2]   # pickups on entering node 3 and node 6
EPS = E.Params().eps


def cluster_tables(assign: pl.DataFrame, n: int = 10) -> dict[str, pa.Table]:
    ids = np.arange(n, dtype=np.int32)
    pos = {"x": ids * 100.0, "y": np.zeros(n), "z": np.zeros(n)}
    m = ["corridor"] * n
    return {
        "assignments": assign.select(ASSIGNMENTS.names).to_arrow(),
        "waypoints": pl.DataFrame({"map": m, "waypoint": ids, **pos, "wins": np.ones(n)}).to_arrow(),
        "states": pl.DataFrame({"map": m, "state": ids, **pos, "has_weapon": np.zeros(n),
                                "armor": np.zeros(n), "wins": np.ones(n)}).to_arrow(),
        "situations": pl.DataFrame({"map": ["corridor"] * 3, "situation": [0, 1, 2],
                                    "health": [100.0] * 3, "armor": [0.0, 50.0, 100.0],
                                    "wins": [1, 1, 1]}).to_arrow(),
    }


def corridor_demos(n_demos: int = 3, extra: pl.DataFrame | None = None) -> pl.DataFrame:
    parts = [walk(f"d{d}", list(range(10)), segment=10 * d + w, start_frame=1000 * w,
                  situations=SITS) for d in range(n_demos) for w in range(2)]
    return pl.concat(parts + ([extra] if extra is not None else []))


def stage_context(assign: pl.DataFrame, cluster: dict | None = None, params=PARAMS
                  ) -> MemoryContext:
    """Everything evaluate declares: cluster, extract (states, primitives), ingest demos."""
    demos = assign.select("demo_id").unique().sort("demo_id")
    extract = {**extract_tables(assign),
               "primitives": pa.table({"primitive": pa.array(range(2), pa.int32())})}
    return MemoryContext({"cluster": cluster or cluster_tables(assign), "extract": extract,
                          "ingest": {"demos": demos.with_columns(
                              path=pl.col("demo_id") + ".dm2").to_arrow()}}, params=params)


def run_stage(assign: pl.DataFrame, **params):
    params.setdefault("min_demo_frames", 0)   # planted demos are short; judge every demo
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
    from pipeline.schema import conform
    for name, sch in schema.TABLES.items():
        conform(out[name].to_arrow(), sch, name)
    m = out["metrics"]
    assert set(m["metric"]) == set(schema.METRICS_NAMES)
    assert set(m["model"]) == set(schema.MODEL_NAMES)
    assert set(m["test_demo"]) == {"d0", "d1", "d2", schema.ALL}
    assert "report.md" in ctx.written
    # every path id of a run is a waypoint of its own fold
    wp = out["waypoints"].select("test_demo", "waypoint")
    used = out["runs"].select("test_demo", pl.col("path").alias("waypoint")).explode("waypoint")
    assert used.join(wp, on=["test_demo", "waypoint"], how="anti").height == 0


def test_corridor_next_waypoint_is_certain(corridor_run):
    m = corridor_run[0]["metrics"]
    g = value(m, "next_waypoint_top1", "graph")
    assert g["value"][0] == 1.0
    assert g["steps"][0] == 3 * 2 * 9 and g["covered"][0] == 54   # 3 folds x 2 walks x 9 moves
    nll = value(m, "next_waypoint_nll", "graph")["value"][0]
    assert nll == pytest.approx(-math.log2(1 - EPS + EPS / 9))      # ~0: only the floor
    # out-degree 1 everywhere: the uniform baseline is certain too, frequency is not
    assert value(m, "next_waypoint_nll", "uniform")["value"][0] == pytest.approx(nll)
    assert value(m, "next_waypoint_top1", "frequency")["value"][0] < 0.5
    assert value(m, "next_state_top1", "graph")["value"][0] == 1.0


def test_corridor_action_steps_and_bounds(corridor_run):
    m = corridor_run[0]["metrics"]
    # per walk 30 frames: the first has no predecessor, the last run of 3 no later state
    assert value(m, "action_nll", "eq4")["steps"][0] == 3 * 2 * 26
    for model in ("eq4", "state_only", "prev_only", "prior"):
        v = value(m, "action_top1", model)["value"][0]
        assert 0.0 <= v <= 1.0
    # two primitives with P(a) = 2/3, 1/3: the prior's NLL is their entropy-ish, under 1 bit
    assert value(m, "action_nll", "prior")["value"][0] < 1.0
    # leaving a node follows a dwell: the temporal term beats the marginal
    assert (value(m, "action_nll", "prev_only")["value"][0]
            < value(m, "action_nll", "prior")["value"][0])


def test_corridor_table1_is_solved_at_path_speed(corridor_run):
    out = corridor_run[0]
    runs = out["runs"]
    # folds x tasks x (the human's start + the one spawn, both node 0) x agents
    assert runs.height == 3 * 2 * 2 * 3
    assert sorted(set(runs["spawn"])) == [0, 1]
    assert runs["solved"].all()
    # six 100-qu moves at the humans' 1000 qu/s, vs the human's 1.8 s
    assert np.allclose(runs["time_s"].to_numpy(), 0.6)
    assert np.allclose(runs["human_s"].to_numpy(), 1.8)
    m = out["metrics"]
    for agent in ("potential_field", "bayes", "random_walk"):
        assert value(m, "table1_solved", agent)["value"][0] == 1.0
        assert value(m, "table1_time_ratio", agent)["value"][0] == pytest.approx(1 / 3)
        assert 0.0 < value(m, "visit_jsd", agent)["value"][0] < 1.0


def test_no_test_frame_reaches_a_training_table(monkeypatch):
    seen = []
    real = E.build_tables

    def spy(assignments, waypoints, **kw):
        seen.append(set(pl.from_arrow(assignments)["demo_id"].unique()))
        return real(assignments, waypoints, **kw)

    monkeypatch.setattr(E, "build_tables", spy)
    out, _ = run_stage(corridor_demos())
    folds = out["metrics"].filter(pl.col("test_demo") != schema.ALL)["test_demo"].unique()
    assert len(seen) == 3
    for demo in folds:
        assert any(demo not in s and len(s) == 2 for s in seen)
    assert all(len(s) == 2 for s in seen)


def test_a_move_seen_only_in_the_test_demo_costs_the_floor():
    # d2 alone takes the branch 4 -> 7 once: held out, the graph has never seen it
    branch = walk("d2", [4, 7, 8, 9], segment=99, start_frame=5000, situations=[1, 2, 2, 2])
    out, _ = run_stage(corridor_demos(extra=branch))
    g = value(out["metrics"], "next_waypoint_nll", "graph", "d2")
    steps = g["steps"][0]
    assert steps == 2 * 9 + 3
    floor = -math.log2(EPS / 9)
    sure = -math.log2(1 - EPS + EPS / 9)
    assert g["value"][0] == pytest.approx((floor + (steps - 1) * sure) / steps, rel=1e-6)


def test_same_seed_same_tables_and_report():
    a, ca = run_stage(corridor_demos(), seed=3)
    b, cb = run_stage(corridor_demos(), seed=3)
    for k in a:
        assert a[k].equals(b[k])
    assert ca.written["report.md"] == cb.written["report.md"]


def test_a_single_demo_map_is_split_by_tails():
    fwd, back = list(range(10)), list(range(9, -1, -1))
    out, _ = run_stage(pl.concat([walk("solo", fwd if s % 2 == 0 else back, segment=s,
                                       start_frame=100 * s) for s in range(4)]))
    m = out["metrics"]
    assert set(m["split"]) == {"tail"}
    # 20% of each 30-frame walk = its last 6 frames = two nodes: one move per walk held out
    # (8 -> 9 forwards, 1 -> 0 backwards). Training saw those nodes only walked the other
    # way (the crossing into the tail is cut), so the graph is confidently wrong.
    g = value(m, "next_waypoint_top1", "graph", "solo")
    assert (g["steps"][0], g["covered"][0], g["value"][0]) == (4, 4, 0.0)
    nll = value(m, "next_waypoint_nll", "graph", "solo")["value"][0]
    assert nll == pytest.approx(-math.log2(EPS / 9))


def test_the_refit_uses_the_upstream_stages_parameters():
    from stages import graph, model

    params = {**PARAMS, "graph": graph.Params(alpha=0.5, forward_mode="frame"),
              "model": model.Params(evaporation=0.2)}
    up = E.upstream_of(stage_context(corridor_demos(), params=params))
    assert (up.graph.alpha, up.graph.forward_mode, up.field.evaporation) == (0.5, "frame", 0.2)
    assert up.cluster == PARAMS["cluster"] and up.n_primitives == 2   # extract's k
    with pytest.raises(KeyError, match="no params for 'graph'"):      # never a silent default
        E.upstream_of(stage_context(corridor_demos(), params={"cluster": PARAMS["cluster"]}))


def extract_tables(assign: pl.DataFrame) -> dict[str, pa.Table]:
    """extract.states/actions for planted frames: armor rises 50 per situation step."""
    states = assign.select("demo_id", "client", "frame", "map", "time_s", "segment", "x", "y", "z",
                           pl.lit(100, pl.Int16).alias("health"),
                           (pl.col("situation") * 50).cast(pl.Int16).alias("armor"),
                           pl.lit([], pl.List(pl.String)).alias("inventory"),
                           pl.lit(False).alias("has_weapon"), pl.lit(True).alias("alive"))
    return {"states": states.to_arrow(),
            "actions": assign.select("demo_id", "client", "frame", "primitive").to_arrow()}


def test_full_refit_never_fits_a_prototype_on_the_test_demo(monkeypatch):
    from stages.evaluation import refit

    fitted = []
    real = refit.fit_map

    def spy(states, params):
        fitted.append(set(states["demo_id"]))
        return real(states, params)

    monkeypatch.setattr(refit, "fit_map", spy)
    ctx = stage_context(corridor_demos())
    out = {k: pl.from_arrow(v) for k, v in E.run(ctx, E.Params(min_demo_frames=0)).items()}
    assert fitted == [{"d1", "d2"}, {"d0", "d2"}, {"d0", "d1"}]
    assert not any("refit waypoints only" in w for w in ctx.warnings)
    m = out["metrics"]
    # refit prototypes still see a corridor: certain moves, and the same Table-1 answer
    assert value(m, "next_waypoint_top1", "graph")["value"][0] == 1.0
    assert value(m, "next_state_top1", "graph")["value"][0] == 1.0
    assert value(m, "table1_solved", "potential_field")["value"][0] == 1.0
    assert set(out["folds"]["states"]) == {10} and set(out["folds"]["waypoints"]) == {10}


def test_a_degenerate_map_does_not_stop_the_others():
    # "still": one player standing on one spot for 50 frames: no move to learn or test
    still = walk("s0", [0], dwell=50, map_name="still")
    a = pl.concat([corridor_demos(), still])
    tables = cluster_tables(a)
    for name in ("waypoints", "states", "situations"):
        t = pl.from_arrow(tables[name])
        tables[name] = pl.concat([t, t.head(1).with_columns(map=pl.lit("still"))]).to_arrow()
    ctx = stage_context(a, cluster=tables)
    out = {k: pl.from_arrow(v) for k, v in E.run(ctx, E.Params(min_demo_frames=0)).items()}
    m = out["metrics"]
    assert value(m, "next_waypoint_top1", "graph")["value"][0] == 1.0   # corridor unaffected
    still_rows = m.filter(pl.col("map") == "still")
    assert still_rows.filter(pl.col("metric") == "next_waypoint_nll")["steps"].sum() == 0
