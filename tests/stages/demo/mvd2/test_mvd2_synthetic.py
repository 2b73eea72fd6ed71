"""The .mvd2 reader on small hand-built MVD streams (no corpus needed).

The bytes are laid out by hand from q2pro's writer (``src/server/mvd.c``), so
every expected value below is the one put on the wire.
"""

from __future__ import annotations

import struct

import polars as pl
import pytest

from stages.demo.protocol_mvd import PPS
from stages.demo.protocol import CS_ITEMS, CS_MAXCLIENTS, CS_MODELS, CS_PLAYERSKINS, U
from stages.demo.reader import decode_bytes, plain
from tests.helpers.entities import every_row

RAIL_TRAIL = 3  # TE_RAILTRAIL: pos start, pos end


def s(text: str) -> bytes:
    return text.encode("latin-1") + b"\0"


def player(num: int, bits: int, *fields: bytes) -> bytes:
    return struct.pack("<BH", num, bits) + b"".join(fields)


def entity(num: int, bits: int, *fields: bytes) -> bytes:
    if num > 255:
        bits |= U.NUMBER16
    for more, mask in ((U.MOREBITS1, 0xFFFFFF00), (U.MOREBITS2, 0xFFFF0000), (U.MOREBITS3, 0xFF000000)):
        if bits & mask:
            bits |= more
    head = bytes([bits & 0xFF])
    for shift, more in ((8, U.MOREBITS1), (16, U.MOREBITS2), (24, U.MOREBITS3)):
        if bits & more:
            head += bytes([(bits >> shift) & 0xFF])
    return head + (struct.pack("<H", num) if bits & U.NUMBER16 else bytes([num])) + b"".join(fields)


def frame_body(players: list[bytes], entities: list[bytes]) -> bytes:
    return b"\0" + b"".join(players) + b"\xff" + b"".join(entities) + b"\0\0"


def serverdata(configstrings: dict[int, str], dummy: int, body: bytes, version: int = 2010) -> bytes:
    cs = b"".join(struct.pack("<H", i) + s(v) for i, v in sorted(configstrings.items()))
    return (bytes([0x04 | 1 << 5]) + struct.pack("<iHi", 37, version, 77) + s("baseq2")
            + struct.pack("<h", dummy) + cs + struct.pack("<H", 2080) + body)


def mvd(*blocks: bytes) -> bytes:
    return b"MVD2" + b"".join(struct.pack("<H", len(b)) + b for b in blocks) + b"\0\0"


def stats(values: dict[int, int]) -> bytes:
    mask = sum(1 << i for i in values)
    return struct.pack("<I", mask) + b"".join(struct.pack("<h", values[i]) for i in sorted(values))


CONFIG = {
    0: "Test Map", CS_MAXCLIENTS: "4", CS_MODELS + 1: "maps/test.bsp", CS_MODELS + 2: "models/box.md2",
    CS_ITEMS + 3: "Shotgun", CS_ITEMS + 4: "Rocket Launcher",
    CS_PLAYERSKINS + 0: "Alpha Beta\\male/grunt", CS_PLAYERSKINS + 2: "Gamma\\female/athena",
    CS_PLAYERSKINS + 1: "[MVDSPEC]\\male/grunt",
}
ORIGIN, MODEL, EVENT, REMOVE = U.ORIGIN1 | U.ORIGIN2 | U.ORIGIN3, U.MODEL, U.EVENT, U.REMOVE


def demo() -> bytes:
    return mvd(*_blocks())


def _blocks() -> list[bytes]:
    p0_base = player(0, PPS.M_TYPE | PPS.M_ORIGIN | PPS.M_ORIGIN2 | PPS.VIEWANGLES | PPS.STATS,
                     b"\0", struct.pack("<3h", 800, -160, 24), struct.pack("<2h", -4096, 16384),
                     stats({1: 100, 8: CS_ITEMS + 3, 14: 0}))
    p2_base = player(2, PPS.M_TYPE | PPS.M_ORIGIN | PPS.M_ORIGIN2, b"\0", struct.pack("<3h", 0, 0, 0))
    dummy = player(1, PPS.M_TYPE, b"\1")
    e1 = entity(1, MODEL, b"\xff")  # player 0's entity: origin/angles omitted (PM_NORMAL)
    e5 = entity(5, MODEL | ORIGIN, b"\2", struct.pack("<3h", 80, 16, -8))
    block0 = serverdata(CONFIG, 1, frame_body([p0_base, p2_base, dummy], [e1, e5]))
    # frame 1: player 0 moves 10 qu in x; entity 5 fires an event
    block1 = b"\x06" + frame_body([player(0, PPS.M_ORIGIN, struct.pack("<2h", 880, -160))],
                                  [entity(5, EVENT, b"\7")])
    # frame 2: entity 5 leaves; player 0 picks up the rocket launcher; a death message
    obit = b"\x11\x01" + s("Gamma was railed by Alpha Beta\n")
    block2 = (obit + b"\x06" + frame_body([player(0, PPS.STATS, stats({8: CS_ITEMS + 4, 14: 1}))],
                                          [entity(5, REMOVE)]))
    # frame 3: entity 5 is back, only x sent: model and y/z come from its last state;
    # a unicast to player 0 with a private configstring and a centerprint; a rail trail
    uni = b"\x0d" + struct.pack("<H", CS_PLAYERSKINS + 3) + s("Private\\x/y") + b"\x0f" + s("hi")
    te = b"\x03" + bytes([RAIL_TRAIL]) + struct.pack("<6h", 8, 16, 24, 80, 16, 24)
    block3 = (b"\x06" + frame_body([], [entity(5, U.ORIGIN1, struct.pack("<h", 160))])
              + bytes([0x08]) + bytes([len(uni), 0]) + uni
              + bytes([0x0A]) + bytes([len(te)]) + te)
    return [block0, block1, block2, block3]


@pytest.fixture(scope="module")
def t() -> dict[str, pl.DataFrame]:
    return {k: pl.from_arrow(v) for k, v in decode_bytes(demo(), path="syn.mvd2").items()}


def test_header_and_frames(t: dict[str, pl.DataFrame]) -> None:
    d = t["demos"].row(0, named=True)
    assert (d["status"], d["frames"], d["map"], d["map_title"], d["game_dir"]) == (
        "ok", 4, "test", "Test Map", "baseq2")
    fr = t["frames"]
    assert set(fr["client"]) == {0, 2}  # client 1 is the MVD dummy
    p0 = fr.filter(pl.col("client") == 0).sort("frame")
    assert p0["frame"].to_list() == [0, 1, 2, 3]
    assert p0["origin_x"].to_list() == [100.0, 110.0, 110.0, 110.0]
    assert p0["origin_z"].to_list() == [3.0] * 4
    assert p0["pitch"][0] == pytest.approx(-22.5) and p0["yaw"][0] == pytest.approx(90.0)
    assert p0["health"].to_list() == [100] * 4 and p0["frags"].to_list() == [0, 0, 1, 1]
    assert p0["velocity_x"].null_count() == 4


def test_entities(t: dict[str, pl.DataFrame]) -> None:
    en = every_row(t)
    e5 = en.filter(pl.col("number") == 5).sort("frame")
    assert e5["frame"].to_list() == [0, 1, 3]  # removed in frame 2
    assert e5["event"].to_list() == [0, 7, 0]  # an event lasts one frame
    assert e5["origin_x"].to_list() == [10.0, 10.0, 20.0]
    assert e5["origin_y"].to_list() == [2.0, 2.0, 2.0]  # from its last state, not zero
    assert e5["model"].to_list() == ["models/box.md2"] * 3
    e1 = en.filter(pl.col("number") == 1).sort("frame")  # restored from player 0's state
    assert e1["origin_x"].to_list() == [100.0, 110.0, 110.0, 110.0]
    assert e1["angle_x"][0] == pytest.approx(-7.5) and e1["angle_y"][0] == pytest.approx(90.0)


def test_events(t: dict[str, pl.DataFrame]) -> None:
    ev = t["events"]
    obit = ev.filter(pl.col("kind") == "obituary").row(0, named=True)
    assert (obit["frame"], obit["attacker"], obit["target"], obit["means"]) == (2, 0, 2, "railgun")
    pick = ev.filter(pl.col("kind") == "pickup").sort("frame")
    assert pick.select("frame", "client", "item").rows() == [(0, 0, "Shotgun"), (2, 0, "Rocket Launcher")]
    cp = ev.filter(pl.col("kind") == "centerprint").row(0, named=True)
    assert (cp["frame"], cp["client"], cp["text"]) == (3, 0, "hi")
    private = ev.filter(pl.col("kind") == "configstring").row(0, named=True)
    assert (private["client"], private["index"]) == (0, CS_PLAYERSKINS + 3)
    assert CS_PLAYERSKINS + 3 not in t["configstrings"]["index"].to_list()
    rail = ev.filter(pl.col("kind") == "temp_entity").row(0, named=True)
    assert (rail["level"], rail["x"], rail["y"], rail["z"]) == (RAIL_TRAIL, 1.0, 2.0, 3.0)
    assert t["configstrings"].filter(pl.col("index") == 0)["frame"].to_list() == [-1]


def test_extended_limits_are_refused() -> None:
    data = mvd(serverdata(CONFIG, -1, frame_body([], []), version=2012)[:7] + b"\x04\x00")
    err = decode_bytes(data)["errors"]["message"][0].as_py()
    assert "extended-limits" in err


def test_player_number_out_of_range() -> None:
    data = mvd(serverdata(CONFIG, -1, frame_body([player(9, 0)], [])))
    t = decode_bytes(data)
    assert t["demos"]["status"][0].as_py() == "error"
    assert "player number 9" in t["errors"]["message"][0].as_py()


def test_unknown_payload_op_ends_only_that_payload() -> None:
    base = serverdata(CONFIG, -1, frame_body([], []))
    bad = b"\x0c" + s("serverdata inside a payload?")  # svc_serverdata: never in a payload
    good = b"\x0a\x02" + s("still here")  # svc_print, PRINT_HIGH
    block = bytes([0x0A, len(bad)]) + bad + bytes([0x0A, len(good)]) + good + b"\x06" + frame_body([], [])
    from stages.demo.mvd2 import decode_mvd2

    cols = decode_mvd2(mvd(base, block))
    assert not cols.errors and cols.n_frames == 2 and cols.meta["mvd_payloads_cut"] == 1
    t = cols.to_tables("id", "p")
    assert pl.from_arrow(t["events"]).filter(pl.col("kind") == "print")["text"].to_list() == ["still here"]


@pytest.mark.parametrize("fast", [True, False])
def test_both_paths_agree_on_the_synthetic_demo(fast: bool) -> None:
    from stages.demo.mvd2 import decode_mvd2

    a = plain(decode_mvd2(demo(), fast=fast).to_tables("id", "p"))
    b = plain(decode_mvd2(demo(), fast=False).to_tables("id", "p"))
    for name in a:
        assert a[name].equals(b[name]), name


def test_a_new_serverdata_starts_a_new_map() -> None:
    """A second serverdata (map change) restarts players, entities and configstrings;
    frames go on counting (the compiled path leaves such files to the Python one)."""
    from stages.demo.mvd2 import decode_mvd2
    from stages.demo.mvd2.fast import decode_fast

    second = {**CONFIG, 0: "Second Map", CS_MODELS + 1: "maps/two.bsp"}
    del second[CS_MODELS + 2]
    e5 = entity(5, ORIGIN, struct.pack("<3h", 8, 8, 8))  # no model: the old one is gone
    data = mvd(*_blocks(), serverdata(second, -1, frame_body([], [e5])))
    assert decode_fast(data) is None
    t = {k: pl.from_arrow(v) for k, v in decode_mvd2(data).to_tables("id", "p").items()}
    assert t["demos"]["frames"][0] == 5 and t["demos"]["map"][0] == "two"
    last = every_row(t).filter(pl.col("frame") == 4)
    assert last["number"].to_list() == [5] and last["modelindex"].to_list() == [0]
    assert t["frames"]["frame"].max() == 3  # nobody in the game on the new map
    names = t["configstrings"].filter(pl.col("index") == 0).sort("frame")
    assert names.select("frame", "value").rows() == [(-1, "Test Map"), (4, "Second Map")]
