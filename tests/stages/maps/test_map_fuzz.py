"""Fuzzing the map readers: any bytes give tables and errors with offsets, never a traceback.

Small synthetic maps (``bspwriter``) are mutated, cut and packed; ``read_map``
must return a status, tables to the schemas, and errors whose offsets lie in
the file. A real map's header and face lump are mutated too (when present).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from schemas import world as schema
from stages.maps.find import Source, locate
from stages.maps.tables import read_map
from bspwriter import FACES, SURFEDGES, box, lump_entry, write_bsp, write_pak

MAPS = Path(__file__).resolve().parents[3] / ".." / "shared" / "maps"
SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                      HealthCheck.too_slow])


def base_map() -> bytes:
    door = box((-8, -32, 0), (8, 32, 96))
    entities = [[("classname", "worldspawn"), ("message", "fuzz")],
                [("classname", "info_player_deathmatch"), ("origin", "10 20 30"), ("angle", "45")],
                [("classname", "weapon_railgun"), ("origin", "1 2 3"), ("spawnflags", "2048")],
                [("classname", "func_door"), ("model", "*1"), ("origin", "64 0 0")]]
    return write_bsp([box((0, 0, 0), (128, 128, 64)), door], entities)


BASE = base_map()


def _check(tmp_path: Path, data: bytes, name: str = "fuzz.bsp") -> dict:
    p = tmp_path / name
    p.write_bytes(data)
    w = read_map(Source("fuzz", p))
    for table, t in w.tables.items():
        assert t.schema.equals(schema.TABLES[table]), table
    row = w.tables["maps"].to_pylist()[0]
    assert row["status"] in ("ok", "partial", "error")
    assert (row["status"] == "ok") == (w.tables["errors"].num_rows == 0)
    for err in w.tables["errors"].to_pylist():
        assert 0 <= err["offset"] <= len(data) and err["path"] == str(p)
    assert len(w.files) == w.tables["meshes"].num_rows
    return row


def test_clean_map(tmp_path):
    row = _check(tmp_path, BASE)
    assert (row["status"], row["spawns"], row["items"], row["triangles"]) == ("ok", 1, 1, 24)


def test_overlapping_face_runs_are_refused(tmp_path):
    """Every face claiming all surfedges would make the mesh quadratic in the file size."""
    buf = bytearray(BASE)
    ofs, length = lump_entry(BASE, FACES)
    n_surf = lump_entry(BASE, SURFEDGES)[1] // 4
    for f in range(length // 20):
        struct.pack_into("<ih", buf, ofs + 20 * f + 4, 0, min(n_surf, 32767))
    row = _check(tmp_path, bytes(buf))
    assert row["status"] == "partial" and row["spawns"] == 1  # the entities survive


def test_a_model_named_by_many_entities_is_drawn_once(tmp_path):
    many = [[("classname", "worldspawn")]] + [[("classname", "func_wall"), ("model", "*1")]] * 500
    data = write_bsp([box((0, 0, 0), (8, 8, 8)), box((20, 0, 0), (28, 8, 8))], many)
    assert _check(tmp_path, data)["triangles"] == 24


@settings(max_examples=150, **SETTINGS)
@given(st.binary(max_size=1024))
def test_random_bytes(tmp_path, data):
    _check(tmp_path, data)


@settings(max_examples=150, **SETTINGS)
@given(st.binary(min_size=4, max_size=400))
def test_random_bytes_after_a_good_magic(tmp_path, tail):
    _check(tmp_path, b"IBSP\x26\x00\x00\x00" + tail)


@pytest.mark.slow
@settings(max_examples=300, **SETTINGS)
@given(st.lists(st.tuples(st.integers(0, len(BASE) - 1), st.integers(0, 255)), min_size=1, max_size=8),
       st.integers(0, len(BASE)))
def test_mutated_map(tmp_path, edits, cut):
    buf = bytearray(BASE)
    for pos, value in edits:
        buf[pos] = value
    _check(tmp_path, bytes(buf[:cut]) if cut < len(BASE) // 3 else bytes(buf))


@settings(max_examples=100, **SETTINGS)
@given(st.lists(st.tuples(st.integers(8, 8 + 8 * 19 - 1), st.integers(0, 255)), min_size=1, max_size=4))
def test_mutated_lump_table(tmp_path, edits):
    buf = bytearray(BASE)
    for pos, value in edits:
        buf[pos] = value
    _check(tmp_path, bytes(buf))


@settings(max_examples=100, **SETTINGS)
@given(st.lists(st.tuples(st.integers(0, 700), st.integers(0, 255)), min_size=1, max_size=4))
def test_mutated_pak_holding_a_map(tmp_path, edits):
    buf = bytearray(write_pak([("maps/fuzz.bsp", BASE)]))
    directory = len(buf) - 64
    for pos, value in edits:  # the header, the directory entry, the map's first bytes
        at = pos if pos < 300 else directory + (pos - 300) % 64
        buf[at] = value
    p = tmp_path / "fuzz.pak"
    p.write_bytes(bytes(buf))
    found, errors = locate(["fuzz"], [p])
    for e in errors:
        assert 0 <= e.offset <= len(buf)
    if "fuzz" in found:
        w = read_map(found["fuzz"])
        for err in w.tables["errors"].to_pylist():
            assert 0 <= err["offset"] <= len(buf)


@pytest.mark.slow
@pytest.mark.maps
@settings(max_examples=60, **SETTINGS)
@given(st.lists(st.tuples(st.integers(0, 20_000), st.integers(0, 255)), min_size=1, max_size=6))
def test_mutated_real_map(tmp_path, edits):
    """Edits in the header and the first ~20 kB (planes) and in the face lump of city.bsp."""
    if not (MAPS / "city.bsp").exists():
        pytest.skip("needs ../shared/maps")
    buf = bytearray((MAPS / "city.bsp").read_bytes())
    faces = lump_entry(bytes(buf), FACES)[0]
    for pos, value in edits:
        buf[pos if pos < 10_000 else faces + pos - 10_000] = value
    _check(tmp_path, bytes(buf), "city.bsp")


def test_fuzz_base_is_what_the_tests_think():
    assert BASE[:4] == b"IBSP" and np.frombuffer(BASE[4:8], "<i4")[0] == 38
