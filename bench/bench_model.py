"""Benchmark: load a model artifact and take 10,000 decisions (target: well under 1 s).

The model is fitted on a synthetic corpus of the papers' sizes (1,100 waypoints
on a 3-D grid, 200 states, 150 primitives, 40 situations), so the figure does
not depend on the shared corpus. Run: ``.venv/bin/python -m bench.bench_model``.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa

N_WAYPOINTS, N_STATES, N_PRIMITIVES, N_SITUATIONS = 1100, 200, 150, 40
N_FRAMES, N_DECISIONS = 60_000, 10_000


def synthetic_cluster(seed: int = 0) -> dict[str, pa.Table]:
    """Random walks on an 11 x 10 x 10 grid of waypoints, 600-frame segments."""
    rng = np.random.default_rng(seed)
    shape = (11, 10, 10)
    grid = np.stack(np.unravel_index(np.arange(N_WAYPOINTS), shape), axis=1)
    steps = np.eye(3, dtype=np.int64)[rng.integers(0, 3, N_FRAMES)] * rng.choice([-1, 1], (N_FRAMES, 1))
    steps[rng.random(N_FRAMES) < 0.5] = 0  # players stay on a node for a few frames
    pos = np.cumsum(steps, axis=0) % np.array(shape)  # a torus: wrap-around moves are edges too
    wp = np.ravel_multi_index(pos.T, shape)
    seg = np.arange(N_FRAMES) // 600
    sit = (np.arange(N_FRAMES) // 150) % N_SITUATIONS
    assignments = pa.table({
        "demo_id": ["bench"] * N_FRAMES, "client": np.zeros(N_FRAMES, np.int16),
        "frame": np.arange(N_FRAMES, dtype=np.int32), "map": ["bench"] * N_FRAMES,
        "segment": seg, "waypoint": wp.astype(np.int32), "situation": sit.astype(np.int32),
        "state": (wp * N_STATES // N_WAYPOINTS).astype(np.int32),
        "primitive": rng.integers(0, N_PRIMITIVES, N_FRAMES).astype(np.int32)})
    xyz = grid * 64.0
    waypoints = pa.table({"map": ["bench"] * N_WAYPOINTS, "waypoint": np.arange(N_WAYPOINTS),
                          "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2],
                          "wins": np.ones(N_WAYPOINTS, np.int64)})
    at = xyz[np.arange(N_STATES) * N_WAYPOINTS // N_STATES]  # each state where its waypoints start
    states = pa.table({"map": ["bench"] * N_STATES, "state": np.arange(N_STATES),
                       "x": at[:, 0], "y": at[:, 1], "z": at[:, 2],
                       "has_weapon": np.zeros(N_STATES), "armor": np.zeros(N_STATES),
                       "wins": np.ones(N_STATES, np.int64)})
    return {"assignments": assignments, "waypoints": waypoints, "states": states}


def main() -> dict:
    from stages.learn.artifact import load
    from stages.learn.controllers import FitParams, fit_map
    from stages.learn.graph_tables import build_tables

    t0 = time.perf_counter()
    cl = synthetic_cluster()
    tables = build_tables(cl["assignments"], cl["waypoints"], cl["states"], distances=False,
                          n_primitives=N_PRIMITIVES)
    t1 = time.perf_counter()
    fitted = fit_map(tables, cl["states"], params=FitParams(), map_name="bench",
                     n_primitives=N_PRIMITIVES)
    t2 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        fitted.save(Path(tmp) / "bench")
        rng = np.random.default_rng(1)
        states = rng.integers(0, N_STATES, N_DECISIONS)
        t3 = time.perf_counter()
        m = load(Path(tmp) / "bench")
        t4 = time.perf_counter()
        prev = None
        for s in states:
            prev = m.policy.decide(int(s), prev).primitive
        t5 = time.perf_counter()
        node = 0
        for i in range(N_DECISIONS):
            node = m.potential_field.step(node, i // 500 % N_SITUATIONS).node
        t6 = time.perf_counter()
    res = {"bench": "model", "waypoints": N_WAYPOINTS, "states": N_STATES,
           "primitives": N_PRIMITIVES, "graph_tables_s": round(t1 - t0, 3),
           "fit_s": round(t2 - t1, 3), "load_s": round(t4 - t3, 4),
           "decisions": N_DECISIONS, "decisions_s": round(t5 - t4, 4),
           "load_plus_decisions_s": round(t5 - t3, 4), "target_s": 1.0,
           "field_steps_s": round(t6 - t5, 4)}
    print(json.dumps(res))
    return res

if __name__ == "__main__":
    main()
