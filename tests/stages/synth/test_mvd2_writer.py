"""read_demo(write_mvd2(x)) == x: every player's track and every entity of a server recording.

Expected values come from the model: frame i of the file is model frame i
(frame 0 is the baseline frame inside serverdata); a player has rows only
while in the game; an in-game PM_NORMAL player's entity has no pose on the
wire, so the reader gives it the playerstate origin.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from writer_strategies import _sticky, entity_track, random_entities, random_player

from stages.synth.demo_model import MuzzleFlash, Print, Sound
from stages.synth.mvd2_writer import MvdModel, encode_mvd2
from stages.demo.reader import decode_bytes
from stages.synth.corpus import PICKUP_SHOW, synth_mvd, write_corpus
from tests.helpers.entities import every_row


def _deg16(wire):
    return (((wire.astype(np.int64) + 32768) % 65536) - 32768) * (360.0 / 65536.0)


def random_mvd(seed: int, n: int, n_clients: int, n_other: int) -> MvdModel:
    rng = np.random.default_rng(seed)
    players = [random_player(rng, n) for _ in range(n_clients)]
    for p in players:  # first-person (PM_NORMAL) and not
        p.pm_type[:] = _sticky(rng, (n,), 0.1, lambda s: rng.choice([0, 0, 2, 4], s), np.uint8)
    ingame = _sticky(rng, (n, n_clients), 0.1, lambda s: rng.random(s) < 0.8, bool)
    others = rng.choice(np.arange(n_clients + 1, 1024), n_other, replace=False)
    ents = random_entities(rng, n, np.sort(np.r_[np.arange(1, n_clients + 1), others]))
    reliable = {int(f): [Print(f"line {f}\n", 2)] for f in np.flatnonzero(rng.random(n) < 0.2)}
    unreliable = {int(f): [Sound(4, entity=1, channel=3), MuzzleFlash(1, 6)]
                  for f in np.flatnonzero(rng.random(n) < 0.2)}
    return MvdModel(players=players, ingame=ingame, entities=ents,
                    configstrings={0: "Random", 30: str(max(n_clients, 1)), 33: "maps/rand.bsp"},
                    reliable=reliable, unreliable=unreliable)


def check_mvd_roundtrip(model: MvdModel) -> dict:
    tables = decode_bytes(encode_mvd2(model), path="model.mvd2")
    demo = tables["demos"].to_pylist()[0]
    assert demo["status"] == "ok", tables["errors"].to_pylist()
    assert (demo["format"], demo["protocol"], demo["frames"]) == ("mvd2", 37, model.n_frames)
    fr = pl.from_arrow(tables["frames"]).sort("client", "frame")
    n_clients = len(model.players)
    for c, p in enumerate(model.players):
        mine = fr.filter(pl.col("client") == c)
        f = np.flatnonzero(model.ingame[:, c])
        assert mine["frame"].to_list() == f.tolist()
        for k, a in enumerate("xyz"):
            np.testing.assert_array_equal(mine[f"origin_{a}"].to_numpy(), p.origin[f, k] / 8.0)
        for k, name in enumerate(("pitch", "yaw", "roll")):
            np.testing.assert_allclose(mine[name].to_numpy(), _deg16(p.viewangles[f, k]), atol=1e-4)
        np.testing.assert_array_equal(mine["pm_type"].to_numpy(), p.pm_type[f])
        np.testing.assert_array_equal(np.array(mine["stats"].to_list()).reshape(len(f), 32),
                                      p.stats[f])
        assert mine["velocity_x"].null_count() == len(f)  # an MVD does not carry velocity
    ents = every_row(tables).sort("frame", "number")
    e = model.entities
    fi, ei = np.nonzero(e.present)
    assert ents["frame"].to_list() == fi.tolist()
    assert ents["number"].to_list() == e.numbers[ei].tolist()
    for name in ("modelindex", "skin", "effects", "renderfx", "solid", "sound", "event"):
        np.testing.assert_array_equal(ents[name].to_numpy(), getattr(e, name)[fi, ei], err_msg=name)
    np.testing.assert_array_equal(ents["anim_frame"].to_numpy(), e.frame[fi, ei])
    client = e.numbers[ei] - 1
    is_pl = client < n_clients
    cc = np.clip(client, 0, n_clients - 1)
    pm = np.stack([p.pm_type for p in model.players], axis=1)[fi, cc]
    first = is_pl & model.ingame[fi, cc] & (pm == 0)
    ps_origin = np.stack([p.origin for p in model.players], axis=1)[fi, cc]
    want = np.where(first[:, None], ps_origin, e.origin[fi, ei]).astype(np.float64)
    for k, a in enumerate("xyz"):
        np.testing.assert_array_equal(ents[f"origin_{a}"].to_numpy(), want[:, k] / 8.0)
    signed = e.angles[fi, ei, 1].astype(np.int8) * 360.0 / 256.0
    np.testing.assert_allclose(ents["angle_y"].to_numpy()[~first], signed[~first])
    return tables


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.integers(1, 4), st.integers(0, 6))
def test_roundtrip_random_mvd(seed, n, n_clients, n_other):
    check_mvd_roundtrip(random_mvd(seed, n, n_clients, n_other))


def test_prints_and_flashes_keep_their_frame():
    model = random_mvd(4, 20, 2, 3)
    ev = pl.from_arrow(check_mvd_roundtrip(model)["events"])
    prints = ev.filter(pl.col("kind") == "print")["frame"].to_list()
    flashes = ev.filter(pl.col("kind") == "muzzleflash")["frame"].to_list()
    assert prints == sorted(model.reliable)
    assert flashes == sorted(model.unreliable)


@pytest.fixture(scope="module")
def match():
    # seed 7: a match with a kill for the obituaries (seed 8's had none once hurt players
    # went for health, issue 33)
    return synth_mvd(seed=7, frames=900, players=3)


def test_synthetic_match_every_player_and_obituary(match):
    tables = check_mvd_roundtrip(match.model)
    assert tables["demos"].to_pylist()[0]["players"] == 3
    ev = pl.from_arrow(tables["events"])
    obits = ev.filter(pl.col("kind") == "obituary").sort("frame")
    kills = pl.from_arrow(match.kills)
    assert kills.height >= 1
    assert obits.select("frame", "attacker", "target").rows() == \
        kills.select("frame_index", "attacker", "target").rows()
    got = ev.filter(pl.col("kind") == "pickup").sort("client", "frame")
    truth = pl.from_arrow(match.pickups).sort("client", "frame_index")
    same = (truth["item"] == truth["item"].shift(1)) & (truth["client"] == truth["client"].shift(1)) \
        & ((truth["frame_index"] - truth["frame_index"].shift(1)) < PICKUP_SHOW)
    seen = truth.filter(~same.fill_null(False))
    assert got.select("client", "frame", "item").rows() == \
        seen.select("client", "frame_index", "item").rows()


def test_corpus_of_compressed_mvd2(tmp_path):
    paths = write_corpus(tmp_path, demos=2, seed=3, frames=100, fmt="mvd2", compress=True)
    assert [p.name for p in paths] == ["synth1-s3-0000.mvd2.gz", "synth1-s3-0001.mvd2.gz"]
    from stages.demo.reader import read_demo
    for p, n in zip(paths, (2, 3)):
        d = read_demo(p)["demos"].to_pylist()[0]
        assert (d["status"], d["compressed"], d["players"], d["frames"]) == ("ok", True, n, 100)


@pytest.mark.corpus
def test_real_mvd2_rewritten_reads_the_same(corpus_dir):
    """Every player of the real OpenTDM recording, re-encoded by our writer, reads back equal."""
    from stages.synth.demo_model import PlayerTrack
    from stages.demo.reader import read_demo

    t = read_demo(corpus_dir / "q2demo-test.mvd2")
    fr = pl.from_arrow(t["frames"])
    n = t["demos"].to_pylist()[0]["frames"]
    clients = sorted(fr["client"].unique().to_list())
    n_clients = max(clients) + 1
    players, ingame = [], np.zeros((n, n_clients), bool)
    for c in range(n_clients):
        p = PlayerTrack.zeros(n)
        mine = fr.filter(pl.col("client") == c)
        f = mine["frame"].to_numpy()
        ingame[f, c] = True
        p.origin[f] = np.stack([mine[f"origin_{a}"].to_numpy() * 8 for a in "xyz"], 1).round()
        p.viewangles[f] = ((np.stack([mine[k].to_numpy() for k in ("pitch", "yaw", "roll")], 1)
                            * 65536 / 360).round().astype(np.int64) + 32768) % 65536 - 32768
        p.pm_type[f] = mine["pm_type"].to_numpy()
        p.gunindex[f] = mine["gunindex"].fill_null(0).to_numpy()
        p.stats[f] = np.array(mine["stats"].to_list()).reshape(len(f), 32)
        players.append(p)
    ents = every_row(t)
    e = entity_track(ents, ents["frame"].to_numpy(), n)
    cs = pl.from_arrow(t["configstrings"]).filter(pl.col("frame") <= 0)
    model = MvdModel(players=players, ingame=ingame, entities=e,
                     configstrings=dict(zip(cs["index"].to_list(), cs["value"].to_list())))
    assert len(clients) >= 2 and n > 100
    check_mvd_roundtrip(model)
