"""Brush entities in the navigation collision: each spawn rule of g_func.c on planted entities,
solid submodels stopping traces on real maps (wizs' func_walls, city's doors), and the door and
teleport edges of the graph."""

from __future__ import annotations

import numpy as np
import pytest

from stages.maps.brushents import brush_entities, nav_hull, role
from stages.maps.bsp import open_bsp, parse_entities
from stages.maps.collision import DIST_EPSILON, PLAYER_MINS, box_trace, load_hull
from stages.maps.formats import Lump
from stages.maps.navgraph import _through, _teleports

from test_navmoves import FLOOR, STAND, boxes_hull


def _e(**kv) -> list[tuple[str, str]]:
    return [(k, str(v)) for k, v in kv.items()]


@pytest.mark.parametrize("ent, want", [
    (_e(classname="func_wall"), "solid"),                      # just a wall
    (_e(classname="func_wall", spawnflags=2), None),          # TRIGGER_SPAWN (forced), not on
    (_e(classname="func_wall", spawnflags=1), None),
    (_e(classname="func_wall", spawnflags=6), "solid"),       # START_ON | TOGGLE
    (_e(classname="func_wall", spawnflags=8), "solid"),       # ANIMATED only: a wall
    (_e(classname="func_door"), "door"),                       # opens on touch
    (_e(classname="func_door_rotating", spawnflags=32), "door"),  # TOGGLE: still touch
    (_e(classname="func_door", targetname="d1"), "solid"),    # needs a button
    (_e(classname="func_door", health=50), "solid"),          # needs shooting
    (_e(classname="func_door", health=0), "door"),
    (_e(classname="func_door", spawnflags=1), None),          # START_OPEN
    (_e(classname="func_door", spawnflags=0x800), None),      # not in deathmatch
    (_e(classname="func_button", health=50), "solid"),
    (_e(classname="func_explosive", spawnflags=1), None),
    (_e(classname="trigger_hurt"), None),
    (_e(classname="func_plat"), "solid"),
])
def test_spawn_rules(ent, want):
    assert role(ent) == want


@pytest.fixture(scope="module")
def open_map(maps_dir):
    def load(name):
        bsp = open_bsp((maps_dir / f"{name}.bsp").read_bytes(), name)
        return bsp, parse_entities(bsp)[0]
    return load


@pytest.mark.maps
def test_wizs_func_walls_stop_a_player_on_their_tops(open_map):
    bsp, ents = open_map("wizs")
    hull, be = nav_hull(bsp, ents)
    assert len(be.solid) == 24 and not len(be.door_lo)  # 24 plain func_walls
    models = bsp.records(Lump.MODELS)
    top = models["maxs"][be.solid][:, 2].astype(float)
    mid = (models["mins"][be.solid] + models["maxs"][be.solid]).astype(float) / 2
    start = np.column_stack([mid[:, :2], top + 40.0])
    end = np.column_stack([mid[:, :2], top - 200.0])
    hit = box_trace(hull, start, end)
    # the box's feet (origin - 24) rest on the wall's top, a DIST_EPSILON above it, where the
    # top is flat at the middle (sloped or stepped tops end lower, never below the world's)
    on_top = np.abs(hit.endpos[:, 2] - (top - PLAYER_MINS[2] + DIST_EPSILON)) <= 0.05
    assert on_top.sum() >= 20, hit.endpos[~on_top]
    world = box_trace(load_hull(bsp), start, end)
    assert (hit.endpos[:, 2] >= world.endpos[:, 2] - 1e-6).all()
    # over the walls not flush with a world floor, the world alone lets the box fall through
    through = world.endpos[:, 2] < top - PLAYER_MINS[2] - 1
    assert through.sum() >= len(top) // 2 and (hit.endpos[through, 2] > world.endpos[through, 2] + 1).all()


@pytest.mark.maps
def test_bwcity2_trigger_spawned_walls_are_not_solid_and_city_doors_open_on_touch(open_map):
    bsp, ents = open_map("bwcity2")
    be = brush_entities(bsp, ents)
    # the func_rotating (*1) and the spawnflags-6 walls; the spawnflags-2 walls wait for a trigger
    assert sorted(be.solid.tolist()) == [1, 8, 11, 12]
    bsp, ents = open_map("city")
    be = brush_entities(bsp, ents)
    assert len(be.door_lo) == 4 and sorted(be.solid.tolist()) == [5, 6]  # 4 doors, 2 buttons
    # the first door (model *1 at origin -757 -175 424) spans its model's bounds there
    m = bsp.records(Lump.MODELS)[1]
    np.testing.assert_allclose(be.door_lo[0], m["mins"] + [-757, -175, 424])


def test_door_edges_are_the_moves_whose_box_meets_a_door():
    lo, hi = np.array([[100.0, -64, 0]]), np.array([[104.0, 64, 96]])
    a = np.array([[0.0, 0, 24], [0, 0, 24], [0, 200, 24], [60, 0, 24]])
    b = np.array([[200.0, 0, 24], [0, 96, 24], [200, 200, 24], [84, 0, 24]])
    # through it; beside it; past its end (y 200 > 64 + 16); stopping 16 short (box edge 100)
    assert _through(a, b, lo, hi).tolist() == [True, False, False, True]


def test_a_teleporter_links_the_nodes_at_its_pad_to_its_destination():
    hull = boxes_hull([FLOOR])
    xyz = np.array([[0.0, 0, STAND], [32, 0, STAND], [200, 0, STAND], [400, 400, STAND]])

    class Ents:
        teleport_from = np.array([[0.0, 0, 16]])
        teleport_to = np.array([[400.0, 400, 10 + 10]])
    src, dst = _teleports(hull, xyz, Ents)
    assert src.tolist() == [0, 1] and dst.tolist() == [3, 3]


def test_a_spawn_pad_is_a_solid_box_a_step_or_a_wall():
    from stages.maps.brushents import PAD_MAXS, PAD_MINS
    from stages.maps.collision import with_boxes
    from stages.maps.navmoves import FAIL, STEP, move_kinds

    def pad_at(z):  # a spawn point z above the floor: its pad spans z-24 .. z-16
        o = np.array([96.0, 0.0, z])
        return with_boxes(boxes_hull([FLOOR]), [o + PAD_MINS], [o + PAD_MAXS])
    low, high = pad_at(24.0), pad_at(40.0)  # pad top 8 qu up (a step); 24 up, floating 16
    down = box_trace(low, [[96.0, 0, 100]], [[96.0, 0, 0]])
    np.testing.assert_allclose(down.endpos[0, 2], 8 + STAND)  # resting on the pad's top
    assert down.normal[0].tolist() == [0.0, 0.0, 1.0]
    a, b = np.array([[0.0, 0, STAND]]), np.array([[96.0, 0, 8 + STAND]])
    assert move_kinds(low, a, b, np.array([False]))[0] == STEP
    assert move_kinds(high, a, b + [0, 0, 16], np.array([False]))[0] == FAIL
    side = box_trace(high, a, a + [200.0, 0, 0])  # the floating pad stops a walk under it
    np.testing.assert_allclose(side.endpos[0, 0], 96 - 32 - 16 - DIST_EPSILON)


@pytest.mark.maps
def test_wizs_spawns_rest_on_their_pads_and_have_nodes_there(open_map):
    from stages.maps.mesh import build_mesh
    from stages.maps.navgraph import build_navgraph, standing
    bsp, ents = open_map("wizs")
    hull, be = nav_hull(bsp, ents)
    assert len(be.pad_lo) == 30  # wizs' 30 deathmatch spawns
    spawns = (be.pad_lo + be.pad_hi) / 2 + [0, 0, 20.0]  # the pad's middle is 20 below
    rest = standing(hull, spawns, pad=False)
    np.testing.assert_allclose(rest[:, 2], spawns[:, 2] - 16 + STAND, atol=1e-6)
    g = build_navgraph(hull, build_mesh(bsp, ents), ents=be)
    d = np.min(np.linalg.norm(g.xyz[None] - rest[:, None], axis=2), axis=1)
    # a node on every pad: its centre, or a grid point of the pad's top merged with it
    assert (d <= 32.0).all() and (d < 1.0).sum() >= len(d) // 2
