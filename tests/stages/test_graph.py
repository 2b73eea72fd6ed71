"""The graph stage on hand-made trajectories whose graphs are known by construction."""

from __future__ import annotations

from collections import Counter

import numpy as np
import polars as pl
import pyarrow as pa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.testing import MemoryContext
from pipeline.schema import conform
from schemas import graph as schema
from stages import graph
from stages.learn import waypoint_graph
from stages.learn.graph_tables import build_tables


def walk(segments, situations=None, states=None, primitives=None, map_name="m", demo="d"):
    """Assignments for a list of waypoint sequences, one segment each."""
    rows = []
    for seg, path in enumerate(segments):
        for i, w in enumerate(path):
            rows.append({"demo_id": demo, "client": 0, "frame": 100 * seg + i, "map": map_name,
                         "segment": seg, "waypoint": w})
    t = pl.DataFrame(rows)
    n = len(t)
    flat = lambda v, default: [x for s in v for x in s] if v is not None else default  # noqa: E731
    t = t.with_columns(situation=pl.Series(flat(situations, [0] * n)),
                       state=pl.Series(flat(states, t["waypoint"].to_list())),
                       primitive=pl.Series(flat(primitives, [i % 3 for i in range(n)])))
    return t.to_arrow()


def line_waypoints(n, map_name="m", spacing=100.0):
    return pa.table({"map": [map_name] * n, "waypoint": list(range(n)),
                     "x": [spacing * i for i in range(n)], "y": [0.0] * n, "z": [0.0] * n,
                     "wins": [1] * n})


def gold_edges(assignments):
    """Pure-Python reference: count (prev, next) waypoint pairs inside each segment."""
    rows = sorted(assignments.to_pylist(), key=lambda r: (r["map"], r["demo_id"], r["client"],
                                                          r["segment"], r["frame"]))
    c = Counter()
    for a, b in zip(rows, rows[1:]):
        same = all(a[k] == b[k] for k in ("map", "demo_id", "client", "segment"))
        if same and a["waypoint"] != b["waypoint"]:
            c[(a["map"], a["waypoint"], b["waypoint"])] += 1
    return c


def test_corridor_edges_lengths_and_probabilities():
    a = walk([[0, 1, 1, 2, 3]])
    e = waypoint_graph.build_edges(a, line_waypoints(4)).to_pylist()
    assert [(r["src"], r["dst"], r["count"]) for r in e] == [(0, 1, 1), (1, 2, 1), (2, 3, 1)]
    assert all(r["length"] == pytest.approx(100.0) and r["prob"] == 1.0 for r in e)


def test_no_edge_across_a_trajectory_break():
    # segment 0 ends at 3, segment 1 restarts at 0 (respawn): no 3 -> 0 edge
    e = waypoint_graph.build_edges(walk([[0, 1, 2, 3], [0, 1]]), line_waypoints(4))
    pairs = set(zip(e.column("src").to_pylist(), e.column("dst").to_pylist()))
    assert (3, 0) not in pairs
    assert dict(zip(zip(e.column("src").to_pylist(), e.column("dst").to_pylist()),
                    e.column("count").to_pylist()))[(0, 1)] == 2


def test_t_junction_branch_probabilities():
    # stem 0-1-2 to the junction 2, arms 3 (taken twice) and 4 (once)
    a = walk([[0, 1, 2, 3], [0, 1, 2, 3], [0, 1, 2, 4]])
    e = pl.from_arrow(waypoint_graph.build_edges(a, line_waypoints(5)))
    at2 = dict(e.filter(pl.col("src") == 2).select("dst", "prob").iter_rows())
    assert at2 == pytest.approx({3: 2 / 3, 4: 1 / 3})


@settings(max_examples=25, deadline=None)
@given(st.lists(st.lists(st.integers(0, 5), min_size=1, max_size=12), min_size=1, max_size=6))
def test_edges_are_exactly_the_observed_moves(segments):
    a = walk(segments)
    e = waypoint_graph.build_edges(a, line_waypoints(6)).to_pylist()
    assert {(r["map"], r["src"], r["dst"]): r["count"] for r in e} == gold_edges(a)


def test_distances_match_floyd_warshall_and_respect_one_way_paths():
    # one-way corridor 0 -> 3 and a shortcut 0 -> 2
    a = walk([[0, 1, 2, 3], [0, 2]])
    wp = line_waypoints(4)
    e = waypoint_graph.build_edges(a, wp)
    d = waypoint_graph.build_distances(e, waypoint_graph.build_nodes(a, wp, e))
    got = {(r["src"], r["dst"]): r["distance"] for r in d.to_pylist()}
    n = 4
    ref = np.full((n, n), np.inf)
    np.fill_diagonal(ref, 0)
    for r in e.to_pylist():
        ref[r["src"], r["dst"]] = r["length"]
    for k in range(n):
        ref = np.minimum(ref, ref[:, [k]] + ref[[k], :])
    want = {(i, j): ref[i, j] for i in range(n) for j in range(n) if i != j and np.isfinite(ref[i, j])}
    assert got == pytest.approx(want)
    assert (3, 0) not in got and got[(0, 3)] == pytest.approx(300.0)


def test_patterns_split_at_situation_changes():
    a = walk([[0, 1, 1, 2, 3, 4]], situations=[[5, 5, 5, 5, 6, 6]])
    p = pl.from_arrow(waypoint_graph.build_patterns(a))
    got = p.group_by("pattern", maintain_order=True).agg(
        pl.col("situation").first(), pl.col("waypoint"), pl.col("ends_in_change").first())
    assert got.rows() == [(0, 5, [0, 1, 2], True), (1, 6, [3, 4], False)]


def line_states(n, map_name="m", spacing=200.0):
    """State prototypes on a line (state i at x = spacing * i + 50, no weapon, no armor)."""
    return pa.table({"map": [map_name] * n, "state": list(range(n)),
                     "x": [spacing * i + 50.0 for i in range(n)], "y": [0.0] * n, "z": [0.0] * n,
                     "has_weapon": [0.0] * n, "armor": [0.0] * n, "wins": [1] * n})


def test_transitions_count_changes_only_and_back_off_everywhere_else():
    a = walk([[0, 0, 1, 1, 2]], states=[[7, 7, 8, 8, 7]])
    out = pl.from_arrow(build_tables(a, line_waypoints(3), line_states(10), n_primitives=3)
                        ["transitions"])
    counted = out.filter(pl.col("count") > 0)
    assert counted.select("state", "next_state", "count").rows() == [(7, 8, 1), (8, 7, 1)]
    # every state, seen or not, has a full row over its kernel support, never itself
    assert out.filter(pl.col("state") == pl.col("next_state")).height == 0
    assert set(out["state"].to_list()) == set(range(10))


def test_forward_targets_the_next_distinct_state():
    # state 1 for three frames with primitives 0, 1, 2, then state 2: all three lead to 2
    a = walk([[0, 0, 0, 1]], states=[[1, 1, 1, 2]], primitives=[[0, 1, 2, 0]])
    f = pl.from_arrow(build_tables(a, line_waypoints(2), line_states(3), n_primitives=3)["forward"])
    assert f.filter(pl.col("count") > 0).select("state", "primitive", "next_state").sort(
        "state", "primitive").rows() == [
        (1, 0, 2), (1, 1, 2), (1, 2, 2)]


CONDITIONALS = {"edges": ["map", "src"], "waypoint_transitions": ["map", "src"],
                "waypoint_transitions2": ["map", "prev", "src"], "transitions": ["map", "state"],
                "forward": ["map", "state", "primitive"], "action_given_state": ["map", "state"],
                "action_given_prev": ["map", "prev_primitive"], "action_prior": ["map"]}


@pytest.mark.parametrize("method,alpha", [("dirichlet", 0.0), ("dirichlet", 0.5),
                                          ("witten_bell", 0.0)])
def test_every_conditional_sums_to_one(method, alpha):
    from stages.learn.tables_prob import Smoothing

    rng = np.random.default_rng(3)
    segs = [list(np.clip(np.cumsum(rng.integers(-1, 2, 40)) + 5, 0, 9)) for _ in range(5)]
    states = [[w // 2 for w in s] for s in segs]
    prims = [list(rng.integers(0, 4, len(s))) for s in segs]
    a = walk(segs, states=states, primitives=prims)
    out = build_tables(a, line_waypoints(10), line_states(5), smoothing=Smoothing(method, alpha),
                       n_primitives=6)
    for name, by in CONDITIONALS.items():
        sums = pl.from_arrow(out[name]).group_by(by).agg(pl.col("prob").sum())["prob"]
        assert len(sums) > 0 and np.allclose(sums.to_numpy(), 1.0), name
    # the backoff reaches primitives 4 and 5, never observed, with probability > 0
    prior = pl.from_arrow(out["action_prior"])
    assert set(prior["primitive"].to_list()) == set(range(6)) and (prior["prob"] > 0).all()


def test_dead_frames_never_count():
    a = pl.from_arrow(walk([[0, 1, 2, 3]])).with_columns(alive=pl.Series([True, True, False, False]))
    out = build_tables(a.to_arrow(), line_waypoints(4), line_states(4), n_primitives=3)
    moves = pl.from_arrow(out["edges"]).select("src", "dst").rows()
    assert moves == [(0, 1)]   # 1 > 2 and 2 > 3 were a dead player's frames


def test_run_writes_every_declared_table_in_its_schema():
    a = walk([[0, 1, 2, 3], [3, 2, 1]], situations=[[0, 0, 1, 1], [1, 1, 1]])
    prims = pa.table({"primitive": pa.array(range(3), pa.int32())})
    a = pl.from_arrow(a).with_columns(alive=pl.lit(True)).to_arrow()
    ctx = MemoryContext({"cluster": {"assignments": a, "waypoints": line_waypoints(4),
                                     "states": line_states(4)},
                         "extract": {"primitives": prims}})
    out = graph.run(ctx, graph.Params())
    assert set(out) == set(schema.TABLES)
    for name, table in out.items():
        conform(table, schema.TABLES[name], name)
    # moves 0>1 1>2 2>3 | 3>2 2>1: node 1 only ever left towards 2, node 2 both ways
    assert out["nodes"].column("out_degree").to_pylist() == [1, 1, 2, 1]
