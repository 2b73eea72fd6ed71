"""The evaluate stage on the shared corpus's q2dm1 demos (ingest -> extract -> cluster in memory)."""

from __future__ import annotations

import hashlib
import re

import polars as pl
import pyarrow as pa
import pytest

from pipeline.testing import MemoryContext
from schemas import evaluate as schema
from stages import evaluate as E
from stages import splits as S

Q2DM1 = ("qase-q2dm1.dm2", "libq2-test.dm2", "q2demo-test10.dm2", "q2demo-test.mvd2")
FAST = dict(max_tasks=8)   # bound the rollouts: the suite must stay quick


@pytest.fixture(scope="module")
def q2dm1(corpus_dir):
    from pipeline.stage import Item
    from stages import cluster, extract, ingest

    items = []
    for name in Q2DM1:
        path = corpus_dir / name
        item = Item(path, hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_size)
        items.append(ingest.run_item(item, ingest.Params()))
    tables = {"ingest": {k: pa.concat_tables([t[k] for t in items], promote_options="default")
                         for k in items[0]}}
    try:
        tables["extract"] = dict(extract.run(MemoryContext(tables), extract.Params()))
        tables["cluster"] = dict(cluster.run(MemoryContext(tables), cluster.Params()))
    except NotImplementedError as exc:
        pytest.skip(f"upstream stage not written yet: {exc}")
    ctx = MemoryContext(tables)
    out = E.run(ctx, E.Params(**FAST))
    return tables, ctx, {k: pl.from_arrow(v) for k, v in out.items()}


@pytest.mark.corpus
def test_q2dm1_is_evaluated_leave_one_demo_out(q2dm1):
    _, _, out = q2dm1
    folds = out["folds"].filter(pl.col("map") == "q2dm1")
    assert set(folds["split"]) == {S.LOO}
    assert folds.height == 4
    for r in folds.iter_rows(named=True):
        assert r["test_demo"] not in r["train_demos"]


@pytest.mark.corpus
def test_q2dm1_graph_beats_the_frequency_baseline_and_the_report_says_how_it_does_on_uniform(q2dm1):
    _, ctx, out = q2dm1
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
    _, ctx, out = q2dm1
    report = ctx.written["report.md"].decode()
    body = report[report.index("## Map"):report.index("## What the numbers mean")]
    m = out["metrics"].filter(pl.col("test_demo") == schema.ALL)
    shown = set(re.findall(r"\d+\.\d{3}", body))
    from_tables = {f"{x:.3f}" for x in m["value"].drop_nans().drop_nulls()}
    from_tables |= {f"{x:.3f}" for x in m["nll_seen"].drop_nans().drop_nulls()}
    per_fold = out["metrics"]["value"].drop_nans().drop_nulls()
    from_tables |= {f"{x:.3f}" for x in per_fold}
    assert shown and shown <= from_tables


@pytest.mark.corpus
def test_no_q2dm1_test_frame_reaches_a_training_table(q2dm1, monkeypatch):
    tables, _, _ = q2dm1
    seen = []
    real = E.build_tables

    def spy(assignments, waypoints, params, n_primitives=None):
        seen.append(pl.from_arrow(assignments).select("demo_id", "client", "frame"))
        return real(assignments, waypoints, params, n_primitives)

    monkeypatch.setattr(E, "build_tables", spy)
    cl = {k: pl.from_arrow(v) for k, v in tables["cluster"].items()}
    E.evaluate(cl["assignments"], cl, E.Params(max_tasks=1))
    demos = cl["assignments"].filter(pl.col("map") == "q2dm1")["demo_id"].unique().to_list()
    key = ["demo_id", "client", "frame"]
    # leave-one-demo-out: every training table lacks one demo entirely, and every demo is
    # lacking from some training table (the one of the fold that tests it)
    lacking = [{d for d in demos if not t.filter(pl.col("demo_id") == d).height} for t in seen]
    assert all(len(x) >= 1 for x in lacking)
    assert set().union(*lacking) == set(demos)
    assert all(t.unique(key).height == t.height for t in seen)


@pytest.mark.corpus
def test_q2dm1_evaluation_is_deterministic(q2dm1):
    tables, _, out = q2dm1
    again = E.run(MemoryContext(tables), E.Params(**FAST))
    for k, v in again.items():
        assert pl.from_arrow(v).equals(out[k]), k
