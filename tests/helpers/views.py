"""Small tables built to the real schemas for the view tests, and ``record``: log them
through a ``MemoryContext``, save the .rrd, check it with ``rerun rrd verify`` and read it
back with ``recording.summary``."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pyarrow as pa

from pipeline.recording import Recording, summary
from pipeline.schema import conform
from pipeline.testing import MemoryContext
from pipeline.view import rerun_command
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
    # demo A: an item at every frame 100..109, a player at 100..104, a brush model always;
    # as the table holds them: a row where each appears, one where it leaves
    ents = _conform_all({
        "demo_id": [DEMO_A] * 6, "frame": [100, 110, 100, 105, 100, 110],
        "number": [40, 40, 2, 2, 60, 60], "modelindex": [12, 12, 255, 255, 3, 3],
        "model": ["models/items/armor/body/tris.md2"] * 2 + [None] * 2 + ["*3"] * 2,
        "origin_x": [1.0] * 6, "origin_y": [2.0] * 6, "origin_z": [3.0] * 6,
        "removed": [False, True] * 3}, S.ENTITIES)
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
