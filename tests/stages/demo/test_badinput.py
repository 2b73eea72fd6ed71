"""Bad input: every fault is an errors row with an offset, frames before it are kept."""

from __future__ import annotations

import gzip
import struct
from pathlib import Path

import pyarrow as pa
import pytest

from stages.demo import dm2
from stages.demo.protocol import CS_PLAYERSKINS, Svc
from stages.demo.reader import decode_bytes, read_demo

SMALL = "libq2-test.dm2"  # 29 blocks: 6 connection blocks, then 23 frames


@pytest.fixture
def small(corpus_dir: Path) -> bytes:
    return (corpus_dir / SMALL).read_bytes()


def _status(t: dict[str, pa.Table]) -> tuple[str, int, int]:
    d = t["demos"].to_pylist()[0]
    return d["status"], d["frames"], t["errors"].num_rows


def _blocks(buf: bytes) -> list[tuple[int, int]]:
    return list(dm2.iter_blocks(buf))


def _block(payload: bytes) -> bytes:
    return struct.pack("<i", len(payload)) + payload


def _connection(buf: bytes) -> bytes:
    """The first 6 blocks (serverdata, configstrings, baselines) of a real demo, framed."""
    return buf[:_blocks(buf)[5][1]]


@pytest.mark.corpus
def test_truncated_keeps_frames_before_the_cut(small):
    blocks = _blocks(small)
    start, end = blocks[15]  # block 15 holds frame 10 (blocks 6.. hold frames 1..)
    t = decode_bytes(small[:start + 3])
    status, frames, n_err = _status(t)
    assert (status, frames, n_err) == ("partial", 9, 1)
    err = t["errors"].to_pylist()[0]
    assert err["offset"] == start - 4 and "runs past the end" in err["message"]
    full = decode_bytes(small)["frames"].slice(0, 9)
    assert t["frames"].drop(["demo_id"]).equals(full.drop(["demo_id"]))


@pytest.mark.corpus
def test_missing_end_marker(small):
    status, frames, _ = _status(t := decode_bytes(small[:-4]))
    assert (status, frames) == ("partial", 23)
    assert "end-of-demo" in t["errors"]["message"][0].as_py()


def test_zero_length_file(tmp_path):
    p = tmp_path / "empty.dm2"
    p.write_bytes(b"")
    t = read_demo(p)
    assert _status(t) == ("error", 0, 1)
    assert t["errors"].to_pylist()[0]["path"] == str(p)


def test_not_a_demo(tmp_path):
    p = tmp_path / "notes.dm2"
    p.write_text("This is a shopping list, not a demo.\n" * 20)
    t = read_demo(p)
    assert _status(t) == ("error", 0, 1)
    assert t["errors"]["offset"][0].as_py() == 0
    assert "not a demo block" in t["errors"]["message"][0].as_py()


def test_missing_file_is_an_error_row(tmp_path):
    t = read_demo(tmp_path / "nope.dm2")
    assert _status(t) == ("error", 0, 1)


@pytest.mark.corpus
def test_absurd_block_length(small):
    start, _ = _blocks(small)[10]
    bad = small[:start - 4] + struct.pack("<i", 0x7FFFFFF0) + small[start:]
    t = decode_bytes(bad)
    assert _status(t) == ("partial", 4, 1)
    assert t["errors"]["offset"][0].as_py() == start - 4
    assert "not a demo block" in t["errors"]["message"][0].as_py()


@pytest.mark.corpus
def test_configstring_index_out_of_range(small):
    conn = _connection(small)
    bad = conn + _block(bytes([Svc.CONFIGSTRING]) + struct.pack("<h", 5000) + b"x\0") \
        + small[len(conn):]
    t = decode_bytes(bad)
    assert _status(t) == ("error", 0, 1)
    assert t["errors"]["offset"][0].as_py() == len(conn) + 5  # the index, after len + op
    assert "configstring index 5000 out of range" in t["errors"]["message"][0].as_py()


@pytest.mark.corpus
def test_entity_number_out_of_range(small):
    conn = _connection(small)
    # spawnbaseline: bits MOREBITS1 | NUMBER16 (0x80, 0x01), number 2000
    bad = conn + _block(bytes([Svc.SPAWNBASELINE, 0x80, 0x01]) + struct.pack("<H", 2000))
    t = decode_bytes(bad + struct.pack("<i", -1))
    assert _status(t)[0] == "error"
    assert t["errors"]["offset"][0].as_py() == len(conn) + 5
    assert "entity number 2000 out of range" in t["errors"]["message"][0].as_py()


@pytest.mark.corpus
def test_unknown_message_names_offset(small):
    start, _ = _blocks(small)[8]
    bad = bytearray(small)
    bad[start] = 77
    t = decode_bytes(bytes(bad))
    assert _status(t) == ("partial", 2, 1)
    assert t["errors"].to_pylist()[0]["offset"] == start
    assert "unknown server message 77" in t["errors"]["message"][0].as_py()


@pytest.mark.corpus
@pytest.mark.parametrize("protocol,name", [(35, "R1Q2"), (36, "Q2PRO"), (26, "old retail"),
                                           (56, "KMQuake2"), (2023, "re-release")])
def test_other_protocols_refused_by_name(small, protocol, name):
    bad = bytearray(small)
    struct.pack_into("<i", bad, 5, protocol)  # after the block length and the svc byte
    t = decode_bytes(bytes(bad))
    assert _status(t) == ("error", 0, 1)
    msg = t["errors"]["message"][0].as_py()
    assert name in msg and str(protocol) in msg
    assert t["demos"]["protocol"][0].as_py() == protocol


@pytest.mark.corpus
def test_flipped_bytes_never_raise(small):
    blocks = _blocks(small)
    full = decode_bytes(small)["frames"]
    for k in range(6, len(blocks), 3):
        start, end = blocks[k]
        for pos in (start, (start + end) // 2, end - 1):
            bad = bytearray(small)
            bad[pos] ^= 0xFF
            t = decode_bytes(bytes(bad))
            status, frames, _ = _status(t)
            assert status in (("ok", "partial") if k > 6 else ("ok", "partial", "error"))
            n_before = k - 6  # frames in the intact blocks before the flip
            assert frames >= n_before
            assert t["frames"].slice(0, n_before).drop(["demo_id"]).equals(
                full.slice(0, n_before).drop(["demo_id"]))


def test_gzip_bomb_is_capped():
    bomb = gzip.compress(b"\0" * (64 << 20), compresslevel=9)
    assert len(bomb) < 200_000
    t = decode_bytes(bomb, max_inflated_bytes=1 << 20)
    assert t["demos"]["status"][0].as_py() == "error"
    msgs = t["errors"]["message"].to_pylist()
    assert any("exceeds the cap of 1048576 bytes" in m for m in msgs)
    assert t["demos"]["compressed"][0].as_py() is True


@pytest.mark.corpus
def test_truncated_gzip_keeps_frames(small):
    gz = gzip.compress(small)
    t = decode_bytes(gz[:-200])  # the frames are the last ~2.5 kB of the file
    status, frames, n_err = _status(t)
    assert status == "partial" and 0 < frames < 23
    assert any("gzip" in m for m in t["errors"]["message"].to_pylist())


@pytest.mark.corpus
def test_hostile_names_are_data_only(small, tmp_path, monkeypatch):
    """A game dir, map and player name made of path separators and control characters
    are decoded as text; nothing is created anywhere (we only read)."""
    monkeypatch.chdir(tmp_path)
    conn = _connection(small)
    evil = "../../tmp/x\x01\x1b[2J"
    extra = (bytes([Svc.CONFIGSTRING]) + struct.pack("<h", CS_PLAYERSKINS) + evil.encode() + b"\0"
             + bytes([Svc.CONFIGSTRING]) + struct.pack("<h", 33) + b"maps/../../etc/passwd\0")
    t = decode_bytes(conn + _block(extra) + small[len(conn):])
    assert t["demos"]["status"][0].as_py() == "ok"
    assert t["demos"]["map"][0].as_py() == "passwd"
    values = t["configstrings"]["value"].to_pylist()
    assert evil in values
    assert list(tmp_path.iterdir()) == []
