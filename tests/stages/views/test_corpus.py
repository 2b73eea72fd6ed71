"""Every view on the real stages' tables of the shared corpus, ingest to evaluate."""

from __future__ import annotations

import pyarrow as pa
import pytest

from pipeline.testing import MemoryContext
from pipeline.schema import conform
from tests.helpers.params import PARAMS
from tests.helpers.views import record

pytestmark = pytest.mark.slow   # the stages run on the corpus


@pytest.fixture(scope="module")
def corpus_chain(tmp_path_factory, corpus_dir):
    """The real stages, ingest -> evaluate, on the corpus's q2dm1 demos, in memory;
    each stage's view logged and verified. Returns (tables, {stage: summary})."""
    import hashlib
    import importlib

    from pipeline.stage import Item
    from stages import STAGES

    root = tmp_path_factory.mktemp("chain")
    q2dm1 = [p for p in sorted(corpus_dir.glob("*.*2"))
             if p.name in {"libq2-test.dm2", "q2demo-test10.dm2", "qase-q2dm1.dm2", "q2demo-test.mvd2"}]
    tables, files, summaries = {}, {}, {}
    for st in (s for s in STAGES if s.default):  # the arena plays in a server: test_arena.py
        params = st.default_params()
        ctx = MemoryContext(tables, files, params=PARAMS)
        if st.run_item is not None:
            parts = [st.run_item(Item(p, hashlib.sha256(p.read_bytes()).hexdigest(), p.stat().st_size),
                                 params) for p in q2dm1]
            out = {k: pa.concat_tables([conform(x[k], s) for x in parts]) for k, s in st.outputs.items()}
        else:
            out = {k: conform(v, st.outputs[k]) for k, v in st.run(ctx, params).items()}
        folder = root / st.name
        for rel, data in ctx.written.items():
            (folder / rel).parent.mkdir(parents=True, exist_ok=True)
            (folder / rel).write_bytes(data)
        folder.mkdir(exist_ok=True)
        files[st.name], tables[st.name] = folder, out
        view = importlib.import_module(f"stages.views.{st.name}")
        summaries[st.name] = record(folder, st.name, tables, view.log, params, files)
    return tables, summaries


@pytest.mark.corpus
def test_corpus_extract_cluster_graph_views(corpus_chain):
    import polars as pl

    from stages.views import cluster, extract, graph

    tables, s = corpus_chain
    acts = pl.from_arrow(tables["extract"]["actions"])
    (demo, client), = extract.longest(acts, 1)
    n = min(len(acts.filter((pl.col("demo_id") == demo) & (pl.col("client") == client))),
            extract.MAX_STEPS)
    ex = s["extract"]
    assert ex[f"/plots/move/{demo[:8]}/c{client}/forward"]["rows"] == n
    assert ex["/space/primitives"]["instances"]["Points3D:positions"] == \
        tables["extract"]["primitives"].num_rows
    wp = pl.from_arrow(tables["cluster"]["waypoints"]).filter(pl.col("map") == "q2dm1")
    asg = pl.from_arrow(tables["cluster"]["assignments"]).filter(pl.col("map") == "q2dm1")
    cl = s["cluster"]
    assert cl["/world/q2dm1/waypoints"]["instances"]["Points3D:positions"] == len(wp)
    assert cl["/world/q2dm1/data"]["instances"]["Points3D:positions"] == \
        min(len(asg.drop_nulls(["x", "y", "z"])), cluster.MAX_POINTS)
    assert any(k.startswith("/plots/quantization/q2dm1/") for k in cl)   # history.json kept
    edges = pl.from_arrow(tables["graph"]["edges"]).filter(pl.col("map") == "q2dm1")
    assert s["graph"]["/world/q2dm1/edges"]["instances"]["LineStrips3D:strips"] == \
        min(len(edges), graph.MAX_EDGES)
    assert s["graph"]["/graph/q2dm1/states"]["instances"]["GraphNodes:node_ids"] > 0


@pytest.mark.corpus
def test_corpus_model_evaluate_views(corpus_chain):
    import polars as pl

    from stages.views import model

    tables, s = corpus_chain
    pats = pl.from_arrow(tables["graph"]["patterns"]).filter(pl.col("map") == "q2dm1")
    runs = model.pick_runs(pats, model.MAX_RUNS)
    mo = s["model"]
    for (p,), g in runs.group_by(["pattern"]):
        assert mo[f"/world/q2dm1/runs/p{p}/human"]["rows"] == len(g)   # one point per waypoint
        assert mo[f"/world/q2dm1/runs/p{p}/bot"]["timelines"] == {"frame", "time"}
    nodes = tables["graph"]["nodes"].num_rows
    fields = [k for k in mo if k.startswith("/world/q2dm1/field/") and k.endswith("/potential")]
    assert fields and all(mo[k]["instances"]["Points3D:positions"] == nodes for k in fields)
    ev = s["evaluate"]
    pooled = pl.from_arrow(tables["evaluate"]["metrics"]).filter(
        (pl.col("map") == "q2dm1") & (pl.col("test_demo") == "all") & pl.col("value").is_finite())
    assert {k for k in ev if k.startswith("/bars/q2dm1/")} == {
        f"/bars/q2dm1/{m}/{x}" for m, x in pooled.select(["metric", "model"]).iter_rows()}
    assert "/docs/table1/q2dm1" in ev and "/docs/report" in ev
