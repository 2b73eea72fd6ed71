"""extract: segments, inventory, action vectors and primitives, on built and real frames."""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from pipeline.testing import MemoryContext
from pipeline.schema import conform
from schemas.extract import TABLES
from schemas.ingest import DEMOS, EVENTS, FRAMES
from stages import extract

DT = 0.1  # s per serverframe


def frames_table(pos, *, demo="d1", client=0, yaw=None, pitch=None, vel=None, frame=None,
                 health=None, pm_type=None, pm_flags=None, weapon="models/weapons/v_blast/tris.md2",
                 valid=None) -> pa.Table:
    """An ingest ``frames`` table for one trajectory; velocity from positions unless given."""
    pos = np.asarray(pos, np.float64)
    n = len(pos)
    frame = np.arange(1, n + 1) if frame is None else np.asarray(frame)
    if vel is None:
        vel = np.vstack([np.diff(pos, axis=0) / DT, np.zeros((1, 3))]) if n > 1 else np.zeros((n, 3))
    col = lambda v, d: np.full(n, d) if v is None else np.asarray(v)  # noqa: E731
    t = pa.table({
        "demo_id": [demo] * n, "client": col(None, client), "pov": [True] * n, "frame": frame,
        "time_s": (frame - frame[0]) * DT, "valid": col(valid, True),
        "origin_x": pos[:, 0], "origin_y": pos[:, 1], "origin_z": pos[:, 2],
        "velocity_x": vel[:, 0], "velocity_y": vel[:, 1], "velocity_z": vel[:, 2],
        "pitch": col(pitch, 0.0), "yaw": col(yaw, 0.0), "roll": np.zeros(n),
        "pm_type": col(pm_type, 0), "pm_flags": col(pm_flags, 0), "gunindex": np.ones(n),
        "weapon": [weapon] * n if isinstance(weapon, str) else list(weapon),
        "health": col(health, 100), "armor": np.zeros(n), "ammo": np.zeros(n), "frags": np.zeros(n),
        "stats": [[0] * 32] * n,
    })
    return conform(t, FRAMES)


def ingest(frames: list[pa.Table], pickups=(), maps=None) -> dict[str, pa.Table]:
    fr = pa.concat_tables(frames)
    ids = sorted(set(fr["demo_id"].to_pylist()))
    maps = maps or {d: "testmap" for d in ids}
    demos = pl.DataFrame({"demo_id": ids, "map": [maps[d] for d in ids]})
    demos = conform(demos.with_columns([pl.lit(None).alias(f.name) for f in DEMOS
                                        if f.name not in demos.columns]).to_arrow(), DEMOS)
    ev = pl.DataFrame(list(pickups), schema={"demo_id": pl.String, "frame": pl.Int32, "client": pl.Int16,
                                             "item": pl.String}, orient="row")
    ev = ev.with_columns(pl.lit("pickup").alias("kind"))
    ev = conform(ev.with_columns([pl.lit(None).alias(f.name) for f in EVENTS
                                  if f.name not in ev.columns]).to_arrow(), EVENTS)
    return {"frames": fr, "demos": demos, "events": ev}


def run(tables, **params):
    ctx = MemoryContext({"ingest": tables})
    out = extract.run(ctx, extract.Params(**params))
    return {k: pl.from_arrow(conform(v, TABLES[k], k)) for k, v in out.items()}, ctx.warnings


def corridor(n=40, speed=300.0, yaw=0.0):
    pos = np.c_[np.arange(n) * speed * DT, np.zeros(n), np.zeros(n)]
    return pos, np.full(n, yaw)


def test_view_frame_velocity_and_turns():
    """Running +x: facing +x is pure forward, facing +y (yaw 90) it is to the right."""
    pos, _ = corridor()
    yaw = np.where(np.arange(40) < 20, 0.0, 90.0)
    out, _ = run(ingest([frames_table(pos, yaw=yaw)]), n_primitives=2)
    a = out["actions"]
    np.testing.assert_allclose(a["forward"][:19], 300.0, atol=1e-3)
    np.testing.assert_allclose(a["side"][:19], 0.0, atol=1e-3)
    np.testing.assert_allclose(a["side"][20:39], 300.0, atol=1e-3)   # right = (sin yaw, -cos yaw)
    np.testing.assert_allclose(a["forward"][20:39], 0.0, atol=1e-3)
    assert a["yaw"][19] == pytest.approx(90.0) and a["yaw"].abs().sum() == pytest.approx(90.0)


def test_yaw_change_wraps_and_absolute_variant():
    pos, _ = corridor(6)
    yaw = np.array([170.0, 179.0, -175.0, 175.0, 0.0, 359.0])   # +9, +6, -10, -175, -1
    out, _ = run(ingest([frames_table(pos, yaw=yaw)]), n_primitives=2)
    np.testing.assert_allclose(out["actions"]["yaw"].to_numpy(), [9, 6, -10, -175, -1, 0], atol=1e-4)
    assert out["actions"]["terminal"].to_list() == [False] * 5 + [True]
    absolute, _ = run(ingest([frames_table(pos, yaw=yaw)]), n_primitives=2, angles="absolute")
    np.testing.assert_allclose(absolute["actions"]["yaw"].to_numpy(), [170, 179, -175, 175, 0, -1], atol=1e-4)


def test_breaks_respawn_teleport_gap():
    """One trajectory with a death, a teleport and a missing-frames gap -> four segments."""
    pos, _ = corridor(40)
    pos[25:] += [3000.0, 0, 0]                       # teleport between frames 25 and 26
    health = np.full(40, 100)
    health[8:12] = 0                                 # dead for 4 frames, back at frame 13
    frame = np.arange(1, 41)
    frame[32:] += 5                                  # serverframes 33..37 never arrived
    vel = np.tile([300.0, 0, 0], (40, 1))
    out, _ = run(ingest([frames_table(pos, frame=frame, health=health, vel=vel)]), n_primitives=2)
    st, ac = out["states"], out["actions"]
    breaks = st.filter(pl.col("break_reason").is_not_null())
    assert breaks["frame"].to_list() == [1, 13, 26, 38]
    assert breaks["break_reason"].to_list() == ["start", "respawn", "teleport", "gap"]
    assert st["segment"].unique().sort().to_list() == [0, 1, 2, 3]
    assert ac.filter(pl.col("terminal"))["frame"].to_list() == [12, 25, 32, 45]
    assert st["alive"].all()                          # pm_type stayed normal


def test_inventory_pickups_weapon_models_and_respawn_reset():
    pos, _ = corridor(30)
    health = np.full(30, 100)
    health[15] = 0                                    # dies at frame 16, respawns at 17
    weapon = ["models/weapons/v_blast/tris.md2"] * 30
    weapon[8:12] = ["models/weapons/v_shotg2/tris.md2"] * 4
    pickups = [("d1", 5, 0, "Railgun"), ("d1", 6, 0, "shells"), ("d1", 20, 0, "Quad Damage"),
               ("d1", 21, 0, "Mymod Hook")]
    out, _ = run(ingest([frames_table(pos, health=health, weapon=weapon)], pickups), n_primitives=2)
    st = out["states"].sort("frame")
    inv = dict(zip(st["frame"].to_list(), st["inventory"].to_list()))
    assert inv[4] == ["Blaster"]
    assert inv[5] == ["Blaster", "Railgun"]           # Shells are ammo, never held
    assert inv[9] == ["Blaster", "Railgun", "Super Shotgun"]
    assert inv[16] == ["Blaster", "Railgun", "Super Shotgun"]   # still the dead life
    assert inv[17] == ["Blaster"]                      # respawn resets
    assert inv[22] == ["Blaster", "Mymod Hook", "Quad Damage"]  # a mod's item passes through
    assert st.filter(pl.col("has_weapon"))["frame"].to_list() == list(range(5, 17))
    assert st["weapon"][9] == "Super Shotgun"
    shotgun, _ = run(ingest([frames_table(pos, health=health, weapon=weapon)], pickups), n_primitives=2,
                     weapon_of_interest="super shotgun")           # any spelling of a baseq2 name
    assert shotgun["states"].filter(pl.col("has_weapon"))["frame"].to_list() == list(range(9, 17))


def test_invalid_frames_dropped_and_map_joined():
    pos, _ = corridor(10)
    valid = np.ones(10, bool)
    valid[3] = False
    tables = ingest([frames_table(pos, valid=valid), frames_table(pos, demo="d2", client=3)],
                    maps={"d1": "q2dm1", "d2": "base3"})
    out, _ = run(tables, n_primitives=2)
    st = out["states"]
    assert st.height == 19 and 4 not in st.filter(pl.col("demo_id") == "d1")["frame"].to_list()
    assert dict(st.group_by("demo_id").agg(pl.col("map").first()).iter_rows()) == {"d1": "q2dm1", "d2": "base3"}
    assert st.filter(pl.col("break_reason") == "gap").height == 1   # frame 3 -> 5


def _random_walk(seed, n=600):
    rng = np.random.default_rng(seed)
    vel = np.c_[rng.normal(0, 200, (n, 2)), rng.normal(0, 50, n)]
    pos = np.cumsum(vel * DT, axis=0)
    return frames_table(pos, vel=vel, yaw=np.cumsum(rng.normal(0, 10, n)) % 360,
                        pitch=rng.normal(0, 5, n), demo=f"w{seed}")


def test_primitives_inside_bounds_every_action_assigned_and_deterministic():
    tables = ingest([_random_walk(0), _random_walk(1)])
    out, warns = run(tables, n_primitives=20)
    a, p = out["actions"], out["primitives"]
    assert not warns and p.height == 20 and a["primitive"].null_count() == 0
    fit = a.filter(~pl.col("terminal"))
    for c in extract.ACTION_COLUMNS:
        assert fit[c].min() <= p[c].min() and p[c].max() <= fit[c].max()
    assert p["count"].sum() == a.height
    assert p["count"].to_list() == a["primitive"].value_counts().sort("primitive")["count"].to_list()
    again, _ = run(tables, n_primitives=20)
    for k in out:
        assert out[k].equals(again[k])
    minibatch, _ = run(tables, n_primitives=20, minibatch_above=100)   # MiniBatchKMeans path
    for c in extract.ACTION_COLUMNS:
        assert fit[c].min() <= minibatch["primitives"][c].min()
        assert minibatch["primitives"][c].max() <= fit[c].max()


def test_too_few_actions_warns_and_shrinks():
    pos, yaw = corridor(5)
    out, warns = run(ingest([frames_table(pos, yaw=yaw)]), n_primitives=175)
    assert out["primitives"].height == 1            # all 4 fit actions are the same vector
    assert any("fewer than n_primitives=175" in w for w in warns)
    assert out["actions"]["primitive"].null_count() == 0


def test_a_nan_position_never_makes_a_nan_action():
    pos, _ = corridor(12)
    pos = np.asarray(pos, float)
    pos[4] = np.nan   # motion is an origin difference: none may span the bad frame
    out, _ = run(ingest([frames_table(pos, vel=np.tile([300.0, 0, 0], (12, 1)))]), n_primitives=3)
    a = out["actions"]
    assert a.select("forward", "side", "up").to_numpy().astype(float).round(6).tolist().count(
        [300.0, 0.0, 0.0]) == 11          # every frame but the bad one (ends: backward) ...
    assert np.isfinite(a.select("forward", "side", "up").to_numpy()).all()
    bad = out["states"].filter(pl.col("frame") == 5)
    assert bad["break_reason"][0] == "teleport"                      # ... which is cut off alone
    assert out["states"].filter(pl.col("segment") == bad["segment"][0]).height == 1


CORPUS_Q2DM1 = ["qase-q2dm1.dm2", "libq2-test.dm2", "q2demo-test10.dm2"]


def corpus_ingest(corpus_dir, names=CORPUS_Q2DM1):
    from stages.demo.reader import read_demo

    parts = [read_demo(corpus_dir / n) for n in names]
    return {k: pa.concat_tables([t[k] for t in parts]) for k in ("frames", "events", "demos")}


@pytest.mark.slow
@pytest.mark.corpus
def test_corpus_q2dm1_demos(corpus_dir):
    tables = corpus_ingest(corpus_dir)
    n_valid = pl.from_arrow(tables["frames"]).filter("valid").height
    out, _ = run(tables)
    a, p = out["actions"], out["primitives"]
    assert a.height == out["states"].height == n_valid > 4000
    assert a["primitive"].null_count() == 0 and p.height == 175
    fit = a.filter(~pl.col("terminal"))
    for c in extract.ACTION_COLUMNS:
        assert fit[c].min() <= p[c].min() and p[c].max() <= fit[c].max()
    # the qase bot collects weapons: inventories grow, and it holds the Rocket Launcher
    st = out["states"]
    assert st["inventory"].list.len().max() >= 5
    assert (st["weapon"] == "Rocket Launcher").sum() > 1000
    again, _ = run(tables)
    for k in out:
        assert out[k].equals(again[k])


def test_missing_velocity_from_positions():
    """.mvd2 frames carry no velocity: it comes from position differences within segments."""
    pos, _ = corridor(20)
    pos[10:] += [5000.0, 0, 0]                        # teleport: never differenced across
    t = pl.from_arrow(frames_table(pos)).with_columns(
        *[pl.lit(None, pl.Float32).alias(f"velocity_{a}") for a in "xyz"], pl.lit(None, pl.Int16).alias("pm_flags"))
    out, warns = run(ingest([conform(t.to_arrow(), FRAMES)]), n_primitives=2)
    a = out["actions"]
    assert not any("NaN" in w for w in warns)
    np.testing.assert_allclose(a["forward"].to_numpy(), 300.0, rtol=1e-5)  # also at the break
    assert out["states"]["break_reason"].to_list().count("teleport") == 1
