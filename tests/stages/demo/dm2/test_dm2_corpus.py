"""The .dm2 decoder on the real shared corpus: values checked against facts of the files."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from stages.demo import dm2
from stages.demo.protocol import PM_DEAD, PMF_NO_PREDICTION, PMF_TIME_TELEPORT, Svc
from stages.demo.reader import decode_bytes, plain, read_demo
from tests.helpers.entities import every_row

pytestmark = pytest.mark.corpus

DM2 = ["3zb2ctf.dm2", "aqtion-doors-guide.dm2", "aqtion-jumping-guide.dm2", "libq2-test.dm2",
       "libq2-testduel.dm2", "lights-base3.dm2", "q2demo-test10.dm2", "qase-q2dm1.dm2"]
# the corpus README's table: file -> (blocks, map, game dir)
README = {"libq2-test.dm2": (29, "q2dm1", "baseq2"), "q2demo-test10.dm2": (13, "q2dm1", "baseq2"),
          "libq2-testduel.dm2": (3204, "q2rdm2", "opentdm"), "qase-q2dm1.dm2": (4072, "q2dm1", "baseq2"),
          "lights-base3.dm2": (3688, "base3", "lights"), "3zb2ctf.dm2": (1263, "q2ctf2", "3zb2"),
          "aqtion-jumping-guide.dm2": (2115, "terminal", "action"),
          "aqtion-doors-guide.dm2": (1399, "city", "action")}


@lru_cache(maxsize=None)
def _read(path: str) -> dict:
    return read_demo(path)


@pytest.fixture(params=DM2)
def demo(request, corpus_dir: Path):
    path = corpus_dir / request.param
    return request.param, path, _read(str(path))


def test_status_ok_and_header(demo):
    name, path, t = demo
    d = t["demos"].to_pylist()[0]
    blocks, map_, game_dir = README[name]
    assert (d["status"], d["error"], t["errors"].num_rows) == ("ok", None, 0)
    assert (d["format"], d["protocol"], d["map"], d["game_dir"]) == ("dm2", 34, map_, game_dir)
    assert d["size_bytes"] == path.stat().st_size
    assert len(list(dm2.iter_blocks(path.read_bytes()))) == blocks


def test_frame_count_is_svc_frame_count(demo):
    """Every block after the connection blocks (serverdata, configstrings, baselines)
    carries exactly one svc_frame in these recordings; serverframes run without gaps."""
    name, path, t = demo
    buf = path.read_bytes()
    blocks = list(dm2.iter_blocks(buf))
    setup = next(i for i, (s, _) in enumerate(blocks)
                 if buf[s] not in (Svc.SERVERDATA, Svc.CONFIGSTRING, Svc.SPAWNBASELINE))
    frames = t["frames"].column("frame").to_numpy()
    assert len(frames) == t["demos"]["frames"][0].as_py() == len(blocks) - setup
    assert np.all(np.diff(frames) == 1)
    time_s = t["frames"].column("time_s").to_numpy()
    assert time_s[0] == 0.0 and time_s[-1] == pytest.approx(0.1 * (frames[-1] - frames[0]))


def test_pov_origin_equals_own_entity(demo):
    """The recording player's entity (playernum + 1) sits at the playerstate origin."""
    _, _, t = demo
    playernum = t["demos"]["playernum"][0].as_py()
    fr = pl.from_arrow(t["frames"]).select("frame", "origin_x", "origin_y", "origin_z")
    own = (every_row(t).filter(pl.col("number") == playernum + 1)
           .join(fr, on="frame", suffix="_ps"))
    assert own.height >= 0.75 * fr.height  # present in most frames (absent while dead/observing)
    for axis in "xyz":
        assert (own[f"origin_{axis}"] == own[f"origin_{axis}_ps"]).all()


def test_origins_move_as_velocity_allows(demo):
    """Step between frames <= 1.5 x (speed x 0.1 s) + slack (z: + a stair step of 18),
    except teleports/respawns (PMF_TIME_TELEPORT), server-driven motion
    (PMF_NO_PREDICTION), pm_type changes and dead players. The rare rest are lag
    catch-ups (several usercmds in one frame) and pushes by movers (doors, lifts move
    a player with zero velocity): at most 1 %, and none beyond 4x the bound + 16 qu."""
    _, _, t = demo
    f = pl.from_arrow(t["frames"]).sort("frame")
    o = f.select("origin_x", "origin_y", "origin_z").to_numpy().astype(float)
    v = f.select("velocity_x", "velocity_y", "velocity_z").to_numpy().astype(float)
    pt, pf = f["pm_type"].to_numpy(), f["pm_flags"].to_numpy()
    d = np.diff(o, axis=0)
    sxy, sz = np.hypot(v[:, 0], v[:, 1]), np.abs(v[:, 2])
    bxy = 0.15 * np.maximum(sxy[:-1], sxy[1:]) + 2
    bz = 0.15 * np.maximum(sz[:-1], sz[1:]) + 20
    excused = (((pf[1:] & PMF_TIME_TELEPORT) | (pf[:-1] & PMF_NO_PREDICTION)) != 0) \
        | (pt[1:] != pt[:-1]) | (pt[1:] >= PM_DEAD)
    step_xy, step_z = np.hypot(d[:, 0], d[:, 1])[~excused], np.abs(d[:, 2])[~excused]
    bxy, bz = bxy[~excused], bz[~excused]
    assert np.mean((step_xy > bxy) | (step_z > bz)) <= 0.01
    assert np.all(step_xy <= 4 * bxy + 16) and np.all(step_z <= 4 * bz + 16)


@pytest.mark.parametrize("name", ["libq2-test.dm2", "q2demo-test10.dm2", "libq2-testduel.dm2"])
def test_no_invalid_frames(corpus_dir, name):
    t = _read(str(corpus_dir / name))
    assert t["demos"]["invalid_frames"][0].as_py() == 0
    assert t["frames"].column("valid").to_numpy().all()


def test_still_players_do_not_move(corpus_dir):
    """The two short q2dm1 recordings: a player who never moves."""
    for name in ("libq2-test.dm2", "q2demo-test10.dm2"):
        f = pl.from_arrow(_read(str(corpus_dir / name))["frames"])
        assert f.select(pl.col("origin_x", "origin_y", "origin_z").n_unique()).row(0) == (1, 1, 1)
        assert (f["velocity_x"] == 0).all() and (f["velocity_y"] == 0).all()


def test_no_corpus_demo_drops_a_frame(demo):
    """The protocol notes claim one demo drops serverframe 631; none does: every delta
    frame names the previous or a recent frame that arrived (checked against the ring)."""
    _, _, t = demo
    assert t["demos"]["invalid_frames"][0].as_py() == 0


def test_dropped_frame_gives_invalid_chain(corpus_dir):
    """Cut the block holding serverframe 631 out of a real demo: 632 deltas from a
    frame that never arrived and every later frame deltas from that invalid chain
    (the recording never restarts from a no-delta frame), so all are kept, marked
    invalid and counted; frames before the cut are unchanged."""
    path = corpus_dir / "aqtion-jumping-guide.dm2"
    buf = path.read_bytes()
    full = _read(str(path))["frames"]
    cut = next((s, e) for s, e in dm2.iter_blocks(buf)
               if buf[s] == Svc.FRAME and int.from_bytes(buf[s + 1:s + 5], "little") == 631)
    t = decode_bytes(buf[:cut[0] - 4] + buf[cut[1]:])
    f = pl.from_arrow(t["frames"])
    last = full.column("frame").to_numpy().max()
    assert t["demos"]["status"][0].as_py() == "ok"
    assert 631 not in f["frame"]
    assert f.filter(~pl.col("valid"))["frame"].to_list() == list(range(632, last + 1))
    assert t["demos"]["invalid_frames"][0].as_py() == last - 631
    before = pl.from_arrow(full).filter(pl.col("frame") < 631).drop("demo_id")
    assert f.filter(pl.col("frame") < 631).drop("demo_id").equals(before)


def test_duel_events(corpus_dir):
    """OpenTDM duel on q2rdm2: baseq2 death messages and pickups of real items."""
    t = _read(str(corpus_dir / "libq2-testduel.dm2"))
    ev = pl.from_arrow(t["events"])
    prints = ev.filter((pl.col("kind") == "print") & (pl.col("level") == 1))
    obits = ev.filter(pl.col("kind") == "obituary")
    # every death message is parsed; the one other medium print is an anticheat notice
    assert obits["text"].to_list() == [p for p in prints["text"] if "anticheat" not in p]
    assert obits["means"].to_list() == ["railgun", "rocket_splash", "chaingun", "rocket",
                                        "railgun", "rocket_splash"]
    names = {r["index"] - 1312: r["value"].split("\\")[0]
             for r in t["configstrings"].to_pylist() if 1312 <= r["index"] < 1568}
    for row in obits.iter_rows(named=True):
        assert row["text"].startswith(names[row["target"]])
        assert names[row["attacker"]] in row["text"] or row["attacker"] == -1
    first = obits.row(0, named=True)
    assert (first["means"], first["text"]) == ("railgun", "shloo was railed by claire\n")
    pickups = ev.filter(pl.col("kind") == "pickup")
    assert pickups.height > 10 and {"Railgun", "Rockets", "Health"} <= set(pickups["item"])


def test_weapon_names_resolve(demo):
    _, _, t = demo
    f = pl.from_arrow(t["frames"]).filter(pl.col("gunindex") > 0)
    assert f["weapon"].null_count() == 0
    assert f["weapon"].str.starts_with("models/weapons/").all() or f.height == 0


def test_compiled_path_equals_python_path(demo):
    """The numba scan + Python side messages give exactly the reference decoder's tables."""
    _, path, _ = demo
    buf = path.read_bytes()
    fast = dm2.decode_dm2_fast(buf)
    assert fast is not None  # a well-formed file never falls back
    a, b = plain(fast.to_tables("id", "p")), plain(dm2.decode_dm2_python(buf).to_tables("id", "p"))
    for name in a:
        assert a[name].equals(b[name]), name


@pytest.mark.corpus
def test_compiled_path_reads_maxclients_as_it_stood(corpus_dir: Path):
    """Which muzzle flashes are a player's depends on maxclients when the flash arrived:
    a CS_MAXCLIENTS change at the end must not rename the flashes before it (the fast
    path once used the final value). libq2-testduel has 400 flashes of entities > 1."""
    import struct

    from stages.demo.protocol import CS_MAXCLIENTS

    buf = (corpus_dir / "libq2-testduel.dm2").read_bytes()
    end = len(buf) - 4
    assert struct.unpack_from("<i", buf, end)[0] == -1  # the end-of-demo marker
    msg = bytes([Svc.CONFIGSTRING]) + struct.pack("<h", CS_MAXCLIENTS) + b"1\0"
    edited = buf[:end] + struct.pack("<i", len(msg)) + msg + buf[end:]
    fast, ref = dm2.decode_dm2_fast(edited), dm2.decode_dm2_python(edited)
    assert fast is not None
    a, b = plain(fast.to_tables("id", "p"))["events"], plain(ref.to_tables("id", "p"))["events"]
    assert a.equals(b)
    flashes = pl.from_arrow(b).filter(pl.col("kind") == "muzzleflash")
    assert flashes["client"].null_count() < flashes.height  # players' flashes kept their client
