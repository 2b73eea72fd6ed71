"""Planted assignments whose evaluation answers are known (for the evaluate tests)."""

from __future__ import annotations

import numpy as np
import polars as pl


def walk(demo: str, nodes: list[int], *, dwell: int = 3, segment: int = 0, client: int = 0,
         map_name: str = "corridor", start_frame: int = 0, state_offset: int = 0,
         situations: list[int] | None = None) -> pl.DataFrame:
    """Frames of one trajectory visiting ``nodes`` in order, ``dwell`` frames each.

    Waypoint = node; state = node + ``state_offset``; primitive = 1 while the
    player is about to leave a node, else 0; positions lie on the x axis at
    100 qu per node, 10 frames per second.
    """
    wp = np.repeat(np.asarray(nodes, np.int32), dwell)
    n = len(wp)
    leaving = np.zeros(n, np.int32)
    leaving[dwell - 1::dwell] = 1
    sit = (np.repeat(np.asarray(situations, np.int32), dwell) if situations is not None
           else np.zeros(n, np.int32))
    frame = start_frame + np.arange(n, dtype=np.int32)
    return pl.DataFrame({
        "demo_id": [demo] * n, "client": np.full(n, client, np.int16), "frame": frame,
        "map": [map_name] * n, "segment": np.full(n, segment, np.int32),
        "waypoint": wp, "situation": sit, "state": wp + state_offset, "primitive": leaving,
        "x": wp.astype(np.float32) * 100.0, "y": np.zeros(n, np.float32),
        "z": np.zeros(n, np.float32), "time_s": frame / 10.0,
    })


def corridor(n_demos: int = 3, length: int = 10, walks: int = 2) -> pl.DataFrame:
    """``n_demos`` demos, each walking 0..length-1 ``walks`` times (one segment per walk)."""
    parts = [walk(f"d{d}", list(range(length)), segment=w, start_frame=1000 * w)
             for d in range(n_demos) for w in range(walks)]
    return pl.concat(parts)

