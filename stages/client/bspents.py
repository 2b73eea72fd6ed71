"""Spawn points and items of a Quake II map, from the entity lump of its ``.bsp``.

A stopgap for the arena until the ``world`` stage (branch ``maps``) gives the
``spawns`` and ``items`` tables: only lump 0 is read (IBSP version 38: magic,
version, then 19 ``{i32 offset, i32 length}`` lumps; lump 0 is text, one
``{ "key" "value" ... }`` block per entity). Bad input is a :class:`BspError`
naming the file and the byte offset.

``PICKUP_NAMES`` maps baseq2 item class names to the pickup names a server
puts in ``CS_ITEMS`` (game/g_items.c ``itemlist``): what a pickup event says.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from pathlib import Path

BSP_MAGIC = b"IBSP"
BSP_VERSION = 38
LUMP_ENTITIES = 0
HEADER_LUMPS = 19
MAX_ENTITY_LUMP = 4 << 20

PICKUP_NAMES: dict[str, str] = {
    "item_armor_body": "Body Armor", "item_armor_combat": "Combat Armor",
    "item_armor_jacket": "Jacket Armor", "item_armor_shard": "Armor Shard",
    "item_power_screen": "Power Screen", "item_power_shield": "Power Shield",
    "weapon_shotgun": "Shotgun", "weapon_supershotgun": "Super Shotgun",
    "weapon_machinegun": "Machinegun", "weapon_chaingun": "Chaingun",
    "ammo_grenades": "Grenades", "weapon_grenadelauncher": "Grenade Launcher",
    "weapon_rocketlauncher": "Rocket Launcher", "weapon_hyperblaster": "HyperBlaster",
    "weapon_railgun": "Railgun", "weapon_bfg": "BFG10K",
    "ammo_shells": "Shells", "ammo_bullets": "Bullets", "ammo_cells": "Cells",
    "ammo_rockets": "Rockets", "ammo_slugs": "Slugs",
    "item_quad": "Quad Damage", "item_invulnerability": "Invulnerability",
    "item_silencer": "Silencer", "item_breather": "Rebreather", "item_enviro": "Environment Suit",
    "item_ancient_head": "Ancient Head", "item_adrenaline": "Adrenaline",
    "item_bandolier": "Bandolier", "item_pack": "Ammo Pack",
    "item_health": "Health", "item_health_small": "Health", "item_health_large": "Health",
    "item_health_mega": "Health",
}
SPAWN_CLASSES = ("info_player_deathmatch",)

_PAIR = re.compile(r'"([^"]*)"\s*"([^"]*)"')
_BLOCK = re.compile(r"\{([^{}]*)\}")


class BspError(Exception):
    def __init__(self, path: str, offset: int, message: str) -> None:
        super().__init__(f"{path}: {message} (at byte {offset})")


@dataclass(frozen=True)
class MapEntity:
    classname: str
    x: float
    y: float
    z: float
    angle: float
    spawnflags: int

    @property
    def origin(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.z)

    @property
    def pickup(self) -> str | None:
        return PICKUP_NAMES.get(self.classname)


def entity_lump(data: bytes, path: str = "") -> str:
    """The entity lump's text (latin-1)."""
    if len(data) < 8 + 8 * HEADER_LUMPS:
        raise BspError(path, len(data), "file too short for a BSP header")
    if data[:4] != BSP_MAGIC:
        raise BspError(path, 0, f"magic {data[:4]!r} is not {BSP_MAGIC!r}")
    version = struct.unpack_from("<i", data, 4)[0]
    if version != BSP_VERSION:
        raise BspError(path, 4, f"BSP version {version}, a Quake II map is {BSP_VERSION}")
    ofs, length = struct.unpack_from("<ii", data, 8 + 8 * LUMP_ENTITIES)
    if ofs < 0 or length < 0 or length > MAX_ENTITY_LUMP or ofs + length > len(data):
        raise BspError(path, 8, f"entity lump ({ofs}, {length}) outside the file of {len(data)} bytes")
    return data[ofs:ofs + length].split(b"\0", 1)[0].decode("latin-1")


def _number(value: str, default: float = 0.0) -> float:
    try:
        return float(value)
    except ValueError:
        return default


def map_entities(bsp: str | Path) -> list[MapEntity]:
    """Every entity with an origin, in lump order."""
    path = str(bsp)
    try:
        data = Path(bsp).read_bytes()
    except OSError as exc:
        raise BspError(path, 0, f"cannot read: {exc.strerror or exc}") from None
    out = []
    for block in _BLOCK.findall(entity_lump(data, path)):
        kv = dict(_PAIR.findall(block))
        xyz = kv.get("origin", "").split()
        if len(xyz) != 3 or "classname" not in kv:
            continue
        x, y, z = (_number(v) for v in xyz)
        out.append(MapEntity(kv["classname"], x, y, z, _number(kv.get("angle", "0")),
                             int(_number(kv.get("spawnflags", "0")))))
    return out


def spawn_points(ents: list[MapEntity]) -> list[MapEntity]:
    return [e for e in ents if e.classname in SPAWN_CLASSES]


def items(ents: list[MapEntity]) -> list[MapEntity]:
    """Items a deathmatch server spawns (not flagged 'not in deathmatch', spawnflags 0x800)."""
    return [e for e in ents if e.classname in PICKUP_NAMES and not e.spawnflags & 0x800]
