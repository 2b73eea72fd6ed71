"""The model stage: artifacts written through the context load back without it."""

from __future__ import annotations

import json

import numpy as np
import pytest
import polars as pl
import pyarrow as pa

from pipeline.testing import MemoryContext
from pipeline.schema import conform
from schemas import model as schema
from stages import graph, model
from stages.learn.artifact import FORMAT_VERSION, load
from stages.learn.controllers import fit_map

# T junction (stem 0-1-2, arms 2-3-4 and 2-5-6), walked out and back in four situations
XY = [(0, 0), (100, 0), (200, 0), (200, 100), (200, 200), (200, -100), (200, -200)]
SEGMENTS = [[0, 1, 2, 3, 4], [0, 1, 2, 5, 6], [4, 3, 2, 1, 0], [6, 5, 2, 1, 0]]
SITUATIONS = [0, 1, 2, 3]


def cluster_tables():
    rows = []
    for seg, (path, sit) in enumerate(zip(SEGMENTS, SITUATIONS)):
        for i, w in enumerate(path):
            rows.append({"demo_id": f"demo{seg % 2}", "client": 0, "frame": i, "map": "m",
                         "segment": seg, "alive": True, "waypoint": w, "situation": sit,
                         "state": min(w, 3), "primitive": (w + i) % 4})
    wp = pa.table({"map": ["m"] * 7, "waypoint": list(range(7)),
                   "x": [float(p[0]) for p in XY], "y": [float(p[1]) for p in XY],
                   "z": [0.0] * 7, "wins": [1] * 7})
    states = pa.table({"map": ["m"] * 4, "state": [0, 1, 2, 3], "x": [0.0, 100, 200, 300],
                       "y": [0.0] * 4, "z": [0.0] * 4, "has_weapon": [0.0] * 4,
                       "armor": [0.0] * 4, "wins": [1] * 4})
    situations = pa.table({"map": ["m"] * 4, "situation": SITUATIONS, "health": [100.0] * 4,
                           "armor": [0.0, 25.0, 50.0, 75.0], "wins": [1] * 4})
    return {"assignments": pa.Table.from_pylist(rows), "waypoints": wp, "states": states,
            "situations": situations}


EXTRACT = {"primitives": pa.table({"primitive": pa.array(range(4), pa.int32())})}  # k = 4


def run_stage(tmp_path, params=model.Params()):
    cl = cluster_tables()
    g = graph.run(MemoryContext({"cluster": cl, "extract": EXTRACT}), graph.Params())
    ctx = MemoryContext({"cluster": cl, "graph": g, "extract": EXTRACT})
    out = model.run(ctx, params)
    for rel, data in ctx.written.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(data)
    return out, ctx, g


def test_stage_outputs_conform_and_report_goal_reach(tmp_path):
    out, ctx, _ = run_stage(tmp_path)
    for name, table in out.items():
        conform(table, schema.TABLES[name], name)
    assert set(ctx.written) == {"m/model.json", "m/arrays.npz"}
    # no ingest events / extract states here: no next-waypoint models, and the facts say why
    assert ctx.facts["next_waypoint.m"] == "skipped: no extract states / ingest events"
    row = out["models"].to_pylist()[0]
    assert row["n_waypoints"] == 7 and row["n_situations"] == 4 and row["goal_reach"] == 1.0
    gr = pl.from_arrow(out["goal_reach"])
    assert sorted(gr.select("start", "goal").rows()) == [(0, 4), (0, 6), (4, 0), (6, 0)]


def test_loaded_model_decides_like_the_fitted_one(tmp_path):
    out, _, g = run_stage(tmp_path)
    m = load(tmp_path / "m")
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    assert meta["training_demos"] == ["demo0", "demo1"] and meta["map"] == "m"
    assert meta["params"]["selection"] == "map" and meta["format_version"] == FORMAT_VERSION
    fitted = fit_map({k: v for k, v in g.items()}, cluster_tables()["states"], None,
                           model.Params(), "m")
    for s in range(4):
        for prev in (None, 0, 3):
            assert m.policy.decide(s, prev) == fitted.policy.decide(s, prev)
    assert m.potential_field.run_to_goal(0, 1, 6, 20) == (True, [0, 1, 2, 5, 6])
    assert m.potential_field.step(2, 77).flag == "explore"  # unknown situation, no prototypes


def test_load_accepts_the_json_path_and_rejects_other_formats(tmp_path):
    run_stage(tmp_path)
    assert load(tmp_path / "m" / "model.json").meta["map"] == "m"
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    meta["format_version"] = 999
    (tmp_path / "m" / "model.json").write_text(json.dumps(meta))
    try:
        load(tmp_path / "m")
    except ValueError as exc:
        assert "999" in str(exc)
    else:
        raise AssertionError("a model of another format must not load silently")


def test_ten_thousand_decisions_from_a_loaded_model_stay_in_range(tmp_path):
    """A bot loop of 10,000 ticks on a loaded artifact (its speed: bench/bench_model.py)."""
    for selection in ("map", "roulette"):
        run_stage(tmp_path, model.Params(selection=selection))
        m = load(tmp_path / "m")
        rng = np.random.default_rng(0)
        states, prev, drawn = rng.integers(0, 4, 10_000), None, []
        for s in states:
            prev = m.policy.decide(int(s), prev, rng).primitive
            drawn.append(prev)
        n = np.bincount(drawn, minlength=m.policy.n_primitives_)
        assert len(n) == m.policy.n_primitives_ == 4   # every decision in range
    # drawn by eq. 4, the bot mostly uses the primitives the demos used (0 and 2), and the
    # smoothed factors (a row of P(a | a_prev) for every a_prev) leave the others some mass:
    # the temporal prior never locks one in. (The MAP bot may keep one: 0 follows 0 in most
    # frames of these demos.)
    assert min(n[0], n[2]) > max(n[1], n[3]) > 0


def test_no_map_with_edges_warns_and_returns_empty_tables():
    cl = cluster_tables()
    one = cl["assignments"].slice(0, 1)  # a single frame: no move, no edge
    g = graph.run(MemoryContext({"cluster": {**cl, "assignments": one}, "extract": EXTRACT}),
                  graph.Params())
    ctx = MemoryContext({"cluster": cl, "graph": g, "extract": EXTRACT})
    out = model.run(ctx, model.Params())
    assert all(t.num_rows == 0 for t in out.values()) and ctx.warnings


# --- regression figure on the real duel demo -------------------------------------------

DUEL = "libq2-testduel.dm2"
# Share of the duel's movement patterns (start != goal) whose goal the field agent reaches
# within max(20, 3 x pattern length) moves, default parameters of every stage. Measured
# (tests/stages/test_model.py, 2026-12-12): 90 of 91 patterns (0.99); the control (each
# pattern in another situation's field) reaches 0.36. The floor of 0.9 lets a few patterns
# move with upstream changes (Neural Gas seeds, segment rules) but fails if the fields stop
# carrying the goal; the margin over the control says the goal comes from the learned
# forces, not from the map funnelling every walk to the same place.
GOAL_REACH_MIN = 0.9
CONTROL_MARGIN = 0.3


@pytest.fixture(scope="module")
def duel_tables(corpus_dir):
    """ingest -> extract -> cluster -> graph -> model on the duel demo, in memory."""
    import hashlib

    from pipeline.stage import Item
    from stages import cluster, extract, ingest

    path = corpus_dir / DUEL
    item = Item(path, hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_size)
    tables = {"ingest": {k: conform(t, ingest.STAGE.outputs[k])  # as the framework writes them
                         for k, t in ingest.run_item(item, ingest.Params()).items()}}
    try:
        tables["extract"] = dict(extract.run(MemoryContext(tables), extract.Params()))
        tables["cluster"] = dict(cluster.run(MemoryContext(tables), cluster.Params()))
    except NotImplementedError as exc:
        pytest.skip(f"upstream stage not written yet: {exc}")
    tables["graph"] = dict(graph.run(MemoryContext(tables), graph.Params()))
    ctx = MemoryContext(tables)
    tables["model"] = dict(model.run(ctx, model.Params()))
    return tables, ctx


@pytest.mark.corpus
def test_duel_field_agent_reaches_most_pattern_goals(duel_tables):
    tables, ctx = duel_tables
    gr = pl.from_arrow(tables["model"]["goal_reach"]).filter(pl.col("map") == "q2rdm2")
    assert len(gr) >= 10, "too few movement patterns for a regression figure"
    share, control = gr["reached"].mean(), gr["control_reached"].drop_nulls().mean()
    assert share >= GOAL_REACH_MIN, f"goal reach {share:.2f} over {len(gr)} patterns"
    assert share >= control + CONTROL_MARGIN, f"goal reach {share:.2f}, control {control:.2f}"
    summary = tables["model"]["models"].to_pylist()[0]
    assert summary["goal_reach"] == pytest.approx(share)


@pytest.mark.corpus
def test_duel_edges_are_exactly_the_observed_moves(duel_tables):
    tables, _ = duel_tables
    a = tables["cluster"]["assignments"]
    rows = (pl.from_arrow(a).filter(pl.col("alive"))   # a dead player's frames never count
            .sort("map", "demo_id", "client", "segment", "frame"))
    same = ((rows["segment"] == rows["segment"].shift(1)) & (rows["client"] == rows["client"].shift(1))
            & (rows["demo_id"] == rows["demo_id"].shift(1)) & (rows["map"] == rows["map"].shift(1)))
    w = rows["waypoint"].to_numpy()
    ok = same.fill_null(False).to_numpy()[1:] & (w[1:] != w[:-1])
    pairs = np.stack([w[:-1][ok], w[1:][ok]], axis=1)
    uniq, counts = np.unique(pairs, axis=0, return_counts=True)
    e = pl.from_arrow(tables["graph"]["edges"]).filter(pl.col("map") == "q2rdm2").sort("src", "dst")
    assert np.array_equal(e.select("src", "dst").to_numpy(), uniq)
    assert np.array_equal(e["count"].to_numpy(), counts)


@pytest.mark.corpus
def test_duel_conditionals_sum_to_one_and_artifact_loads(duel_tables, tmp_path):
    conditionals = {"edges": ["src"], "transitions": ["state"], "forward": ["state", "primitive"],
                    "action_given_state": ["state"], "action_given_prev": ["prev_primitive"],
                    "action_prior": []}
    tables, ctx = duel_tables
    for name, by in conditionals.items():
        by = ["map", *by]
        sums = pl.from_arrow(tables["graph"][name]).group_by(by).agg(pl.col("prob").sum())
        assert len(sums) and np.allclose(sums["prob"].to_numpy(), 1.0), name
    for rel, data in ctx.written.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(data)
    m = load(tmp_path / "q2rdm2")
    d = m.policy.decide(0)
    assert 0 <= d.next_state < m.policy.n_states_ and 0 <= d.primitive < m.policy.n_primitives_
    assert m.meta["training_demos"] and m.meta["goal_reach"] >= GOAL_REACH_MIN
