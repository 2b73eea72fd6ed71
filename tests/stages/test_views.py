"""Stage views on small synthetic tables: entity paths, timelines and counts in the .rrd.

Tables are built to the real schemas (``schemas.conform``), logged through a
``MemoryContext`` and read back from the saved file with ``recording.summary``;
the corpus test at the end does the same on the shared demos.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from pipeline.recording import Recording, summary
from pipeline.testing import MemoryContext
from pipeline.view import rerun_command
from pipeline.schema import conform
from tests.stages.helpers import PARAMS
from schemas import ingest as S

DEMO_A = "a" * 64
DEMO_B = "b" * 64


def _conform_all(cols: dict, schema: pa.Schema) -> pa.Table:
    """The given columns; the others null, or zero where the schema allows no null."""
    n = len(next(iter(cols.values())))
    full = {f.name: cols.get(f.name, pa.nulls(n, f.type) if f.nullable else _zeros(n, f.type))
            for f in schema}
    return conform(pa.table(full), schema)


def _zeros(n: int, type_: pa.DataType) -> pa.Array:
    if pa.types.is_fixed_size_list(type_):
        return pa.FixedSizeListArray.from_arrays(pa.array(np.zeros(n * type_.list_size), type_.value_type),
                                                 type_.list_size)
    return pa.array(np.zeros(n), pa.float64()).cast(type_)


def ingest_tables() -> dict[str, pa.Table]:
    """Demo A: one player, 50 frames, frame 20 invalid, a teleport at frame 30.
    Demo B (another map): two clients of 10 frames. Expected counts follow."""
    rows = []
    for f in range(100, 150):
        x = 8.0 * (f - 100) + (2000.0 if f >= 130 else 0.0)
        rows.append((DEMO_A, 0, f, (f - 100) * 0.1, f != 120, x, 100 - (f - 100)))
    for c in (1, 2):
        for f in range(10):
            rows.append((DEMO_B, c, f, f * 0.1, True, 16.0 * f * c, 100))
    d, c, fr, t, v, x, h = map(list, zip(*rows))
    n = len(rows)
    frames = _conform_all({
        "demo_id": d, "client": c, "frame": fr, "time_s": t, "valid": v, "pov": [True] * n,
        "origin_x": x, "origin_y": [0.0] * n, "origin_z": [24.0] * n,
        "velocity_x": [80.0] * n, "velocity_y": [0.0] * n, "velocity_z": [0.0] * n,
        "health": h, "armor": [50] * n, "ammo": [10] * n}, S.FRAMES)
    demos = _conform_all({"demo_id": [DEMO_A, DEMO_B], "path": ["a.dm2", "b.mvd2"],
                          "map": ["q2dm1", "q2dm2"], "frames": [50, 10]}, S.DEMOS)
    # demo A: an item at every frame 100..109, a player at 100..104, a brush model always
    ents = _conform_all({
        "demo_id": [DEMO_A] * 25, "frame": list(range(100, 110)) + list(range(100, 105))
        + list(range(100, 110)), "number": [40] * 10 + [2] * 5 + [60] * 10,
        "modelindex": [12] * 10 + [255] * 5 + [3] * 10,
        "model": ["models/items/armor/body/tris.md2"] * 10 + [None] * 5 + ["*3"] * 10,
        "origin_x": [1.0] * 25, "origin_y": [2.0] * 25, "origin_z": [3.0] * 25}, S.ENTITIES)
    events = _conform_all({
        "demo_id": [DEMO_A, DEMO_A, DEMO_A], "frame": [105, 110, 111],
        "kind": ["pickup", "obituary", "print"], "client": [0, 0, 0],
        "item": ["Body Armor", None, None], "attacker": [None, 0, None], "target": [None, 3, None],
        "means": [None, "railgun", None], "text": [None, "A railed B", "hello"]}, S.EVENTS)
    empty = {k: S.TABLES[k].empty_table() for k in ("configstrings", "errors")}
    return {"demos": demos, "frames": frames, "entities": ents, "events": events, **empty}


def record(tmp_path: Path, stage: str, tables: dict, log, params=None, files=None, **kw) -> dict:
    rec = Recording.create(stage, tmp_path)
    log(MemoryContext(tables, files), rec, params, **kw)
    out = rec.save()
    assert out == tmp_path / f"{stage}.rrd" and out.is_file()
    verify = subprocess.run([*rerun_command(), "rrd", "verify", str(out)],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr[-2000:]
    return summary(out)


def test_ingest_view(tmp_path):
    from stages.views import ingest

    s = record(tmp_path, "ingest", {"ingest": ingest_tables()}, ingest.log)
    a, b = DEMO_A[:8], DEMO_B[:8]
    player = s[f"/world/q2dm1/{a}/c0/player"]
    assert player["rows"] == 49                       # 50 frames, one invalid
    assert player["timelines"] == {"frame", "time"}
    # the path breaks at the invalid frame 120 and at the 2000-qu jump at 130
    strips = s[f"/world/q2dm1/{a}/c0/path"]
    assert strips["static_rows"] == 1
    assert strips["instances"]["LineStrips3D:strips"] == 3
    for c in (1, 2):
        assert s[f"/world/q2dm2/{b}/c{c}/player"]["rows"] == 10
        assert s[f"/plots/health/{b}/c{c}"]["rows"] == 10
    assert s[f"/plots/speed/{a}/c0"]["rows"] == 49
    # items: a batch for every kept frame (49), points only in the 10 frames with an item
    items = s[f"/world/q2dm1/{a}/entities/items"]
    assert items["rows"] == 49 and items["instances"]["Points3D:positions"] == 10
    assert s[f"/world/q2dm1/{a}/entities/players"]["instances"]["Points3D:positions"] == 5
    assert not any(k.endswith("entities/other") and v["instances"].get("Points3D:positions")
                   for k, v in s.items())                # brush models are skipped
    assert s[f"/log/{a}"]["rows"] == 2                 # pickup + obituary, not the print


def test_ingest_view_bounds(tmp_path):
    from stages.views import ingest

    s = record(tmp_path, "ingest", {"ingest": ingest_tables()}, ingest.log,
               max_demos=1, max_points=20)
    assert not any(DEMO_B[:8] in k for k in s)          # second demo by path left out
    # 49 valid frames thinned by stride ceil(49 / 20) = 3 -> 17 points
    assert s[f"/world/q2dm1/{DEMO_A[:8]}/c0/player"]["rows"] == 17


def cluster_tables() -> dict[str, pa.Table]:
    """Map q2dm1: 4 waypoints, 120 frames (30 per waypoint), 3 states, 2 situations; map
    base1: 2 waypoints and 10 frames."""
    from schemas import cluster as C

    rng = np.random.default_rng(0)
    centres = np.array([[0, 0, 0], [500, 0, 0], [500, 500, 0], [0, 500, 0]], np.float32)
    wp_ids = np.repeat(np.arange(4), 30)
    pos = centres[wp_ids] + rng.normal(0, 20, (120, 3)).astype(np.float32)
    maps = ["q2dm1"] * 120 + ["base1"] * 10
    pos = np.concatenate([pos, np.zeros((10, 3), np.float32)])
    wp_all = np.concatenate([wp_ids, np.arange(10) % 2])
    asg = _conform_all({"demo_id": [DEMO_A] * 130, "client": [0] * 130, "frame": list(range(130)),
                        "map": maps, "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2],
                        "waypoint": wp_all}, C.ASSIGNMENTS)
    wp = _conform_all({"map": ["q2dm1"] * 4 + ["base1"] * 2, "waypoint": [0, 1, 2, 3, 0, 1],
                       "x": [0, 500, 500, 0, 0, 1], "y": [0, 0, 500, 500, 0, 0], "z": [0.0] * 6,
                       "wins": [30, 30, 30, 30, 5, 5]}, C.WAYPOINTS)
    st = _conform_all({"map": ["q2dm1"] * 3, "state": [0, 1, 2], "x": [0.0, 1, 2], "y": [0.0] * 3,
                       "z": [0.0] * 3, "has_weapon": [0.0, 1, 1], "armor": [0.0, 50, 100],
                       "wins": [40, 40, 40]}, C.STATES)
    sit = _conform_all({"map": ["q2dm1"] * 2, "situation": [0, 1], "health": [100.0, 40],
                        "armor": [0.0, 50], "inventory": [[], ["Railgun"]], "wins": [70, 50]},
                       C.SITUATIONS)
    return {"waypoints": wp, "states": st, "situations": sit, "assignments": asg}


def test_cluster_view(tmp_path):
    from stages.views import cluster

    tabs = cluster_tables()
    hist = pa.table({"map": ["q2dm1"] * 5, "kind": ["waypoints"] * 5, "epoch": list(range(5)),
                     "quantization_error": [900.0, 500, 420, 410, 405]})
    s = record(tmp_path, "cluster", {"cluster": {**tabs, "history": hist}}, cluster.log)
    data = s["/world/q2dm1/data"]
    assert data["static_rows"] == 1 and data["instances"]["Points3D:positions"] == 120
    assert s["/world/base1/data"]["instances"]["Points3D:positions"] == 10
    assert s["/world/q2dm1/waypoints"]["instances"]["Points3D:positions"] == 4
    assert s["/world/q2dm1/states"]["instances"]["Points3D:positions"] == 3
    assert "/bars/situations/q2dm1" in s and "/docs/situations/q2dm1" in s
    assert s["/plots/quantization/q2dm1/waypoints"]["rows"] == 5
    # bounded: 120 positions thinned to 50
    s = record(tmp_path / "b", "cluster", {"cluster": tabs}, cluster.log, max_points=50)
    assert s["/world/q2dm1/data"]["instances"]["Points3D:positions"] == 50
    assert not any(k.startswith("/plots/quantization") for k in s)


def test_win_radii_monotone():
    from stages.views.cluster import win_radii

    r = win_radii(np.array([0, 1, 4, 100]), 6.0, 28.0)
    assert r[0] == pytest.approx(6.0) and r[-1] == pytest.approx(28.0)
    assert np.all(np.diff(r) > 0)
    assert r[2] == pytest.approx(6.0 + 22.0 * 2 / 10)       # sqrt(4) / sqrt(100)


def graph_tables() -> dict[str, pa.Table]:
    """q2dm1: a 4-node square walked 0->1->2->3->0 (P=1 each) plus 0->2 once;
    node 3's only exit is 0. 3 states with transitions."""
    from schemas import graph as G

    nodes = _conform_all({"map": ["q2dm1"] * 5, "waypoint": [0, 1, 2, 3, 4],
                          "x": [0.0, 500, 500, 0, 900], "y": [0.0, 0, 500, 500, 900],
                          "z": [0.0] * 5, "visits": [10, 8, 9, 8, 1],
                          "out_degree": [2, 1, 1, 1, 0]}, G.NODES)
    edges = _conform_all({"map": ["q2dm1"] * 5, "src": [0, 0, 1, 2, 3], "dst": [1, 2, 2, 3, 0],
                          "count": [8, 2, 8, 9, 8], "prob": [0.8, 0.2, 1.0, 1.0, 1.0],
                          "length": [500.0, 707, 500, 500, 500]}, G.EDGES)
    tr = _conform_all({"map": ["q2dm1"] * 4, "state": [0, 0, 1, 2], "next_state": [1, 2, 2, 0],
                       "count": [9, 1, 5, 5], "prob": [0.9, 0.1, 1.0, 1.0]}, G.TRANSITIONS)
    return {"nodes": nodes, "edges": edges, "transitions": tr}


def test_graph_view(tmp_path):
    from stages.views import graph

    s = record(tmp_path, "graph", {"graph": graph_tables()}, graph.log, min_prob=0.15)
    assert s["/world/q2dm1/edges"]["instances"]["LineStrips3D:strips"] == 5
    assert s["/world/q2dm1/nodes"]["instances"]["Points3D:positions"] == 5
    g = s["/graph/q2dm1/states"]
    assert g["instances"]["GraphNodes:node_ids"] == 3
    assert g["instances"]["GraphEdges:edges"] == 3          # 0->2 has P = 0.1 < 0.15
    s = record(tmp_path / "b", "graph", {"graph": graph_tables()}, graph.log, max_edges=2)
    assert s["/world/q2dm1/edges"]["instances"]["LineStrips3D:strips"] == 2


def test_edge_style_orders_by_probability():
    from stages.views.graph import edge_style

    colors, radii = edge_style(np.array([0.0, 0.5, 1.0]))
    assert np.all(np.diff(-radii) > 0)                        # screen points, growing
    assert colors[-1].tolist() == [253, 231, 37]
    assert colors[0].sum() > np.array([68, 1, 84]).sum()     # ramp starts above the darkest


def extract_tables() -> dict[str, pa.Table]:
    """Two trajectories (30 and 10 frames) and 3 primitives."""
    from schemas import extract as E

    n = 40
    demo = [DEMO_A] * 30 + [DEMO_B] * 10
    prim = np.arange(n) % 3
    fwd = np.array([300.0, 0.0, -200.0])[prim]
    actions = _conform_all({
        "demo_id": demo, "client": [0] * n, "frame": list(range(30)) + list(range(10)),
        "map": ["q2dm1"] * n, "time_s": [i * 0.1 for i in range(30)] + [i * 0.1 for i in range(10)],
        "segment": [0] * 30 + [1] * 10, "yaw": [1.0] * n, "pitch": [0.0] * n, "forward": fwd,
        "side": [0.0] * n, "up": [0.0] * n, "primitive": prim}, E.ACTIONS)
    prims = _conform_all({"primitive": [0, 1, 2], "yaw": [1.0] * 3, "pitch": [0.0] * 3,
                          "forward": [300.0, 0, -200], "side": [0.0] * 3, "up": [0.0] * 3,
                          "count": [14, 13, 13]}, E.PRIMITIVES)
    return {"actions": actions, "primitives": prims, "states": E.STATES.empty_table()}


def test_extract_view(tmp_path):
    from stages.views import extract

    s = record(tmp_path, "extract", {"extract": extract_tables()}, extract.log, max_trajectories=1)
    a = DEMO_A[:8]
    for name in ("yaw", "pitch"):
        assert s[f"/plots/turn/{a}/c0/{name}"]["rows"] == 30
    for name in ("forward", "side", "up"):
        assert s[f"/plots/move/{a}/c0/{name}"]["rows"] == 30
    assert s[f"/plots/primitive/{a}/c0"]["rows"] == 30
    assert s[f"/space/now/{a}/c0"]["timelines"] == {"frame", "time"}
    assert not any(DEMO_B[:8] in k for k in s)           # only the longest trajectory
    assert s["/space/actions"]["instances"]["Points3D:positions"] == 40
    assert s["/space/primitives"]["instances"]["Points3D:positions"] == 3


def model_inputs(tmp_path: Path) -> tuple[dict, Path]:
    """Graph tables of the square plus one pattern 0->1->2->3 in situation 0, and the
    model stage's own run on them (its artifacts written to ``tmp_path``)."""
    from schemas import graph as G
    from stages import STAGES

    g = graph_tables()
    g["patterns"] = _conform_all({"map": ["q2dm1"] * 4, "pattern": [0] * 4, "situation": [0] * 4,
                                  "step": [0, 1, 2, 3], "waypoint": [0, 1, 2, 3],
                                  "demo_id": [DEMO_A] * 4, "client": [0] * 4, "segment": [0] * 4,
                                  "frame": [0, 5, 10, 15], "ends_in_change": [True] * 4}, G.PATTERNS)
    g["forward"] = _conform_all({"map": ["q2dm1"] * 2, "state": [0, 1], "primitive": [0, 0],
                                 "next_state": [1, 2], "count": [1, 1], "prob": [1.0, 1.0]}, G.FORWARD)
    g["action_given_state"] = _conform_all({"map": ["q2dm1"] * 2, "state": [0, 1],
                                            "primitive": [0, 0], "count": [1, 1],
                                            "prob": [1.0, 1.0]}, G.ACTION_GIVEN_STATE)
    g["action_given_prev"] = _conform_all({"map": ["q2dm1"], "prev_primitive": [0], "primitive": [0],
                                           "count": [1], "prob": [1.0]}, G.ACTION_GIVEN_PREV)
    g["action_prior"] = _conform_all({"map": ["q2dm1"], "primitive": [0], "count": [1],
                                      "prob": [1.0]}, G.ACTION_PRIOR)
    from schemas import cluster as C

    cl = {name: C.TABLES[name].empty_table() for name in ("states", "situations", "assignments")}
    prims = pa.table({"primitive": pa.array([0], pa.int32())})
    ctx = MemoryContext({"graph": g, "cluster": cl, "extract": {"primitives": prims}})
    model = next(st for st in STAGES if st.name == "model")  # the stage, through its registry
    out = model.run(ctx, PARAMS["model"])
    folder = tmp_path / "model"
    for rel, data in ctx.written.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_bytes(data)
    return {"graph": g, "model": dict(out)}, folder


def test_model_view(tmp_path):
    from stages.views import model

    tabs, folder = model_inputs(tmp_path)
    rec = Recording.create("model", tmp_path / "rec")
    model.log(MemoryContext(tabs, files={"model": folder}), rec, PARAMS["model"])
    s = summary(rec.save())
    n_sit = tabs["model"]["forces"].column("situation").to_numpy()
    assert 0 in n_sit
    assert s["/world/q2dm1/field/s0/potential"]["instances"]["Points3D:positions"] == 5
    assert s["/world/q2dm1/graph"]["instances"]["LineStrips3D:strips"] == 5
    human = s["/world/q2dm1/runs/p0/human"]
    assert human["rows"] == 4 and human["timelines"] == {"frame", "time"}
    # the agent's walk is replayed by the stage's own goal_reach: same number of moves
    steps = tabs["model"]["goal_reach"].column("steps").to_pylist()[0]
    assert s["/world/q2dm1/runs/p0/bot"]["rows"] == steps + 1


def test_evaluate_view(tmp_path):
    from schemas import evaluate as V
    from stages.views import evaluate

    metrics = _conform_all({
        "map": ["q2dm1"] * 3, "test_demo": ["all"] * 3,
        "metric": ["next_waypoint_nll"] * 2 + ["table1_solved"],
        "model": ["graph", "uniform", "potential_field"], "value": [1.5, 3.0, 0.5],
        "steps": [100, 100, 8]}, V.METRICS)
    # task 0 from SP1-SP4, and from the human's own start (spawn 0) with its paths
    runs = _conform_all({
        "map": ["q2dm1"] * 5, "test_demo": [DEMO_A] * 5, "model": ["potential_field"] * 5,
        "task": [0] * 5, "spawn": [1, 2, 3, 4, 0], "start": [0, 1, 2, 3, 0],
        "goals": [[2, 3]] * 5, "goals_reached": [2, 2, 1, 0, 2],
        "solved": [True, True, False, False, True], "time_s": [12.34, 20.0, None, None, 9.0],
        "human_s": [10.0] * 5, "moves": [5, 8, 40, 40, 4],
        "path": [None] * 4 + [[0, 1, 2, 3]], "human_path": [None] * 4 + [[0, 2, 3]]}, V.RUNS)
    wps = _conform_all({"map": ["q2dm1"] * 4, "test_demo": [DEMO_A] * 4, "waypoint": [0, 1, 2, 3],
                        "x": [0.0, 100, 200, 300], "y": [0.0] * 4, "z": [0.0] * 4}, V.WAYPOINTS)
    report = tmp_path / "ev"
    report.mkdir()
    (report / "report.md").write_text("# report\n")
    rec = Recording.create("evaluate", tmp_path / "rec")
    evaluate.log(MemoryContext({"evaluate": {"metrics": metrics, "runs": runs, "waypoints": wps}},
                               files={"evaluate": report}), rec, None)
    s = summary(rec.save())
    run = f"/world/q2dm1/runs/{DEMO_A[:8]}/potential_field/t0"
    assert s[f"{run}/path"]["instances"]["LineStrips3D:strips"] == 1
    assert s[f"{run}/goals"]["instances"]["Points3D:positions"] == 2
    assert s[f"/world/q2dm1/folds/{DEMO_A[:8]}/waypoints"]["instances"]["Points3D:positions"] == 4
    assert {k for k in s if k.startswith("/bars/")} == {
        "/bars/q2dm1/next_waypoint_nll/graph", "/bars/q2dm1/next_waypoint_nll/uniform",
        "/bars/q2dm1/table1_solved/potential_field"}
    assert "/docs/report" in s and "/docs/table1/q2dm1" in s
    text = evaluate.table1(__import__("polars").from_arrow(runs), "q2dm1")
    assert "| own | SP1 | SP2 | SP3 | SP4 | human |" in text
    assert "| 9.0 | 12.3 | 20.0 | - | - | 10.0 |" in text and "solved: 60% of 5 runs" in text


@pytest.mark.corpus
def test_ingest_view_on_corpus(tmp_path, corpus_dir):
    """Every corpus demo: one trajectory point per valid frame of each client, one
    text entry per pickup/obituary, a path per client; the file verifies."""
    import polars as pl

    from stages.demo.reader import read_demo
    from stages.views import ingest

    parts = [read_demo(p) for p in sorted(corpus_dir.glob("*.*2"))]
    tabs = {k: pa.concat_tables([conform(p[k], s) for p in parts]) for k, s in S.TABLES.items()}
    s = record(tmp_path, "ingest", {"ingest": tabs}, ingest.log)
    demos = pl.from_arrow(tabs["demos"]).filter(pl.col("frames") > 0)
    assert len(demos) == len(parts) <= ingest.MAX_DEMOS
    frames = pl.from_arrow(tabs["frames"]).filter(pl.col("valid"))
    counts = frames.group_by(["demo_id", "client"]).len()
    maps = dict(demos.select(["demo_id", "map"]).iter_rows())
    for demo_id, client, n in counts.iter_rows():
        base = f"/world/{maps[demo_id]}/{demo_id[:8]}/c{client}"
        assert s[f"{base}/player"]["rows"] == n, base
        assert s[f"{base}/player"]["timelines"] == {"frame", "time"}
        assert s[f"{base}/path"]["static_rows"] == 1
    ev = pl.from_arrow(tabs["events"]).filter(pl.col("kind").is_in(["pickup", "obituary"]))
    for demo_id, n in ev.group_by("demo_id").len().iter_rows():
        assert s[f"/log/{demo_id[:8]}"]["rows"] == n
    # the .mvd2 holds several players: each gets its own trajectory
    mvd = demos.filter(pl.col("path").str.ends_with(".mvd2"))["demo_id"].to_list()
    assert all(sum(k.startswith(f"/world/q2dm1/{d[:8]}/c") and k.endswith("/player") for k in s) > 1
               for d in mvd)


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
