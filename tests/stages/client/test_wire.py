"""The client's wire pieces without a network: checksum, usercmd deltas, the netchan."""

from __future__ import annotations

import struct

import pytest

from stages.client.crc import SEQUENCE_TABLE, crc16, sequence_crc_byte
from stages.client.netchan import Netchan, NetchanError
from stages.client.usercmd import NULL_CMD, UserCmd, angle16, decode_move, encode_move, \
    read_delta_usercmd, write_delta_usercmd
from stages.demo.bytereader import ByteReader
from stages.demo.netprotocol import MAX_PACKETLEN, Clc
from stages.synth.dm2_writer import ByteWriter


def test_crc16_is_ccitt_false():
    # the catalogued check value of CRC-16/CCITT-FALSE (and of XMODEM's polynomial with 0xffff)
    assert crc16(b"123456789") == 0x29B1
    assert crc16(b"") == 0xFFFF


def test_sequence_table_is_id_s_chktbl_zero_padded():
    # 1024 bytes: 960 listed in qcommon/crc.c (first 0x84 0x47 0x51, last 0xcb 0x32), C pads zeros
    assert len(SEQUENCE_TABLE) == 1024
    assert SEQUENCE_TABLE[:3] == bytes([0x84, 0x47, 0x51]) and SEQUENCE_TABLE[958:960] == b"\xcb\x32"
    assert set(SEQUENCE_TABLE[960:]) == {0}


def test_sequence_crc_byte_by_its_definition():
    # low byte of crc16(block) ^ byte sum(block), block = data[:60] + 4 table bytes at seq % 1020
    data = bytes(range(70))
    for seq in (0, 1, 957, 1019, 1020, 123456):
        at = seq % 1020
        block = data[:60] + SEQUENCE_TABLE[at:at + 4]
        assert sequence_crc_byte(data, seq) == (crc16(block) ^ sum(block)) & 0xFF
    assert sequence_crc_byte(b"\x01", 5) != sequence_crc_byte(b"\x01", 6)
    with pytest.raises(ValueError):
        sequence_crc_byte(b"", -1)


def test_usercmd_delta_round_trip_and_sizes():
    a = UserCmd(msec=100, pitch=10, yaw=-2000, forward=300, side=-200, up=400, buttons=1)
    b = UserCmd(msec=100, pitch=10, yaw=-1900, forward=300, side=-200, up=0, buttons=1)
    w = ByteWriter()
    write_delta_usercmd(w, NULL_CMD, a)
    write_delta_usercmd(w, a, b)
    write_delta_usercmd(w, b, b)
    r = ByteReader(bytes(w.buf))
    assert read_delta_usercmd(r, NULL_CMD) == a
    assert read_delta_usercmd(r, a) == b
    assert read_delta_usercmd(r, b) == b
    # null -> a: bits, 5 shorts (pitch yaw forward side up), buttons, msec, lightlevel;
    # a -> b: bits, 2 shorts (yaw, up), msec, lightlevel; b -> b: bits, msec, lightlevel
    assert len(w.buf) == (1 + 2 * 5 + 1 + 2) + (1 + 2 * 2 + 2) + 3


def test_usercmd_make_takes_off_delta_angles():
    cmd = UserCmd.make(100, pitch_deg=0.0, yaw_deg=90.0, delta_angles=(0, 1000, 0), forward=999)
    assert cmd.yaw == angle16(90.0) - 1000 and cmd.forward == 400 and cmd.msec == 100
    assert angle16(180.0) == -32768 and angle16(-90.0) == -16384


def test_encode_move_layout_and_checksum():
    cmds = [UserCmd(msec=100), UserCmd(msec=100, yaw=5), UserCmd(msec=100, yaw=9, forward=300)]
    data = encode_move(cmds, lastframe=77, sequence=42)
    assert data[0] == Clc.MOVE
    assert struct.unpack_from("<i", data, 2)[0] == 77
    lastframe, back, ok = decode_move(ByteReader(data, 1), 42)
    assert (lastframe, back, ok) == (77, cmds, True)
    assert not decode_move(ByteReader(data, 1), 43)[2]  # keyed by the packet's sequence


def _server_packet(seq: int, ack: int, reliable: bool = False, rack: int = 0, body: bytes = b"") -> bytes:
    return struct.pack("<II", seq | (reliable << 31), ack | (rack << 31)) + body


def test_netchan_reliable_is_resent_only_when_lost():
    ch = Netchan(qport=7)
    ch.queue_reliable(b"\x04new\x00")
    p1 = ch.transmit()
    seq, ack, qport = struct.unpack_from("<IIH", p1)
    assert seq == 1 | 1 << 31 and qport == 7 and p1.endswith(b"new\x00")
    p2 = ch.transmit(b"U")  # not acknowledged yet, not known lost: no resend
    assert struct.unpack_from("<I", p2)[0] == 2 and p2.endswith(b"U")
    # the server acknowledges packet 3 without flipping our toggle: packet 1 was lost
    ch.transmit()
    assert ch.process(_server_packet(1, 3, rack=0)) == b""
    p4 = ch.transmit()
    assert struct.unpack_from("<I", p4)[0] >> 31 == 1 and p4.endswith(b"new\x00")
    # now delivered (toggle 1 acknowledged): the next queued message goes out
    assert ch.process(_server_packet(2, 4, rack=1)) == b""
    ch.queue_reliable(b"\x04begin\x00")
    p5 = ch.transmit()
    assert p5.endswith(b"begin\x00") and struct.unpack_from("<I", p5)[0] >> 31 == 1


def test_netchan_drops_stale_and_duplicated_packets_and_counts_gaps():
    ch = Netchan(qport=1)
    assert ch.process(_server_packet(5, 0, reliable=True, body=b"A")) == b"A"
    assert ch.incoming_reliable_sequence == 1 and ch.dropped == 4
    assert ch.process(_server_packet(5, 0, reliable=True, body=b"A")) is None  # duplicate
    assert ch.process(_server_packet(3, 0, body=b"old")) is None  # stale
    assert ch.incoming_reliable_sequence == 1  # a duplicated reliable never flips the toggle twice
    ack = struct.unpack_from("<II", ch.transmit(), 0)[1]
    assert ack == 5 | 1 << 31
    assert ch.process(b"\x01\x02") is None  # a runt
    with pytest.raises(NetchanError, match="at most 1400"):
        ch.process(_server_packet(6, 0, body=bytes(MAX_PACKETLEN)))


def test_netchan_reliable_overflow_is_an_error():
    ch = Netchan(qport=1)
    with pytest.raises(NetchanError, match="overflow"):
        for _ in range(200):
            ch.queue_reliable(b"\x04" + b"x" * 20 + b"\x00")
