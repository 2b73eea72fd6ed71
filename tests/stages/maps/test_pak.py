"""PACK directory reader: members found, every bad offset an error naming the byte."""

from __future__ import annotations

import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stages.maps.errors import MapError
from stages.maps.pak import read_directory, read_member

from bspwriter import write_pak

MEMBERS = [("maps/a.bsp", b"A" * 100), ("maps/b.bsp", b"BB" * 7), ("readme.txt", b"")]


def _pak(tmp_path, data: bytes, name: str = "x.pak"):
    p = tmp_path / name
    p.write_bytes(data)
    return p


def test_members_and_bytes(tmp_path):
    p = _pak(tmp_path, write_pak(MEMBERS))
    members, errors = read_directory(p)
    assert errors == []
    assert [m.name for m in members] == [n for n, _ in MEMBERS]
    # offsets by hand: the 12-byte header, then the members back to back
    assert [m.offset for m in members] == [12, 112, 126]
    assert [m.entry for m in members] == [126, 190, 254]  # directory after the 126 data bytes
    assert [read_member(p, m) for m in members] == [d for _, d in MEMBERS]


def test_wrong_magic(tmp_path):
    with pytest.raises(MapError) as exc:
        read_directory(_pak(tmp_path, b"PAKK" + write_pak(MEMBERS)[4:]))
    assert exc.value.offset == 0 and "magic" in exc.value.message


def test_short_header(tmp_path):
    with pytest.raises(MapError) as exc:
        read_directory(_pak(tmp_path, b"PACK\x0c\x00"))
    assert exc.value.offset == 6 and "12 bytes" in exc.value.message


def test_directory_out_of_range(tmp_path):
    data = bytearray(write_pak(MEMBERS))
    struct.pack_into("<i", data, 8, 64 * 10)  # ten entries: past the end
    with pytest.raises(MapError) as exc:
        read_directory(_pak(tmp_path, bytes(data)))
    assert exc.value.offset == 4 and "outside" in exc.value.message


def test_entry_past_the_end_is_skipped_others_kept(tmp_path):
    data = bytearray(write_pak(MEMBERS))
    entry = 126 + 64  # maps/b.bsp's directory record
    struct.pack_into("<i", data, entry + 56, 10_000)
    p = _pak(tmp_path, bytes(data))
    members, errors = read_directory(p)
    assert [m.name for m in members] == ["maps/a.bsp", "readme.txt"]
    assert len(errors) == 1
    assert errors[0].offset == entry and "maps/b.bsp" in errors[0].message
    assert "past the end" in errors[0].message and errors[0].path == str(p)


def test_negative_length(tmp_path):
    data = bytearray(write_pak(MEMBERS))
    struct.pack_into("<i", data, 126 + 60, -5)
    members, errors = read_directory(_pak(tmp_path, bytes(data)))
    assert [m.name for m in members] == ["maps/b.bsp", "readme.txt"] and errors[0].offset == 126


def test_ragged_directory_length(tmp_path):
    data = bytearray(write_pak(MEMBERS))
    struct.pack_into("<i", data, 8, 64 * 3 - 10)
    members, errors = read_directory(_pak(tmp_path, bytes(data)))
    assert [m.name for m in members] == ["maps/a.bsp", "maps/b.bsp"]
    assert errors[0].offset == 8 and "multiple of 64" in errors[0].message


def test_member_cut_after_listing(tmp_path):
    p = _pak(tmp_path, write_pak(MEMBERS))
    members, _ = read_directory(p)
    p.write_bytes(p.read_bytes()[:50])
    with pytest.raises(MapError) as exc:
        read_member(p, members[0])
    assert exc.value.offset == members[0].entry and "ends at byte 50" in exc.value.message


def _check(tmp_path, data: bytes) -> None:
    p = _pak(tmp_path, data, "fuzz.pak")
    try:
        members, errors = read_directory(p)
    except MapError as exc:
        assert 0 <= exc.offset <= len(data)
        return
    for m in members:
        assert 0 <= m.offset and m.offset + m.length <= len(data)
        assert len(read_member(p, m)) == m.length
    for e in errors:
        assert 0 <= e.offset <= len(data)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=600))
def test_fuzz_random_bytes(tmp_path, data):
    _check(tmp_path, data)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255)), min_size=1, max_size=6),
       st.integers(0, 400))
def test_fuzz_mutated_pak(tmp_path, edits, cut):
    buf = bytearray(write_pak(MEMBERS))
    for pos, value in edits:
        buf[min(pos, len(buf) - 1)] = value
    _check(tmp_path, bytes(buf[:cut]) if cut < len(buf) else bytes(buf))
