"""Faces to fan triangles: which faces, how many triangles, which way they face."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from stages.maps.bsp import open_bsp, parse_entities
from stages.maps.errors import MapError
from stages.maps.formats import Surf
from stages.maps.mesh import build_mesh

import bspreference as ref
from bspwriter import EDGES, FACES, MODELS, SURFEDGES, box, lump_entry, write_bsp

MAPS = ("terminal", "city", "urbanjungle")


def world_with_door_and_trigger() -> bytes:
    room = box((0, 0, 0), (256, 256, 128))
    room[0] = (room[0][0], int(Surf.SKY))      # top: sky
    room[1] = (room[1][0], int(Surf.NODRAW))   # bottom: no-draw
    door = box((-8, -32, 0), (8, 32, 96))       # built around its origin brush
    trigger = box((10, 10, 10), (20, 20, 20))
    hexagon = ([(np.cos(a) * 50 + 128, np.sin(a) * 50 + 128, 1) for a in np.arange(6) * np.pi / 3], 0)
    entities = [[("classname", "worldspawn")],
                [("classname", "func_door_rotating"), ("model", "*1"), ("origin", "100 0 0")],
                [("classname", "trigger_multiple"), ("model", "*2")],
                [("classname", "func_wall"), ("model", "*9")]]  # names no model: ignored
    return write_bsp([room + [hexagon], door, trigger], entities)


def _mesh(data: bytes, **kw):
    bsp = open_bsp(data, "m.bsp")
    return build_mesh(bsp, parse_entities(bsp)[0], **kw)


def test_faces_kept_and_left_out():
    m = _mesh(world_with_door_and_trigger())
    # world: 4 walls + the hexagon (sky top, no-draw bottom out); door: 6; trigger: none
    assert m.counts == {"faces": 19, "in_models": 13, "drawn": 11, "sky": 1, "nodraw": 1, "trigger": 6}
    assert len(m.triangles) == 4 * 2 + 4 + 6 * 2       # a quad fans into 2, a hexagon into 4
    assert len(m.vertices) == 4 * 4 + 6 + 6 * 4
    assert sorted(set(m.face.tolist())) == [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12]
    assert set(m.model.tolist()) == {0, 1}


def test_door_moved_to_its_origin_and_optional():
    m = _mesh(world_with_door_and_trigger())
    door = np.unique(m.triangles[m.model == 1])
    assert m.vertices[door, 0].min() == 92 and m.vertices[door, 0].max() == 108
    assert _mesh(world_with_door_and_trigger(), brush_entities=False).counts["drawn"] == 5


def test_triangles_face_their_normal():
    m = _mesh(world_with_door_and_trigger())
    v = m.vertices[m.triangles].astype(np.float64)
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    assert (np.einsum("ij,ij->i", cross, m.normals[m.triangles[:, 0]]) > 0).all()
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1)
    # walls of the room face outward (a brush): the +x wall's normal is +x
    wall = m.triangles[(m.model == 0) & (m.face == 2)]
    assert np.allclose(m.normals[wall[0, 0]], (1, 0, 0))


@pytest.mark.parametrize("name", MAPS)
def test_real_map_mesh_has_the_visible_faces(maps_dir, name):
    data = ref.read(maps_dir / f"{name}.bsp")
    drawn, tris, hidden = ref.drawn_faces(data)
    m = _mesh(data)
    assert m.counts["drawn"] == drawn == len(np.unique(m.face))
    assert m.counts["sky"] + m.counts["nodraw"] == hidden > 0
    assert len(m.triangles) == tris
    assert m.triangles.max() < len(m.vertices)


@pytest.mark.parametrize("name", MAPS)
def test_real_map_winding_agrees_with_planes(maps_dir, name):
    """Fan triangles point where the face's plane points: by area, all but a sliver
    (collinear vertices make zero-area triangles; urbanjungle's terrain has slivers)."""
    m = _mesh(ref.read(maps_dir / f"{name}.bsp"))
    v = m.vertices[m.triangles].astype(np.float64)
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    area = np.linalg.norm(cross, axis=1) / 2
    agree = np.einsum("ij,ij->i", cross, m.normals[m.triangles[:, 0]]) > 0
    assert area[agree].sum() / area.sum() > 0.999


def _broken(edit) -> bytes:
    buf = bytearray(world_with_door_and_trigger())
    edit(buf)
    return bytes(buf)


def test_bad_texinfo_index():
    ofs = lump_entry(world_with_door_and_trigger(), FACES)[0]
    data = _broken(lambda b: struct.pack_into("<h", b, ofs + 20 * 3 + 10, 500))
    with pytest.raises(MapError) as exc:
        _mesh(data)
    assert exc.value.offset == ofs + 20 * 3 and "face 3: texinfo 500" in exc.value.message


def test_bad_surfedge_range():
    ofs = lump_entry(world_with_door_and_trigger(), FACES)[0]
    data = _broken(lambda b: struct.pack_into("<i", b, ofs + 20 * 4 + 4, 10_000))
    with pytest.raises(MapError) as exc:
        _mesh(data)
    assert exc.value.offset == ofs + 20 * 4 and "from surfedge 10000" in exc.value.message


def test_too_few_edges():
    ofs = lump_entry(world_with_door_and_trigger(), FACES)[0]
    data = _broken(lambda b: struct.pack_into("<h", b, ofs + 20 * 5 + 8, 2))
    with pytest.raises(MapError) as exc:
        _mesh(data)
    assert exc.value.offset == ofs + 20 * 5 and "2 edges" in exc.value.message


def test_bad_edge_index():
    ofs = lump_entry(world_with_door_and_trigger(), SURFEDGES)[0]
    data = _broken(lambda b: struct.pack_into("<i", b, ofs + 4 * 9, -70_000))
    with pytest.raises(MapError) as exc:
        _mesh(data)
    assert exc.value.offset == ofs + 4 * 9 and "edge -70000" in exc.value.message


def test_bad_vertex_index():
    ofs = lump_entry(world_with_door_and_trigger(), EDGES)[0]
    data = _broken(lambda b: struct.pack_into("<H", b, ofs + 4 * 9, 60_000))
    with pytest.raises(MapError) as exc:
        _mesh(data)
    assert exc.value.offset == ofs + 4 * 9 and "vertex 60000" in exc.value.message


def test_model_faces_out_of_range():
    ofs = lump_entry(world_with_door_and_trigger(), MODELS)[0]
    data = _broken(lambda b: struct.pack_into("<i", b, ofs + 48 * 1 + 44, 999))
    with pytest.raises(MapError) as exc:
        _mesh(data)
    assert exc.value.offset == ofs + 48 and "model 1 faces" in exc.value.message
