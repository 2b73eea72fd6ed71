"""The synthetic corpus: deterministic, decodes cleanly, and the decoded tables match the truth."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest
from writer_strategies import expected_valid

from stages.demo.reader import decode_bytes, read_demo
from stages.synth.corpus import PICKUP_SHOW, SynthDemo, bench_corpus, synth_frames, write_corpus
from stages.synth.level import CORRIDORS, ITEM_SPOTS, ROOMS, SPAWNS, NavGraph, room_of
from stages.synth.dm2_writer import encode_dm2
from tests.helpers.entities import every_row


@pytest.fixture(scope="module")
def demo() -> SynthDemo:
    return synth_frames(seed=3, frames=1500, players=3, pov=1)


@pytest.fixture(scope="module")
def tables(demo):
    return decode_bytes(encode_dm2(demo.model), path="synth.dm2")


def test_same_seed_same_bytes_other_seed_other_bytes():
    a = encode_dm2(synth_frames(seed=(9, 1), frames=120).model)
    assert a == encode_dm2(synth_frames(seed=(9, 1), frames=120).model)
    assert a != encode_dm2(synth_frames(seed=(9, 2), frames=120).model)


def test_corpus_files_read_ok(tmp_path):
    paths = write_corpus(tmp_path, demos=3, seed=1, frames=200)
    assert [p.name for p in paths] == [f"synth1-s1-{i:04d}.dm2" for i in range(3)]
    demos = [read_demo(p)["demos"].to_pylist()[0] for p in paths]
    for i, d in enumerate(demos):
        assert (d["status"], d["invalid_frames"], d["frames"]) == ("ok", 0, 200), d
        assert (d["map"], d["map_title"], d["protocol"]) == ("synth1", "Synthetic Arena", 34)
        assert d["playernum"] == i % (2 + i % 2)  # demo i: 2 or 3 players, recorded by i % n
    assert len({d["demo_id"] for d in demos}) == 3


def test_decoded_trajectory_is_the_truth(demo, tables):
    fr = pl.from_arrow(tables["frames"]).sort("frame")
    assert fr["valid"].all() and fr.height == 1500
    truth = demo.origins[:, demo.pov]
    got = np.stack([fr[f"origin_{a}"].to_numpy() for a in "xyz"], axis=1)
    assert np.abs(got - truth).max() <= 1 / 16 + 1e-4  # rounding to the 1/8 grid
    np.testing.assert_array_equal(fr["health"].to_numpy(), demo.health[:, demo.pov])
    np.testing.assert_array_equal(fr["armor"].to_numpy(), demo.armor[:, demo.pov])


def test_own_entity_sits_at_playerstate_origin(demo, tables):
    fr = pl.from_arrow(tables["frames"])
    me = every_row(tables).filter(pl.col("number") == demo.pov + 1)
    both = fr.join(me, on="frame", suffix="_e")
    assert both.height == fr.height
    for a in "xyz":
        assert (both[f"origin_{a}"] == both[f"origin_{a}_e"]).all()


def test_pickups_decode_as_picked(demo, tables):
    """Every POV pickup shows in the stats, unless the same item was shown < 3 s before."""
    truth = pl.from_arrow(demo.pickups).filter(pl.col("client") == demo.pov).sort("frame_index")
    prev_item = truth["item"].shift(1)
    gap = truth["frame_index"] - truth["frame_index"].shift(1)
    seen = truth.filter(~((prev_item == truth["item"]) & (gap < PICKUP_SHOW)).fill_null(False))
    ev = pl.from_arrow(tables["events"]).filter(pl.col("kind") == "pickup").sort("frame")
    assert seen.height >= 5
    assert ev["frame"].to_list() == seen["serverframe"].to_list()
    assert ev["item"].to_list() == seen["item"].to_list()


def test_obituaries_name_killer_and_victim(demo, tables):
    kills = pl.from_arrow(demo.kills)
    ev = pl.from_arrow(tables["events"]).filter(pl.col("kind") == "obituary").sort("frame")
    assert kills.height >= 2
    # the print leads the block of the death frame: filed under the frame before
    assert ev["frame"].to_list() == (kills["serverframe"] - 1).to_list()
    assert ev["attacker"].to_list() == kills["attacker"].to_list()
    assert ev["target"].to_list() == kills["target"].to_list()
    assert ev["text"].to_list() == kills["text"].to_list()


def test_movement_is_human_like(demo):
    """Run speed ~300 qu/s, turns limited per frame, everyone on walkable ground."""
    o, alive = demo.origins, demo.alive
    step = np.linalg.norm(np.diff(o[:, :, :2], axis=0), axis=2) / 0.1
    moving = alive[1:] & alive[:-1] & (step > 50) & (step < 1000)  # not teleports or dead
    # full pace ~300 qu/s; a Railgun holder walks at 0.7 of it, a fighter runs on at half
    assert np.percentile(step[moving], 90) == pytest.approx(300, abs=25)
    assert 0.7 * 290 - 25 < np.percentile(step[moving], 50) < 290 + 25
    assert step[moving].max() < 340
    yaw = demo.model.player.viewangles[:, 1].astype(np.int64) * 360.0 / 65536
    dyaw = np.abs((np.diff(yaw) + 180) % 360 - 180)[alive[1:, demo.pov] & alive[:-1, demo.pov]]
    assert np.percentile(dyaw, 50) < 10 and dyaw.max() < 45
    floors = np.array([r.floor for r in ROOMS])
    for p in range(o.shape[1]):
        for f in range(0, o.shape[0], 7):
            point = o[f, p] - (0, 0, 24)
            assert room_of(point) >= 0 or _corridor_distance(point) < 48, (f, p, point)
    z = o[:, :, 2][alive]
    assert set(np.unique(np.round(z[(z % 256) == 24] - 24))) <= set(floors)


def _corridor_distance(p) -> float:
    best = math.inf
    for _, _, pts in CORRIDORS:
        pts = np.asarray(pts, float)
        for a, b in zip(pts[:-1], pts[1:]):
            ab = b - a
            t = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0, 1)
            best = min(best, float(np.linalg.norm((a + t * ab - p)[:2]))
                       if abs((a + t * ab - p)[2]) < 48 else math.inf)
    return best


def test_every_player_collects_items_and_the_match_has_deaths(demo):
    pk = pl.from_arrow(demo.pickups)
    assert pk.group_by("client").len()["len"].min() >= 5
    assert set(pk["item"]) >= {"Health", "Railgun", "Rocket Launcher", "Body Armor"}
    assert (~demo.alive).any(axis=0).sum() >= 1  # someone died (and respawned)


def test_nav_graph_connects_both_floors():
    nav = NavGraph()
    for s in ITEM_SPOTS:
        for spawn, _ in SPAWNS:
            path = nav.path(spawn, s.pos)
            assert np.allclose(path[0], spawn) and np.allclose(path[-1], s.pos)
            assert np.all(np.linalg.norm(np.diff(path, axis=0), axis=1) > 0)
    west, body = (-1152, 0, 0), (1250, 1400, 256)
    assert nav.distance(west, body) > math.dist(west, body)  # walls: no straight line


def test_lossy_link_frames_are_invalid_as_predicted():
    d = synth_frames(seed=2, frames=300, players=2, drop_rate=0.05)
    meta = decode_bytes(encode_dm2(d.model))["demos"].to_pylist()[0]
    valid = expected_valid(d.model)[~d.model.dropped]
    assert meta["frames"] == int((~d.model.dropped).sum())
    assert meta["invalid_frames"] == int((~valid).sum()) > 0


def test_parallel_bench_corpus_equals_serial(tmp_path):
    """Workers change nothing: demo i depends only on (seed, i); bench demos are 30 s."""
    par = bench_corpus(tmp_path / "par", demos=4, seed=2, workers=2)
    ser = write_corpus(tmp_path / "ser", demos=4, seed=2, frames=300)
    assert [p.read_bytes() for p in par] == [p.read_bytes() for p in ser]
    meta = read_demo(par[3])["demos"].to_pylist()[0]
    assert (meta["frames"], meta["status"]) == (300, "ok")
