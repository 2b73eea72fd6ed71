"""cluster: per-map Neural Gas prototypes, assignments, degenerate input, real demos."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from pipeline.testing import MemoryContext
from pipeline.schema import conform
from schemas.cluster import TABLES
from stages import cluster, extract
from tests.helpers.cluster import run, square_loop, states_table

SMALL = dict(waypoints=0, min_waypoints=4, situations=3, states=6)


def test_two_maps_prototypes_and_assignments():
    loop = square_loop()
    corridor = np.c_[np.linspace(0, 2000, 300), np.zeros(300), np.zeros(300)]
    out, ctx = run([states_table(loop, map_name="a"), states_table(corridor, map_name="b", demo="d2")],
                   **SMALL)
    wp, asg = out["waypoints"], out["assignments"]
    assert asg.height == 700 and asg.select("waypoint", "situation", "state", "primitive").null_count().sum_horizontal()[0] == 0
    for m, data in (("a", loop), ("b", corridor)):
        w = wp.filter(pl.col("map") == m)
        assert w["waypoint"].to_list() == list(range(w.height))
        assert w["wins"].min() >= 1 and w["wins"].sum() == len(data)
        for i, c in enumerate("xyz"):                      # prototypes inside the data
            assert data[:, i].min() - 1e-3 <= w[c].min() and w[c].max() <= data[:, i].max() + 1e-3
    # auto count: 64-qu cells visited vs ceil(n / 17), clipped to [min_waypoints, 1100]
    assert wp.filter(pl.col("map") == "b").height == min(32, int(np.ceil(300 / 17)))
    hist = json.loads(ctx.written["history.json"])
    assert {(h["map"], h["kind"]) for h in hist} == {(m, k) for m in "ab" for k in cluster.KINDS}


def test_each_frame_goes_to_its_nearest_waypoint():
    loop = square_loop(seed=1)
    out, _ = run([states_table(loop)], **SMALL)
    w = out["waypoints"].sort("waypoint").select("x", "y", "z").to_numpy().astype(np.float64)
    a = out["assignments"].sort("frame")
    p = a.select("x", "y", "z").to_numpy().astype(np.float64)
    nearest = ((p[:, None] - w[None]) ** 2).sum(-1).argmin(1)
    np.testing.assert_array_equal(a["waypoint"].to_numpy(), nearest)


def test_dead_frames_are_assigned_but_not_fitted():
    loop = square_loop(300)
    corpse = np.tile([[5000.0, 5000.0, -500.0]], (20, 1))   # fell into a pit, far from everything
    pos = np.r_[loop, corpse]
    out, _ = run([states_table(pos, alive=[True] * 300 + [False] * 20)], **SMALL)
    wp, asg = out["waypoints"], out["assignments"]
    assert wp["x"].max() <= loop[:, 0].max() + 1e-3          # no waypoint placed in the pit
    assert wp["wins"].sum() == 300 and asg["waypoint"].null_count() == 0


def test_states_separate_weapon_holders():
    """Same places with and without the weapon of interest: state prototypes keep them apart."""
    loop = square_loop(200)
    pos = np.r_[loop, loop]
    has = [False] * 200 + [True] * 200
    out, _ = run([states_table(pos, has_weapon=has, armor=[0] * 200 + [50] * 200)], **SMALL)
    st, asg = out["states"], out["assignments"].sort("frame")
    assert set(st["has_weapon"].round(6).to_list()) == {0.0, 1.0}
    proto_has = dict(zip(st["state"].to_list(), st["has_weapon"].to_list()))
    assert [proto_has[s] == 1.0 for s in asg["state"].to_list()] == has


def test_situations_from_health_armor_inventory():
    n = 300
    inv = [["Blaster"]] * 100 + [["Blaster", "Railgun"]] * 100 + [["Blaster", "Railgun", "Quad Damage"]] * 100
    health = [100] * 100 + [60] * 100 + [30] * 100
    out, _ = run([states_table(square_loop(n), inventory=inv, health=health)], **SMALL)
    sit = out["situations"].sort("health")
    assert sit["health"].to_list() == [30.0, 60.0, 100.0]
    assert sit["inventory"].to_list() == [["Blaster", "Quad Damage", "Railgun"], ["Blaster", "Railgun"], ["Blaster"]]
    assert sit["features"][0].to_list() == ["health", "armor", "Blaster", "Quad Damage", "Railgun"]
    assert sit["wins"].to_list() == [100, 100, 100]


def test_degenerate_maps_warn_and_others_still_cluster():
    loop = square_loop()
    single = np.array([[5.0, 5.0, 5.0]])
    nan = square_loop(60, seed=3)
    nan[10] = np.nan
    out, ctx = run([states_table(loop, map_name="ok"), states_table(single, map_name="one", demo="d2"),
                    states_table(nan, map_name="holes", demo="d3")], **SMALL)
    wp, asg = out["waypoints"], out["assignments"]
    assert wp.filter(pl.col("map") == "one").height == 1
    assert wp.filter(pl.col("map") == "ok")["wins"].sum() == 400
    assert any("map one: 1 distinct waypoint rows in 1 frames" in w for w in ctx.warnings)
    assert any("map holes: 1 frames with NaN waypoint" in w for w in ctx.warnings)
    holes = asg.filter(pl.col("map") == "holes")
    assert holes["waypoint"].null_count() == 1 and holes["state"].null_count() == 1
    assert asg.filter(pl.col("map") != "holes")["waypoint"].null_count() == 0


def test_reruns_identical():
    parts = [states_table(square_loop(seed=5))]
    a, _ = run(parts, **SMALL)
    b, _ = run(parts, **SMALL)
    for k in a:
        assert a[k].equals(b[k]), k


@pytest.mark.slow
@pytest.mark.corpus
def test_corpus_q2dm1_extract_then_cluster(corpus_dir):
    from stages.demo.reader import read_demo

    names = ["qase-q2dm1.dm2", "libq2-test.dm2", "q2demo-test10.dm2", "libq2-testduel.dm2"]
    parts = [read_demo(corpus_dir / n) for n in names]
    ing = {k: pa.concat_tables([t[k] for t in parts]) for k in ("frames", "events", "demos")}
    ex = extract.run(MemoryContext({"ingest": ing}), extract.Params())
    ctx = MemoryContext({"extract": ex})
    out = {k: pl.from_arrow(conform(v, TABLES[k], k)) for k, v in cluster.run(ctx, cluster.Params()).items()}
    n_valid = pl.from_arrow(ing["frames"]).filter("valid").height
    asg = out["assignments"]
    assert asg.height == n_valid
    assert asg.select("waypoint", "situation", "state", "primitive").null_count().sum_horizontal()[0] == 0
    assert set(asg["map"].unique()) == {"q2dm1", "q2rdm2"}
    for name in ("waypoints", "situations", "states"):
        t = out[name]
        assert t["wins"].min() >= 1, name                      # no dead prototype
        per_map = t.group_by("map").agg(pl.col("wins").sum())         # wins count living frames
        alive = pl.from_arrow(ex["states"]).filter("alive").group_by("map").len()
        assert dict(per_map.iter_rows()) == dict(alive.iter_rows())
    # q2dm1: 4,095 positions -> ceil(4095 / 17) = 241 waypoints (fewer cells are not the limit)
    assert out["waypoints"].filter(pl.col("map") == "q2dm1").height == 241
    again = cluster.run(MemoryContext({"extract": ex}), cluster.Params())
    for k, v in again.items():
        assert pl.from_arrow(conform(v, TABLES[k], k)).equals(out[k]), k
