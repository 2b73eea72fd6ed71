"""read_demo(write(x)) == x: the reader gives back every frame model the writer encodes.

Expected values come from the model itself: coords are wire/8, view angles
wire * 360/65536 wrapped to [-180, 180), entity angles the signed byte * 360/256,
stats exact; a frame is valid exactly when its delta base was written and valid.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from writer_strategies import demo_models, entity_track, expected_valid, random_model

from stages.synth.demo_model import DemoModel
from stages.demo.reader import decode_bytes
from stages.synth.dm2_writer import encode_dm2
from tests.helpers.entities import every_row


def _deg16(wire: np.ndarray) -> np.ndarray:
    return (((wire.astype(np.int64) + 32768) % 65536) - 32768) * (360.0 / 65536.0)


def check_roundtrip(model: DemoModel) -> None:
    tables = decode_bytes(encode_dm2(model), path="model.dm2")
    demo = tables["demos"].to_pylist()[0]
    written = ~model.dropped
    valid = expected_valid(model)[written]
    assert demo["status"] == "ok", tables["errors"].to_pylist()
    assert demo["playernum"] == model.playernum
    assert demo["frames"] == int(written.sum())
    assert demo["invalid_frames"] == int((~valid).sum())

    fr = pl.from_arrow(tables["frames"]).sort("frame")
    assert fr["frame"].to_numpy().tolist() == model.serverframes[written].tolist()
    assert fr["valid"].to_numpy().tolist() == valid.tolist()
    ok = fr.filter(pl.col("valid"))
    rows = np.flatnonzero(written)[valid]
    p = model.player
    for k, axis in enumerate("xyz"):
        np.testing.assert_array_equal(ok[f"origin_{axis}"].to_numpy(), p.origin[rows, k] / 8.0)
        np.testing.assert_array_equal(ok[f"velocity_{axis}"].to_numpy(), p.velocity[rows, k] / 8.0)
    for k, name in enumerate(("pitch", "yaw", "roll")):
        np.testing.assert_allclose(ok[name].to_numpy(), _deg16(p.viewangles[rows, k]), atol=1e-4)
    np.testing.assert_array_equal(ok["pm_type"].to_numpy(), p.pm_type[rows])
    np.testing.assert_array_equal(ok["pm_flags"].to_numpy(), p.pm_flags[rows])
    np.testing.assert_array_equal(ok["gunindex"].to_numpy(), p.gunindex[rows])
    np.testing.assert_array_equal(np.stack(ok["stats"].to_numpy()), p.stats[rows])
    np.testing.assert_array_equal(ok["health"].to_numpy(), p.stats[rows, 1])

    ents = every_row(tables).join(
        ok.select("frame"), on="frame", how="semi").sort("frame", "number")
    e = model.entities
    f_idx, e_idx = np.nonzero(e.present[rows])
    assert ents["frame"].to_numpy().tolist() == model.serverframes[rows][f_idx].tolist()
    assert ents["number"].to_numpy().tolist() == e.numbers[e_idx].tolist()
    fi, ei = rows[f_idx], e_idx
    for name in ("modelindex", "modelindex2", "skin", "effects", "renderfx", "solid", "sound",
                 "event"):
        np.testing.assert_array_equal(ents[name].to_numpy(), getattr(e, name)[fi, ei], err_msg=name)
    np.testing.assert_array_equal(ents["anim_frame"].to_numpy(), e.frame[fi, ei])
    for k, axis in enumerate("xyz"):
        np.testing.assert_array_equal(ents[f"origin_{axis}"].to_numpy(), e.origin[fi, ei, k] / 8.0)
        signed = e.angles[fi, ei, k].astype(np.int8).astype(np.float64)
        np.testing.assert_allclose(ents[f"angle_{axis}"].to_numpy(), signed * 360.0 / 256.0)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(demo_models(max_frames=60, max_ents=10))
def test_roundtrip_random_models(model):
    check_roundtrip(model)


def test_roundtrip_long_clean_model():
    check_roundtrip(random_model(seed=11, n_frames=400, n_ents=40, p_nodelta=0.01, p_drop=0.0,
                                 max_back=4))


def test_dropped_frame_poisons_its_delta_chain():
    """A lost frame that later frames delta from: those frames are invalid until a full one."""
    model = random_model(seed=3, n_frames=12, n_ents=3, p_nodelta=0.0, p_drop=0.0, max_back=1)
    model.dropped[4] = True
    model.deltaframes[8] = -1  # the server sends a full frame: the chain is good again
    tables = decode_bytes(encode_dm2(model))
    valid = pl.from_arrow(tables["frames"]).sort("frame")["valid"].to_list()
    # written frames 0-3, 5-11; 5, 6, 7 depend on the lost 4; 8 restarts the chain
    assert valid == [True] * 4 + [False] * 3 + [True] * 4
    check_roundtrip(model)


def test_prints_arrive_after_the_previous_frame():
    """Reliable data leads the block, so the reader files a print under the frame before it."""
    model = random_model(seed=5, n_frames=6, n_ents=0, p_nodelta=0.0, p_drop=0.0, max_back=1)
    model.reliable.clear()
    from stages.synth.demo_model import Print
    model.reliable[3] = [Print("Ana was railed by Boris\n", 1)]
    ev = pl.from_arrow(decode_bytes(encode_dm2(model))["events"])
    prints = ev.filter(pl.col("kind").is_in(["print", "obituary"]))
    assert prints["frame"].unique().to_list() == [int(model.serverframes[2])]


# --------------------------------------------------------------------------
# real demos: decode, re-encode with our writer, decode again
# --------------------------------------------------------------------------


def model_from_tables(tables: dict) -> DemoModel:
    """The frame model a decoded demo implies (valid frames; fields the tables carry)."""
    from stages.synth.demo_model import EntityTrack, PlayerTrack

    fr = pl.from_arrow(tables["frames"]).filter(pl.col("valid")).sort("frame")
    n = fr.height
    p = PlayerTrack.zeros(n)
    p.origin[:] = np.stack([fr[f"origin_{a}"].to_numpy() * 8 for a in "xyz"], axis=1).round()
    p.velocity[:] = np.stack([fr[f"velocity_{a}"].to_numpy() * 8 for a in "xyz"], axis=1).round()
    p.viewangles[:] = ((np.stack([fr[n_].to_numpy() for n_ in ("pitch", "yaw", "roll")], axis=1)
                        * 65536 / 360).round().astype(np.int64) + 32768) % 65536 - 32768
    for name in ("pm_type", "pm_flags", "gunindex"):
        getattr(p, name)[:] = fr[name].to_numpy()
    p.stats[:] = np.array(fr["stats"].to_list())
    ents = every_row(tables).join(fr.select("frame"), on="frame", how="semi")
    e = entity_track(ents, np.searchsorted(fr["frame"].to_numpy(), ents["frame"].to_numpy()), n)
    cs = pl.from_arrow(tables["configstrings"]).filter(pl.col("frame") == -1)
    serverframes = fr["frame"].to_numpy().astype(np.int32)
    consecutive = np.r_[False, np.diff(serverframes) == 1]
    deltaframes = np.where(consecutive, np.r_[-1, serverframes[:-1]], -1).astype(np.int32)
    meta = tables["demos"].to_pylist()[0]
    return DemoModel(playernum=meta["playernum"], serverframes=serverframes,
                     deltaframes=deltaframes, player=p, entities=e,
                     baselines=EntityTrack.zeros(1, e.numbers),
                     configstrings=dict(zip(cs["index"].to_list(), cs["value"].to_list())),
                     levelname=meta["map_title"] or "")


@pytest.mark.corpus
@pytest.mark.parametrize("name", ["libq2-test.dm2", "q2demo-test10.dm2", "qase-q2dm1.dm2",
                                  "libq2-testduel.dm2", "lights-base3.dm2", "3zb2ctf.dm2",
                                  "aqtion-jumping-guide.dm2", "aqtion-doors-guide.dm2"])
def test_real_demo_rewritten_reads_the_same(corpus_dir, name):
    """Real positions, stats and entity churn (not our generator's) survive our encoder."""
    from stages.demo.reader import read_demo

    model = model_from_tables(read_demo(corpus_dir / name))
    assert model.n_frames >= 5 and model.entities.numbers.size > 1
    check_roundtrip(model)
