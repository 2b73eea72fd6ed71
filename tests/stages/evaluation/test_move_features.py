"""bc's situation features skip the spots the player emptied itself (item availability).

A corridor 0-1-2-3-4-5 (100 qu apart) with a Health at 1 and one at 5. The player walks
0 -> 1 -> 2 -> 3 and takes the Health at 1. At 1 the nearest Health is the one it stands
on, which it has just emptied: the move 1 -> 2 leads away from it (toward = -1 per qu)
but toward the one at 5, the nearest it can have (+1). Once the 30 s of a Health's
respawn (baseq2 ``Pickup_Health``) have passed, the spot at 1 counts again.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from stages.evaluation import move_features as MF
from stages.evaluation.tasks import Spot
from stages.learn import item_availability as IA
from stages.learn.next_waypoint import FEATURES, candidate_features

XYZ = np.array([[100.0 * i, 0, 0] for i in range(6)])
EDGES = pl.DataFrame({"src": [0, 1, 2, 3, 4, 1, 2, 3, 4, 5], "dst": [1, 2, 3, 4, 5, 0, 1, 2, 3, 4],
                      "length": [100.0] * 10})
SPOTS = [Spot("Health", 1, (100.0, 0.0, 0.0)), Spot("Health", 5, (500.0, 0.0, 0.0))]
TO_HEALTH = FEATURES.index("to_health")


def _walk(pickup_frame: int, t0: int = 0):
    """Steps, states and the pickup of the walk 0 -> 1 -> 2 -> 3 (3 frames a waypoint from
    frame ``t0``), the Health at 1 taken at ``pickup_frame``; candidates are both neighbours."""
    path = [0, 1, 2, 3]
    frames = np.arange(len(path) * 3) + t0
    wp = np.repeat(path, 3)
    states = pl.DataFrame({"demo_id": "d", "client": np.zeros(len(frames), np.int16), "frame": frames,
                           "x": XYZ[wp, 0], "y": 0.0, "z": 0.0, "health": 40.0, "armor": 0.0,
                           "inventory": [["Blaster"]] * len(frames)})
    steps = pl.DataFrame({"demo_id": "d", "client": np.zeros(3, np.int16), "segment": 0,
                          "frame": t0 + np.array([0, 3, 6]), "h1": path[:3], "h2": [None, 0, 1],
                          "dst": path[1:]}).cast({"h2": pl.Int64})
    probs = pl.DataFrame({"row": [0, 1, 1, 2, 2], "dst": [1, 0, 2, 1, 3], "base": 0.5, "p": 0.5})
    pickups = pl.DataFrame({"demo_id": ["d"], "client": pl.Series([0], dtype=pl.Int16),
                            "frame": [pickup_frame], "item": ["Health"]})
    return steps, states, probs, pickups


def _toward_health(steps, states, probs, pickups, life=None) -> dict[tuple[int, int], float]:
    ctx = MF.context(SPOTS, EDGES, XYZ, states, pickups)
    x, cand = MF.features(steps, probs, ctx, life)
    return {(int(r), int(d)): float(v) for r, d, v in zip(cand["row"], cand["dst"], x[:, TO_HEALTH])}


@pytest.mark.parametrize("pickup_frame", [3, 4])  # on entering 1, or a frame later while at 1
def test_the_spot_just_emptied_is_not_the_nearest(pickup_frame):
    got = _toward_health(*_walk(pickup_frame))
    assert got[(1, 2)] == pytest.approx(1.0)  # toward the Health at 5
    assert got[(1, 0)] == pytest.approx(-1.0)
    assert got[(2, 3)] == pytest.approx(1.0)  # and on: 1 stays empty
    assert got[(0, 1)] == pytest.approx(1.0)  # before the pickup, 1 was the nearest


def test_without_the_pickup_the_nearest_is_the_spot_stood_on():
    steps, states, probs, pickups = _walk(4)
    got = _toward_health(steps, states, probs, pickups.clear())
    assert got[(1, 2)] == pytest.approx(-1.0) and got[(2, 3)] == pytest.approx(-1.0)


def test_a_pickup_at_the_next_waypoint_does_not_leak_the_move():
    """The Health at 1 taken while the player walks 0 -> 1 but before it entered 1 (frame 2,
    within reach): at the step at 0 it is not yet counted, whatever the player then does."""
    got = _toward_health(*_walk(2))
    assert got[(0, 1)] == pytest.approx(1.0)


def test_a_respawned_spot_is_the_nearest_again():
    steps, states, probs, pickups = _walk(4, t0=400)
    pickups = pickups.with_columns(frame=pl.lit(400 + 3 - 301))  # 30.1 s before entering 1
    states = pl.concat([states, states.head(1).with_columns(frame=pl.lit(102, states["frame"].dtype),
                                                            x=pl.lit(100.0))])
    got = _toward_health(steps, states, probs, pickups)
    assert got[(1, 2)] == pytest.approx(-1.0)


def test_a_bots_single_step_gives_the_batch_features():
    """The artifact's path (``taken_of_status`` from the bot's own pickups) gives the fold's
    row: one rule on both sides (at 1, 0.3 s into the life, 0 entered once before)."""
    steps, states, probs, pickups = _walk(4)
    ctx = MF.context(SPOTS, EDGES, XYZ, states, pickups)
    x, cand = MF.features(steps, probs, ctx)
    sel = (cand["row"] == 1).to_numpy()
    dst = cand["dst"].to_numpy()[sel]
    n = len(dst)
    node, kind = IA.taken_of_status([("Health", 1, 0.2)], ctx.spots)
    one = candidate_features(XYZ, ctx.kinds, ctx.weapon_dist, np.full(n, 1), np.full(n, 0), dst,
                             np.full(n, 0.5), np.full(n, 0.5), (dst == 0).astype(float),
                             np.full(n, 40.0), np.zeros(n), None, np.full(n, 0.3), ctx.spots, np.tile(node, (n, 1)),
                             np.tile(kind, (n, 1)))
    np.testing.assert_allclose(one, x[sel])
    stale, _ = IA.taken_of_status([("Health", 1, 30.5)], ctx.spots)
    assert (stale == -1).all()  # past the respawn: nothing empty


def test_respawn_times_are_baseq2s():
    assert IA.respawn_s("Armor Shard") == 20 and IA.respawn_s("Health") == 30
    assert IA.respawn_s("Rockets") == 30 and IA.respawn_s("Railgun") == 30
    assert IA.respawn_s("Quad Damage") == 60 and IA.respawn_s("Ammo Pack") == 180
