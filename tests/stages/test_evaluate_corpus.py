"""The evaluate stage on the shared corpus's q2dm1 demos (ingest -> extract -> cluster in memory):
the acceptance checks of the evaluation and estimator issues, on real data."""

from __future__ import annotations

import hashlib
import re

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from pipeline.schema import conform
from pipeline.testing import MemoryContext
from schemas import evaluate as schema
from stages import evaluate as E
from stages.evaluation import fold as F
from stages.evaluation import predict
from stages.evaluation import refit
from stages.evaluation import splits as S
from stages.evaluation import tasks as T
from stages.learn.frames import frame
from tests.helpers.params import PARAMS

pytestmark = pytest.mark.slow   # the stages run on the corpus

KEY = ["demo_id", "client", "frame"]
Q2DM1 = ("qase-q2dm1.dm2", "libq2-test.dm2", "q2demo-test10.dm2", "q2demo-test.mvd2")
FAST = dict(max_tasks=8, bootstrap=300)   # bound the rollouts: the suite must stay quick


@pytest.fixture(scope="module")
def q2dm1(corpus_dir):
    from pipeline.stage import Item
    from stages import cluster, extract, ingest

    items = []
    for name in Q2DM1:
        path = corpus_dir / name
        item = Item(path, hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_size)
        items.append(ingest.run_item(item, ingest.Params()))
    # (conformed, as the framework writes them: run_item may hold text dictionary-encoded)
    tables = {"ingest": {k: pa.concat_tables([conform(t[k], schema) for t in items])
                         for k, schema in ingest.STAGE.outputs.items()}}
    tables["extract"] = dict(extract.run(MemoryContext(tables), extract.Params()))
    tables["cluster"] = dict(cluster.run(MemoryContext(tables), cluster.Params()))
    # every fit inside a fold (prototypes, tables, eq. 4's inner folds, the learning
    # curve) is checked against that fold's held-out frames
    leaks, fits, current = [], {"prototypes": 0, "tables": 0}, {}
    real_make, real_fit, real_build = F.make_fold, refit.fit_map, predict.build_tables

    def make_spy(split, data, up, seed, **kw):
        current["test"] = split.test.select(KEY)
        return real_make(split, data, up, seed, **kw)

    def fit_spy(states, params):
        fits["prototypes"] += 1
        leaks.append(states.select(KEY).join(current["test"], on=KEY).height)
        return real_fit(states, params)

    def build_spy(assignments, waypoints, states, **kw):
        fits["tables"] += 1
        rows = frame(assignments)
        leaks.append(rows.select(KEY).join(current["test"], on=KEY).height)
        return real_build(assignments, waypoints, states, **kw)

    F.make_fold, refit.fit_map, predict.build_tables = make_spy, fit_spy, build_spy
    try:
        ctx = MemoryContext(tables, params=PARAMS)
        out = E.run(ctx, E.Params(**FAST))
    finally:
        F.make_fold, refit.fit_map, predict.build_tables = real_make, real_fit, real_build
    return tables, ctx, {k: pl.from_arrow(v) for k, v in out.items()}, (leaks, fits)


def demo_id(tables, name):
    d = pl.from_arrow(tables["ingest"]["demos"])
    return d.filter(pl.col("path").str.ends_with(name))["demo_id"][0]


@pytest.mark.corpus
def test_q2dm1_is_evaluated_in_demo_folds(q2dm1):
    _, _, out, _ = q2dm1
    folds = out["folds"].filter(pl.col("map") == "q2dm1")
    assert set(folds["split"]) == {S.FOLDS} and folds.height == 4
    for r in folds.iter_rows(named=True):
        assert not set(r["test_demos"]) & set(r["train_demos"])


@pytest.mark.corpus
def test_no_test_frame_reaches_any_fit(q2dm1):
    _, _, _, (leaks, fits) = q2dm1
    # 4 folds and the paper protocol's refit on every demo (which holds no frame out: its
    # held-out demonstrations are kept out of the task fits, tests/stages/test_evaluate.py)
    assert fits["prototypes"] == 5 and fits["tables"] > 5   # + eq. 4's inner folds, the curve
    assert leaks and not any(leaks)


@pytest.mark.corpus
def test_tasks_are_real_pickups_from_real_spawns_for_every_agent(q2dm1):
    tables, _, out, _ = q2dm1
    runs = out["runs"].filter((pl.col("map") == "q2dm1") & (pl.col("protocol") == "held_out"))
    assert runs.height and set(runs["model"]) == set(schema.AGENTS)
    # the instagib match has no pickup: no task of it, ever
    mvd = demo_id(tables, "q2demo-test.mvd2")
    folds = out["folds"].filter(pl.col("map") == "q2dm1")
    mvd_fold = folds.filter(pl.col("test_demos").list.contains(mvd))["test_demo"][0]
    assert runs.filter(pl.col("test_demo") == mvd_fold).height == 0
    # every goal item is one the held-out player picked up
    events = pl.from_arrow(tables["ingest"]["events"]).filter(pl.col("kind") == "pickup")
    for r in runs.select("test_demo", "goal_items").unique().iter_rows(named=True):
        held = folds.filter(pl.col("test_demo") == r["test_demo"])["test_demos"][0].to_list()
        picked = set(events.filter(pl.col("demo_id").is_in(held))["item"].to_list())
        assert set(r["goal_items"]) <= picked
    # every task runs from the human's start and from 4 spawns ...
    per_task = runs.group_by("test_demo", "task", "model").agg(pl.col("spawn").sort())
    assert all(s == [0, 1, 2, 3, 4] for s in per_task["spawn"].to_list())
    # ... each within 128 qu of a place where a player respawned in that fold's training data
    a = pl.from_arrow(tables["cluster"]["assignments"]).filter(pl.col("map") == "q2dm1")
    for (td,), sp in out["spawns"].filter(pl.col("map") == "q2dm1").group_by(["test_demo"]):
        # (the paper protocol's spawns, test_demo "paper", come from every demo: no fold's)
        held = folds.filter(pl.col("test_demo") == td)["test_demos"][0].to_list() if td != "paper" else []
        respawns = T.respawn_positions(a.filter(~pl.col("demo_id").is_in(held)))
        for x, y, z in sp.select("x", "y", "z").iter_rows():
            assert np.linalg.norm(respawns - [x, y, z], axis=1).min() < 128


@pytest.mark.corpus
def test_the_graph_never_loses_to_its_base_and_beats_the_other_baselines(q2dm1):
    _, _, out, _ = q2dm1
    c = out["comparisons"].filter((pl.col("map") == "q2dm1") & (pl.col("metric") == "next_waypoint_nll")
                                  & (pl.col("model") == "graph"))
    v = dict(zip(c["baseline"], c["verdict"]))
    assert v["frequency"] == "better" and v["uniform"] == "better" and v["kernel"] != "worse"
    pooled = out["metrics"].filter((pl.col("map") == "q2dm1") & (pl.col("test_demo") == schema.ALL))
    g = pooled.filter((pl.col("metric") == "next_waypoint_nll") & (pl.col("model") == "graph"))
    assert g["value"][0] < 6.630 - 1.0        # a bit per step better than the old uniform
    e = out["comparisons"].filter((pl.col("map") == "q2dm1") & (pl.col("metric") == "action_nll")
                                  & (pl.col("model") == "eq4") & (pl.col("baseline") == "prior"))
    assert e["verdict"][0] == "better"


@pytest.mark.corpus
def test_fitted_eq4_does_not_lose_to_the_temporal_prior_it_contains(q2dm1):
    """P(a | a_prev) alone is eq. 4 with weights (0, 0, 1, 0): fitted on the training
    demos' inner folds (minutes of segments where the demos cannot make folds, as
    in two of q2dm1's four folds), eq. 4 must do at least as well on the held-out
    demos; with the paper's weights it does not (0.66 bits a step worse)."""
    _, _, out, _ = q2dm1
    c = out["comparisons"].filter((pl.col("map") == "q2dm1") & (pl.col("baseline") == "prev_only"))
    v = {(r["metric"], r["model"]): r["verdict"] for r in c.iter_rows(named=True)}
    assert v[("action_nll", "eq4_fit")] != "worse" and v[("action_change_nll", "eq4_fit")] != "worse"
    assert v[("action_nll", "eq4")] == "worse"
    folds = out["folds"].filter(pl.col("map") == "q2dm1")
    assert folds["eq4_fitted"].all()


@pytest.mark.corpus
def test_every_pooled_nll_row_has_an_interval_around_it_and_kernel_is_there(q2dm1):
    _, _, out, _ = q2dm1
    m = out["metrics"]
    assert m.filter((pl.col("metric") == "next_waypoint_nll") & (pl.col("model") == "kernel")).height
    nll = m.filter((pl.col("test_demo") == schema.ALL) & pl.col("metric").str.ends_with("_nll")
                   & (pl.col("steps") > 0))
    assert nll.height > 20
    assert (nll["ci_low"] <= nll["value"] + 1e-9).all() and (nll["value"] <= nll["ci_high"] + 1e-9).all()


@pytest.mark.corpus
def test_a_learning_curve_on_the_real_corpus(q2dm1):
    _, _, out, _ = q2dm1
    c = out["learning_curve"].filter(pl.col("map") == "q2dm1")
    assert sorted(set(c["train_demos"].to_list())) == [1, 2, 3]
    assert {"graph", "kernel", "eq4", "prev_only"} <= set(c["model"].to_list())


@pytest.mark.corpus
def test_every_verdict_number_in_the_report_comes_from_the_tables(q2dm1):
    _, ctx, out, _ = q2dm1
    report = ctx.written["report.md"].decode()
    start = report.index("## q2dm1")
    body = report[start:min(report.find(t, start) % len(report) for t in
                            ("Table 1 as the paper ran it", "No Table-1 task for the paper"))]
    m = out["metrics"].filter((pl.col("map") == "q2dm1") & (pl.col("test_demo") == schema.ALL))
    from_tables = {f"{x:.2f}" for c in ("value", "ci_low", "ci_high") for x in m[c].drop_nulls()}
    c = out["comparisons"].filter(pl.col("map") == "q2dm1")
    from_tables |= {f"{x:+.2f}" for col in ("diff", "ci_low", "ci_high") for x in c[col].drop_nulls()}
    shown = set(re.findall(r"[+-]?\d+\.\d\d", body.split("|---|", 1)[1]))
    assert shown and shown <= from_tables | {s.lstrip("+") for s in from_tables}


@pytest.mark.corpus
def test_q2dm1_evaluation_is_deterministic(q2dm1):
    tables, _, out, _ = q2dm1
    again = E.run(MemoryContext(tables, params=PARAMS), E.Params(**FAST))
    for k, v in again.items():
        assert pl.from_arrow(v).equals(out[k]), k


@pytest.mark.corpus
def test_the_fold_with_the_table1_tasks_is_handed_out_first(q2dm1):
    """Of the q2dm1 demos only qase-q2dm1 has pickups to make tasks of, so its fold runs
    every Table-1 run of the map: with the default budget (10 tasks a fold, 250 runs) the
    costliest fold, handed to the executor first (run last, it ran alone for seconds).
    The learning-curve fold is another one (the .mvd2's, most held-out frames), which
    the order before put first. (Only the plan is made here: no fold runs.)"""
    tables, ctx, out, _ = q2dm1
    work, cost = E.jobs(ctx, E.Params(), E.upstream_of(ctx))
    sent = []

    def entry(w):  # a fold's plan entry; a map's paper protocol job has none
        return getattr(w, "entry", ("paper", w.source.map))

    class Recorder:  # the order the folds are handed out in; each "result" is its entry
        def map(self, fn, items):
            for w in items:
                sent.append(entry(w))
                yield entry(w)

    assert E._in_order(Recorder(), work, cost) == [entry(w) for w in work]  # back in plan order
    qase = demo_id(tables, "qase-q2dm1.dm2")
    sent = [e for e in sent if e[0] != "paper"]
    assert sent[0][0] == "q2dm1" and qase in sent[0][2]
    assert not any(w.with_curve for w in work if entry(w) == sent[0])  # not the learning-curve fold
    folds = out["folds"].filter(pl.col("map") == "q2dm1")
    qase_fold = folds.filter(pl.col("test_demos").list.contains(qase))["test_demo"][0]
    held = out["runs"].filter((pl.col("map") == "q2dm1") & (pl.col("protocol") == "held_out"))
    assert set(held["test_demo"]) == {qase_fold}
