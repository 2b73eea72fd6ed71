"""The bot's spawn points and items come from the world stage's readers, on real and planted maps."""

from __future__ import annotations

import polars as pl
import pytest

from stages.client.mappoints import PICKUP_NAMES, from_world, read_bsp
from stages.maps.errors import MapError

TERMINAL_ITEMS = ("ammo_shells", "ammo_rockets", "ammo_grenades", "ammo_cells", "ammo_slugs",
                  "weapon_machinegun", "weapon_rocketlauncher", "weapon_bfg", "weapon_shotgun",
                  "weapon_chaingun")


@pytest.mark.maps
def test_terminal_spawns_and_items_from_the_lump(maps_dir):
    spawns, items = read_bsp(maps_dir / "terminal.bsp")
    raw = (maps_dir / "terminal.bsp").read_bytes()
    # counted independently in the raw bytes: one "classname" pair per entity
    assert len(spawns) == raw.count(b'"info_player_deathmatch"') == 8
    assert len(items) == sum(raw.count(f'"{c}"'.encode()) for c in TERMINAL_ITEMS) == 16
    assert {e.classname for e in items} == set(TERMINAL_ITEMS)
    bfg = next(e for e in items if e.classname == "weapon_bfg")
    assert bfg.origin == (1344.0, -1632.0, 32.0) and bfg.pickup == "BFG10K"
    assert spawns[0].origin == (916.0, -48.0, -168.0) and spawns[0].angle == -140.0


@pytest.mark.maps
def test_a_bad_bsp_is_a_map_error_with_the_byte(maps_dir, tmp_path):
    bad = tmp_path / "bad.bsp"
    bad.write_bytes(b"NOPE" + bytes(200))
    with pytest.raises(MapError, match="magic") as exc:
        read_bsp(bad)
    assert exc.value.offset == 0
    cut = tmp_path / "cut.bsp"
    cut.write_bytes((maps_dir / "terminal.bsp").read_bytes()[:400])
    with pytest.raises(MapError, match="outside") as exc:
        read_bsp(cut)
    assert exc.value.offset == 8


def test_from_world_keeps_what_a_deathmatch_server_spawns():
    spawns = pl.DataFrame({"map": ["m", "m", "m", "other"], "entity": [1, 2, 3, 1],
                           "classname": ["info_player_deathmatch", "info_player_start",
                                         "info_player_deathmatch", "info_player_deathmatch"],
                           "x": [1.0, 2.0, None, 4.0], "y": [0.0] * 4, "z": [0.0] * 4,
                           "angle": [90.0, 0.0, 0.0, 0.0]})
    items = pl.DataFrame({"map": ["m"] * 4, "entity": [4, 5, 6, 7],
                          "classname": ["weapon_railgun", "weapon_bfg", "key_blue_key", "item_health"],
                          "x": [10.0, 20.0, 30.0, 40.0], "y": [0.0] * 4, "z": [0.0] * 4,
                          "spawnflags": [0, 0x800 | 1, 0, None]})
    sp, it = from_world(spawns, items, "m")
    assert [(e.classname, e.x, e.angle) for e in sp] == [("info_player_deathmatch", 1.0, 90.0)]
    # the BFG is flagged not-in-deathmatch, a key is no deathmatch pickup, a null flag is none
    assert [(e.pickup, e.x, e.spawnflags) for e in it] == [("Railgun", 10.0, 0), ("Health", 40.0, 0)]


def test_pickup_names_are_the_inventory_table_without_keys():
    assert PICKUP_NAMES["weapon_bfg"] == "BFG10K" and PICKUP_NAMES["item_health_mega"] == "Health"
    assert not any(c.startswith("key_") for c in PICKUP_NAMES) and len(PICKUP_NAMES) == 34
