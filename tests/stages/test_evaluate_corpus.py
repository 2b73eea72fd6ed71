"""The evaluate stage on the shared corpus's q2dm1 demos (ingest -> extract -> cluster in memory)."""

from __future__ import annotations

import hashlib
import re

import polars as pl
import pyarrow as pa
import pytest

from pipeline.schema import conform
from pipeline.testing import MemoryContext
from tests.stages.helpers import PARAMS
from schemas import evaluate as schema
from stages import evaluate as E
from stages.evaluation import refit
from stages.evaluation import splits as S

KEY = ["demo_id", "client", "frame"]

Q2DM1 = ("qase-q2dm1.dm2", "libq2-test.dm2", "q2demo-test10.dm2", "q2demo-test.mvd2")
FAST = dict(max_tasks=4)   # bound the rollouts: the suite must stay quick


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
    try:
        tables["extract"] = dict(extract.run(MemoryContext(tables), extract.Params()))
        tables["cluster"] = dict(cluster.run(MemoryContext(tables), cluster.Params()))
    except NotImplementedError as exc:
        pytest.skip(f"upstream stage not written yet: {exc}")
    # record what every refit is trained on: the cluster stage's input, the graph's input
    seen = {"cluster": [], "graph": []}
    real_cluster, real_tables = refit.fit_map, E.build_tables

    def cluster_spy(states, params):
        seen["cluster"].append(states.select(KEY))
        return real_cluster(states, params)

    def graph_spy(assignments, waypoints, **kw):
        seen["graph"].append(pl.from_arrow(assignments).select(KEY))
        return real_tables(assignments, waypoints, **kw)

    refit.fit_map, E.build_tables = cluster_spy, graph_spy
    try:
        ctx = MemoryContext(tables, params=PARAMS)
        out = E.run(ctx, E.Params(**FAST))
    finally:
        refit.fit_map, E.build_tables = real_cluster, real_tables
    return tables, ctx, {k: pl.from_arrow(v) for k, v in out.items()}, seen


@pytest.mark.corpus
def test_q2dm1_is_evaluated_leave_one_demo_out(q2dm1):
    _, _, out, _ = q2dm1
    folds = out["folds"].filter(pl.col("map") == "q2dm1")
    assert set(folds["split"]) == {S.LOO}
    assert folds.height == 4
    for r in folds.iter_rows(named=True):
        assert r["test_demo"] not in r["train_demos"]


@pytest.mark.corpus
def test_q2dm1_graph_beats_the_frequency_baseline_and_the_report_says_how_it_does_on_uniform(q2dm1):
    _, ctx, out, _ = q2dm1
    m = out["metrics"].filter((pl.col("map") == "q2dm1") & (pl.col("test_demo") == schema.ALL)
                              & (pl.col("metric") == "next_waypoint_nll"))
    v = dict(zip(m["model"], m["value"]))
    assert m.filter(pl.col("model") == "graph")["steps"][0] > 500
    assert v["graph"] < v["frequency"]
    report = ctx.written["report.md"].decode()
    word = "beats" if v["graph"] < v["uniform"] else "does NOT beat"
    line = f"`next_waypoint`: `graph` {word} `uniform` ({v['graph']:.3f} vs {v['uniform']:.3f}"
    assert line in report
    if word != "beats":
        assert "Why (" in report.split(line, 1)[1].split("\n- ", 1)[0]


@pytest.mark.corpus
def test_every_number_in_the_report_comes_from_the_tables(q2dm1):
    _, ctx, out, _ = q2dm1
    report = ctx.written["report.md"].decode()
    body = report[report.index("## Map"):report.index("## What the numbers mean")]
    m = out["metrics"].filter(pl.col("test_demo") == schema.ALL)
    shown = set(re.findall(r"\d+\.\d{3}", body))
    from_tables = {f"{x:.3f}" for x in m["value"].drop_nans().drop_nulls()}
    from_tables |= {f"{x:.3f}" for x in m["nll_seen"].drop_nans().drop_nulls()}
    per_fold = out["metrics"]["value"].drop_nans().drop_nulls()
    from_tables |= {f"{x:.3f}" for x in per_fold}
    r = out["runs"].filter((pl.col("spawn") == 0) & pl.col("solved") & (pl.col("human_s") > 0))
    from_tables |= {f"{x:.3f}" for x in r.group_by("map", "model").agg(
        (pl.col("time_s") / pl.col("human_s")).median())["time_s"]}   # the medians shown
    assert shown and shown <= from_tables


@pytest.mark.corpus
def test_no_q2dm1_test_frame_reaches_a_training_table(q2dm1):
    tables, _, out, seen = q2dm1
    folds = out["folds"].filter(pl.col("map") == "q2dm1").sort("test_demo")
    a = pl.from_arrow(tables["cluster"]["assignments"]).filter(pl.col("map") == "q2dm1")
    # one refit of the prototypes and one of the graph per fold, in fold order (sorted demos)
    assert len(seen["cluster"]) == len(seen["graph"]) == folds.height
    for demo, fit_on, graph_on in zip(folds["test_demo"], seen["cluster"], seen["graph"]):
        test = a.filter(pl.col("demo_id") == demo).select(KEY)
        assert test.height > 0
        for trained in (fit_on, graph_on):
            assert trained.height > 0
            assert trained.join(test, on=KEY).height == 0, demo


@pytest.mark.corpus
def test_q2dm1_evaluation_is_deterministic(q2dm1):
    tables, _, out, _ = q2dm1
    again = E.run(MemoryContext(tables, params=PARAMS), E.Params(**FAST))
    for k, v in again.items():
        assert pl.from_arrow(v).equals(out[k]), k
