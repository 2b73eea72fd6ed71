"""Extract tables of made-up trajectories and the cluster stage run on them in memory."""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline.schema import conform
from pipeline.testing import MemoryContext
from schemas.cluster import TABLES
from schemas.extract import ACTIONS, STATES
from stages import cluster


def states_table(pos, *, map_name="m1", demo="d1", client=0, has_weapon=None, armor=None,
                 health=None, inventory=None, alive=None) -> tuple[pa.Table, pa.Table]:
    """extract ``states`` and ``actions`` tables for one trajectory (primitive = frame % 3)."""
    pos = np.asarray(pos, np.float64)
    n = len(pos)
    frame = np.arange(n)
    col = lambda v, d: [d] * n if v is None else list(v)  # noqa: E731
    st = pl.DataFrame({
        "demo_id": [demo] * n, "client": [client] * n, "frame": frame, "map": [map_name] * n,
        "time_s": frame * 0.1, "segment": np.zeros(n, np.int64), "break_reason": ["start"] + [None] * (n - 1),
        "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2], "alive": col(alive, True),
        "health": col(health, 100), "armor": col(armor, 0), "weapon": ["Blaster"] * n,
        "inventory": col(inventory, ["Blaster"]), "has_weapon": col(has_weapon, False),
    }, strict=False)
    ac = pl.DataFrame({
        "demo_id": [demo] * n, "client": [client] * n, "frame": frame, "map": [map_name] * n,
        "time_s": frame * 0.1, "segment": np.zeros(n, np.int64), "yaw": np.zeros(n), "pitch": np.zeros(n),
        "forward": np.zeros(n), "side": np.zeros(n), "up": np.zeros(n),
        "demo_forward": np.zeros(n), "demo_side": np.zeros(n), "demo_up": np.zeros(n),
        "terminal": [False] * (n - 1) + [True], "primitive": frame % 3,
    })
    return conform(st.to_arrow(), STATES), conform(ac.to_arrow(), ACTIONS)


def run(parts, **params):
    st = pa.concat_tables([p[0] for p in parts])
    ac = pa.concat_tables([p[1] for p in parts])
    ctx = MemoryContext({"extract": {"states": st, "actions": ac}})
    out = cluster.run(ctx, cluster.Params(**params))
    return {k: pl.from_arrow(conform(v, TABLES[k], k)) for k, v in out.items()}, ctx


def square_loop(n=400, side=512.0, seed=0):
    """Positions going round a square corridor, a little noise."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 4, n, endpoint=False)
    leg, t = np.floor(s).astype(int), (s % 1) * side
    corners = np.array([[0, 0], [side, 0], [side, side], [0, side], [0, 0]])
    xy = corners[leg] + (corners[leg + 1] - corners[leg]) / side * t[:, None]
    return np.c_[xy + rng.normal(0, 4, (n, 2)), np.full(n, 24.0)]
