"""IBSP v38 reader: the header, bounds-checked lumps, the entity lump, on real and broken maps."""

from __future__ import annotations

import pytest

from stages.maps.bsp import open_bsp, parse_entities, value, vector
from stages.maps.errors import MapError
from stages.maps.formats import Lump

import bspreference as ref
from bspwriter import ENTITIES, FACES, box, lump_entry, set_lump, write_bsp

MAPS = ("terminal", "city", "urbanjungle")
# from ../shared/maps/README.md: info_player_deathmatch per map
DEATHMATCH_SPAWNS = {"terminal": 8, "city": 6, "urbanjungle": 4}

SMALL_ENTITIES = [[("classname", "worldspawn"), ("message", "Small")],
                  [("classname", "info_player_deathmatch"), ("origin", "1 2 3"), ("angle", "90")]]


def small() -> bytes:
    return write_bsp([box((0, 0, 0), (64, 64, 64))], SMALL_ENTITIES)


@pytest.mark.parametrize("name", MAPS)
def test_real_map_entities_match_a_minimal_parse(maps_dir, name):
    data = ref.read(maps_dir / f"{name}.bsp")
    bsp = open_bsp(data, name)
    entities, fault = parse_entities(bsp)
    assert fault is None
    assert entities == ref.entities(data)
    assert value(entities[0], "classname") == "worldspawn"
    spawns = [e for e in entities if value(e, "classname") == "info_player_deathmatch"]
    assert len(spawns) == DEATHMATCH_SPAWNS[name]
    assert all(vector(value(e, "origin")) is not None for e in spawns)


@pytest.mark.parametrize("name", MAPS)
def test_real_map_lumps_are_whole_records(maps_dir, name):
    bsp = open_bsp(ref.read(maps_dir / f"{name}.bsp"), name)
    for lump in (Lump.PLANES, Lump.VERTEXES, Lump.TEXINFO, Lump.FACES, Lump.EDGES,
                 Lump.SURFEDGES, Lump.MODELS):
        assert len(bsp.records(lump)) * bsp.records(lump).itemsize == bsp.lumps[lump][1]


def test_wrong_magic_and_version():
    data = small()
    with pytest.raises(MapError) as exc:
        open_bsp(b"QBSP" + data[4:], "m.bsp")
    assert exc.value.offset == 0 and "magic" in exc.value.message
    with pytest.raises(MapError) as exc:
        open_bsp(data[:4] + (46).to_bytes(4, "little") + data[8:], "m.bsp")
    assert exc.value.offset == 4 and "version 46" in exc.value.message


def test_short_header():
    with pytest.raises(MapError) as exc:
        open_bsp(small()[:100], "m.bsp")
    assert exc.value.offset == 100 and "160 bytes" in exc.value.message


def test_lump_out_of_range_names_its_header_entry():
    data = small()
    ofs, _ = lump_entry(data, FACES)
    bsp = open_bsp(set_lump(data, FACES, ofs, 10_000_000), "m.bsp")
    with pytest.raises(MapError) as exc:
        bsp.records(Lump.FACES)
    assert exc.value.offset == 8 + 8 * FACES and "outside" in exc.value.message
    with pytest.raises(MapError):
        open_bsp(set_lump(data, FACES, -4, 20), "m.bsp").records(Lump.FACES)


def test_truncated_lump_names_the_ragged_tail():
    data = small()
    ofs, length = lump_entry(data, FACES)
    bsp = open_bsp(set_lump(data, FACES, ofs, length - 3), "m.bsp")
    with pytest.raises(MapError) as exc:
        bsp.records(Lump.FACES)
    assert exc.value.offset == ofs + length - 20 and "truncated" in exc.value.message


def test_truncated_file_loses_the_entity_lump_not_the_header():
    data = small()
    ofs, _ = lump_entry(data, ENTITIES)
    bsp = open_bsp(data[:ofs + 10], "m.bsp")  # the entity lump is cut
    entities, fault = parse_entities(bsp)
    assert entities == [] and fault.offset == 8 and "outside" in fault.message


def test_offsets_inside_a_pak_are_absolute():
    with pytest.raises(MapError) as exc:
        open_bsp(b"QBSP" + small()[4:], "pak0.pak", "maps/m.bsp", base=5000)
    assert (exc.value.offset, exc.value.path, exc.value.member) == (5000, "pak0.pak", "maps/m.bsp")
    assert str(exc.value) == "pak0.pak:maps/m.bsp: not a Quake II map: magic b'QBSP', expected b'IBSP' (at byte 5000)"


def _entities_of(text: bytes):
    """A map whose entity lump is ``text``; returns (entities, fault, offset of the lump)."""
    data = write_bsp([box((0, 0, 0), (8, 8, 8))], [])
    ofs, _ = lump_entry(data, ENTITIES)
    data = set_lump(data + text, ENTITIES, len(data), len(text))
    bsp = open_bsp(data, "m.bsp")
    return (*parse_entities(bsp), len(data) - len(text))


def test_entity_lump_syntax():
    ents, fault, _ = _entities_of(b'{\n"a" "1"\n// a comment\n"b" "two words"\n"a" "3"\n}\n{ c d }\x00junk')
    assert fault is None and ents == [[("a", "1"), ("b", "two words"), ("a", "3")], [("c", "d")]]
    assert value(ents[0], "a") == "3"  # the game sets fields in order: the last wins


@pytest.mark.parametrize("text, at, message", [
    (b'{ "a" "1" } { "b" "2', 18, "unclosed quote"),
    (b'{ "a" "1" } { "b" "2" ', 22, "ends inside a block"),
    (b'{ "a" "1" } { "b" }', 18, "has no value"),
    (b'{ "a" "1" } }', 12, "outside an entity block"),
    (b'{ "a" "1" } "x"', 12, "text outside"),
    (b'{ "a" "1" } { { }', 14, "inside an entity block"),
])
def test_entity_lump_faults_keep_what_came_before(text, at, message):
    ents, fault, base = _entities_of(text)
    assert ents == [[("a", "1")]]
    assert fault.offset == base + at and message in fault.message


def test_vector_values():
    assert vector("1 -2.5 3") == (1.0, -2.5, 3.0)
    assert vector("1 2") is None and vector("a b c") is None and vector(None) is None


def test_vector_rejects_non_places():
    assert vector("nan 0 0") is None and vector("1e39 0 0") is None and vector("inf 1 2") is None
