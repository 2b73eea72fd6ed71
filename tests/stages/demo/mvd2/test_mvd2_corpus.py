"""The .mvd2 reader on the shared Q2PRO multi-view demo (q2dm1, OpenTDM duel).

Expected values come from the file itself through channels other than the one
under test: block framing (q2pro's writer emits one frame per block), the
server's own "X wins, A to B." print, the players' frag stats, their health,
and the wire entity origins of dead players.
"""

from __future__ import annotations

import gzip
import re
import struct
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stages.demo.protocol import CS_PLAYERSKINS, FRAME_TIME_S, PM_NORMAL
from stages.demo.reader import decode_bytes, plain, read_demo
from tests.helpers.entities import every_row

pytestmark = pytest.mark.corpus

MVD = "q2demo-test.mvd2"
EV_PLAYER_TELEPORT = 6  # entity_event_t: set on teleport and on respawn
SV_MAXVELOCITY = 2000.0  # qu/s per axis (Quake II sv_maxvelocity)


@pytest.fixture(scope="module")
def raw(corpus_dir: Path) -> bytes:
    return (corpus_dir / MVD).read_bytes()


@pytest.fixture(scope="module")
def tables(corpus_dir: Path) -> dict[str, pl.DataFrame]:
    return {k: pl.from_arrow(v) for k, v in read_demo(corpus_dir / MVD).items()}


def block_offsets(data: bytes) -> list[int]:
    """Offsets of each block's u16 length field (independent of the decoder)."""
    pos, out = 4, []
    while True:
        (n,) = struct.unpack_from("<H", data, pos)
        if n == 0:
            return out
        out.append(pos)
        pos += 2 + n


def names(cs: pl.DataFrame) -> dict[int, str]:
    skins = cs.filter(pl.col("index").is_between(CS_PLAYERSKINS, CS_PLAYERSKINS + 255))
    return {i - CS_PLAYERSKINS: v.split("\\")[0] for i, v in zip(skins["index"], skins["value"])}


def test_demo_row(tables: dict[str, pl.DataFrame], raw: bytes) -> None:
    demo = tables["demos"].row(0, named=True)
    assert tables["errors"].height == 0
    assert demo["status"] == "ok"
    assert (demo["format"], demo["protocol"], demo["game_dir"]) == ("mvd2", 37, "opentdm")
    assert (demo["map"], demo["map_title"]) == ("q2dm1", "The Edge")
    assert demo["playernum"] == -1 and demo["invalid_frames"] == 0
    # q2pro's recorder writes exactly one frame per block (the first holds the
    # serverdata and its baseline frame), so frames == blocks
    n_blocks = len(block_offsets(raw))
    assert demo["frames"] == n_blocks == 3519
    assert demo["duration_s"] == pytest.approx((n_blocks - 1) * FRAME_TIME_S)
    ent_frames = every_row(tables)["frame"]
    assert ent_frames.n_unique() == n_blocks and ent_frames.max() == n_blocks - 1


def test_every_player_has_a_trajectory_and_their_obituaries(tables: dict[str, pl.DataFrame]) -> None:
    fr, ev = tables["frames"], tables["events"]
    who = names(tables["configstrings"])
    # the server's own verdict, e.g. "Mar1aN.lmr wins, 23 to 9."
    verdict = [t for t in ev.filter(pl.col("kind") == "print")["text"] if " wins, " in t]
    m = re.fullmatch(r"(.+) wins, (\d+) to (\d+)\.\n", verdict[-1])
    assert m, verdict
    winner = next(c for c, n in who.items() if n == m.group(1))
    win, lose = int(m.group(2)), int(m.group(3))
    kills = ev.filter(pl.col("kind") == "obituary").group_by("attacker").len()
    kills = dict(zip(kills["attacker"], kills["len"]))
    assert len(kills) == 2 and kills[winner] == win
    loser = next(c for c in kills if c != winner)
    assert kills[loser] == lose
    # both duellists play the whole match (5 minutes = 3000 frames)
    per = fr.group_by("client").len()
    per = dict(zip(per["client"], per["len"]))
    assert per[winner] >= 3000 and per[loser] >= 3000
    # final frags stat agrees with the obituary count, player by player
    last = fr.sort("frame").group_by("client").agg(pl.col("frags").max())
    frags = dict(zip(last["client"], last["frags"]))
    assert (frags[winner], frags[loser]) == (win, lose)
    # every obituary's victim is dead in that frame (playerstate, not the print)
    obit = ev.filter(pl.col("kind") == "obituary").select("frame", client="target")
    dead = obit.join(fr.select("frame", "client", "health"), on=["frame", "client"], how="left")
    assert dead.height == win + lose and (dead["health"] <= 0).all()
    # every client with frames is a named player, and the MVD spectator is not one
    dummy = next(c for c, n in who.items() if n == "[MVDSPEC]")
    assert set(per) <= set(who) and dummy not in per


def test_moves_stay_within_max_velocity_except_teleports(tables: dict[str, pl.DataFrame]) -> None:
    fr = tables["frames"]
    ent = every_row(tables).select("frame", (pl.col("number") - 1).cast(pl.Int16).alias("client"),
                                    "event")
    df = (fr.join(ent, on=["frame", "client"], how="left").sort("client", "frame")
          .with_columns(*[pl.col(f"origin_{a}").diff().over("client").alias(f"d{a}") for a in "xyz"],
                        pl.col("frame").diff().over("client").alias("dframe"),
                        pl.col("pm_type").shift(1).over("client").alias("pm_prev")))
    steps = df.filter((pl.col("dframe") == 1) & (pl.col("pm_type") == PM_NORMAL)
                      & (pl.col("pm_prev") == PM_NORMAL))
    jumped = steps.filter(pl.col("event") == EV_PLAYER_TELEPORT)
    moved = steps.filter(pl.col("event") != EV_PLAYER_TELEPORT)
    bound = SV_MAXVELOCITY * FRAME_TIME_S + 0.125
    worst = moved.select(*[pl.col(f"d{a}").abs().max() for a in "xyz"]).row(0)
    assert max(worst) <= bound, worst
    # the exception is needed: the match-start respawn moves players across the map
    far = jumped.select(*[pl.col(f"d{a}").abs() for a in "xyz"]).max_horizontal()
    assert (far > bound).any()
    assert moved.height > 0.95 * steps.height


def test_dead_players_entities_sit_at_their_playerstate(tables: dict[str, pl.DataFrame]) -> None:
    """Not in PM_NORMAL, a player's entity origin comes over the wire, apart from the
    playerstate: the two must agree (they are the same edict)."""
    fr = tables["frames"].filter(pl.col("pm_type") != PM_NORMAL)
    ent = every_row(tables).select("frame", (pl.col("number") - 1).cast(pl.Int16).alias("client"),
                                    ex="origin_x", ey="origin_y", ez="origin_z")
    j = fr.join(ent, on=["frame", "client"], how="inner")
    assert j.height > 100
    for a in "xyz":
        assert (j[f"e{a}"] - j[f"origin_{a}"]).abs().max() == 0


def test_mvd_has_no_velocity_and_angles_are_wrapped(tables: dict[str, pl.DataFrame]) -> None:
    fr = tables["frames"]
    for col in ("velocity_x", "velocity_y", "velocity_z", "pm_flags"):
        assert fr[col].null_count() == fr.height
    for col in ("pitch", "yaw", "roll"):
        assert fr[col].min() >= -180 and fr[col].max() < 180
    assert fr["time_s"].to_numpy() == pytest.approx(fr["frame"].to_numpy() * FRAME_TIME_S)
    # this recorder left gun fields out (no PPS.WEAPONINDEX in any playerstate):
    # unknown, not zero; the entities' vwep model shows the railgun of this instagib duel
    assert fr["gunindex"].null_count() == fr["weapon"].null_count() == fr.height
    # player entities use the client model (255) and baseq2's skin packing:
    # low byte = client number, high byte = index into the vwep list
    # ("weapon.md2", then the "#" models of CS_MODELS in order)
    players = every_row(tables).filter(pl.col("modelindex") == 255)
    assert ((players["skin"] & 0xFF) == players["number"].cast(pl.Int64) - 1).all()
    vweps = ["weapon.md2"] + [v for v in tables["configstrings"].filter(
        pl.col("index").is_between(32, 32 + 255)).sort("index")["value"] if v.startswith("#")]
    assert {vweps[i] for i in (players["skin"] // 256).unique()} == {"#w_railgun.md2"}


def test_gzip_gives_the_same_frames(raw: bytes, tables: dict[str, pl.DataFrame]) -> None:
    t = decode_bytes(gzip.compress(raw), path="x.mvd2.gz")
    assert t["demos"]["compressed"][0].as_py() is True
    assert pl.from_arrow(t["frames"]).drop("demo_id").equals(tables["frames"].drop("demo_id"))


# ---- bad input ----------------------------------------------------------------


def test_truncated_file_keeps_earlier_frames(raw: bytes) -> None:
    offs = block_offsets(raw)
    k = 1000
    t = decode_bytes(raw[:offs[k] + 50], path="cut.mvd2")
    demo, err = t["demos"].to_pylist()[0], t["errors"].to_pylist()
    assert demo["status"] == "partial" and demo["frames"] == k
    assert len(err) == 1 and err[0]["offset"] == offs[k] and err[0]["path"] == "cut.mvd2"
    assert pl.from_arrow(t["frames"])["frame"].max() == k - 1


def test_flipped_command_byte_is_an_error_at_its_offset(raw: bytes) -> None:
    offs = block_offsets(raw)
    k = 2000
    bad = bytearray(raw)
    bad[offs[k] + 2] = 0x1F  # op 31: no such MVD command
    t = decode_bytes(bytes(bad), path="flip.mvd2")
    demo, err = t["demos"].to_pylist()[0], t["errors"].to_pylist()
    assert demo["status"] == "partial" and demo["frames"] == k
    assert err[0]["offset"] == offs[k] + 2 and "illegible" in err[0]["message"]


def test_absurd_block_length_and_missing_end(raw: bytes) -> None:
    offs = block_offsets(raw)
    bad = bytearray(raw)
    struct.pack_into("<H", bad, offs[10], 0xFFFF)
    err = decode_bytes(bytes(bad))["errors"].to_pylist()
    assert err[0]["offset"] == offs[10] and "exceeds" in err[0]["message"]
    t = decode_bytes(raw[:offs[5]])  # clean cut between blocks: no end marker
    assert t["demos"]["frames"][0].as_py() == 5 and t["errors"]["offset"][0].as_py() == offs[5]


def test_unsupported_version_is_refused_by_name(raw: bytes) -> None:
    bad = bytearray(raw)
    struct.pack_into("<H", bad, 11, 2050)  # minor version after magic, length, cmd, i32
    t = decode_bytes(bytes(bad))
    assert t["demos"]["status"][0].as_py() == "error"
    assert "MVD version 2050" in t["errors"]["message"][0].as_py()


@pytest.mark.parametrize("seed", range(20))
def test_random_byte_flips_never_raise(raw: bytes, seed: int) -> None:
    rng = np.random.default_rng(seed)
    bad = bytearray(raw[:40000])  # keep it quick: ~500 blocks
    for pos in rng.integers(6, len(bad), 5):
        bad[pos] ^= int(rng.integers(1, 256))
    t = decode_bytes(bytes(bad))
    status = t["demos"]["status"][0].as_py()
    assert status in ("ok", "partial", "error")
    for row in t["errors"].to_pylist():
        assert -1 <= row["offset"] <= len(bad)


def test_every_payload_message_is_read(raw: bytes) -> None:
    """No unicast/multicast payload of the real demo ends early (all its ops are known)."""
    from stages.demo.mvd2 import decode_mvd2

    cols = decode_mvd2(raw)
    assert cols.meta.get("mvd_payloads_cut", 0) == 0
    assert (cols.meta["mvd_version"], cols.meta["mvd_flags"]) == (2010, 1)  # MVF_NOMSGS


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(min_value=0, max_value=60000))
def test_any_prefix_keeps_the_frames_of_its_whole_blocks(raw: bytes, cut: int) -> None:
    """A file cut anywhere: one error at the first incomplete block, one frame per whole block."""
    offs = [o for o in block_offsets(raw) if o < 70000]
    t = decode_bytes(raw[:cut])
    err = t["errors"].to_pylist()
    assert len(err) == 1
    if cut < 4:  # not even the magic: the reader does not know the format
        return
    first_bad = next(i for i, o in enumerate(offs + [len(raw)])
                     if i == len(offs) or o + 2 + struct.unpack_from("<H", raw, o)[0] > cut)
    assert err[0]["offset"] == (offs[first_bad] if first_bad < len(offs) else cut)
    assert t["demos"]["frames"][0].as_py() == first_bad


def test_compiled_path_equals_python_path(raw: bytes) -> None:
    from stages.demo.mvd2 import decode_mvd2
    from stages.demo.mvd2.fast import decode_fast

    assert decode_fast is not None
    fast, slow = decode_mvd2(raw, fast=True), decode_mvd2(raw, fast=False)
    assert type(fast).__name__ == "MvdColumns" and fast.meta == slow.meta
    a, b = plain(fast.to_tables("id", "p")), plain(slow.to_tables("id", "p"))
    for name in a:
        assert a[name].equals(b[name]), name


def test_compiled_path_hands_faults_to_python(raw: bytes) -> None:
    from stages.demo.mvd2 import decode_mvd2
    from stages.demo.mvd2.fast import decode_fast

    offs = block_offsets(raw)
    cut = raw[:offs[300] + 7]
    assert decode_fast(cut) is None
    assert decode_mvd2(cut, fast=True).errors == decode_mvd2(cut, fast=False).errors == [
        (offs[300], "block of %d bytes truncated at end of file"
         % struct.unpack_from("<H", raw, offs[300])[0])]
