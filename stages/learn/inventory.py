"""baseq2 item names and the inventory a player holds, from pickups and weapon models.

Quake II announces a pickup through ``STAT_PICKUP_STRING`` (the item's pickup
name from ``CS_ITEMS``), which ingest turns into ``events`` rows of kind
``pickup``. The view weapon model (``CS_MODELS[gunindex]``) tells which weapon is
in the hand even when its pickup was not seen (the Blaster at spawn, a weapon
picked up before the recording started). The inventory of a frame is every
holdable item picked up since the last respawn plus the weapon in the hand;
consumables (health, ammo, armour pieces -- armour is its own state variable)
are not held. Item names stay baseq2's; a mod's own names pass through unchanged.
"""

from __future__ import annotations

import polars as pl

# view model folder (models/weapons/<dir>/tris.md2) -> baseq2 pickup name
WEAPON_MODELS: dict[str, str] = {
    "v_blast": "Blaster",
    "v_shotg": "Shotgun",
    "v_shotg2": "Super Shotgun",
    "v_machn": "Machinegun",
    "v_chain": "Chaingun",
    "v_handgr": "Grenades",
    "v_launch": "Grenade Launcher",
    "v_rocket": "Rocket Launcher",
    "v_hyperb": "HyperBlaster",
    "v_rail": "Railgun",
    "v_bfg": "BFG10K",
}

WEAPONS: tuple[str, ...] = tuple(WEAPON_MODELS.values())

# baseq2 pickups that are used up at once (never "held")
CONSUMABLES: frozenset[str] = frozenset({
    "health", "stimpack", "mega health", "small health", "large health", "health large",
    "shells", "bullets", "cells", "rockets", "slugs",
    "armor shard", "jacket armor", "combat armor", "body armor",
    "ancient head", "adrenaline",
})

HOLDABLE: tuple[str, ...] = WEAPONS + (
    "Quad Damage", "Invulnerability", "Silencer", "Rebreather", "Environment Suit",
    "Power Screen", "Power Shield", "Bandolier", "Ammo Pack",
    "Data CD", "Power Cube", "Pyramid Key", "Data Spinner", "Security Pass",
    "Blue Key", "Red Key", "Commander's Head", "Airstrike Marker",
)

_CANONICAL = {name.lower(): name for name in HOLDABLE}

# baseq2 pickup name -> the entity classes a map spawns it from (g_items.c itemlist;
# the four health classes all give the one item "Health"). The Blaster is never placed.
ITEM_CLASSNAMES: dict[str, tuple[str, ...]] = {
    "Body Armor": ("item_armor_body",), "Combat Armor": ("item_armor_combat",),
    "Jacket Armor": ("item_armor_jacket",), "Armor Shard": ("item_armor_shard",),
    "Power Screen": ("item_power_screen",), "Power Shield": ("item_power_shield",),
    "Shotgun": ("weapon_shotgun",), "Super Shotgun": ("weapon_supershotgun",),
    "Machinegun": ("weapon_machinegun",), "Chaingun": ("weapon_chaingun",),
    "Grenades": ("ammo_grenades",), "Grenade Launcher": ("weapon_grenadelauncher",),
    "Rocket Launcher": ("weapon_rocketlauncher",), "HyperBlaster": ("weapon_hyperblaster",),
    "Railgun": ("weapon_railgun",), "BFG10K": ("weapon_bfg",),
    "Shells": ("ammo_shells",), "Bullets": ("ammo_bullets",), "Cells": ("ammo_cells",),
    "Rockets": ("ammo_rockets",), "Slugs": ("ammo_slugs",),
    "Quad Damage": ("item_quad",), "Invulnerability": ("item_invulnerability",),
    "Silencer": ("item_silencer",), "Rebreather": ("item_breather",),
    "Environment Suit": ("item_enviro",), "Ancient Head": ("item_ancient_head",),
    "Adrenaline": ("item_adrenaline",), "Bandolier": ("item_bandolier",),
    "Ammo Pack": ("item_pack",),
    "Data CD": ("key_data_cd",), "Power Cube": ("key_power_cube",),
    "Pyramid Key": ("key_pyramid",), "Data Spinner": ("key_data_spinner",),
    "Security Pass": ("key_pass",), "Blue Key": ("key_blue_key",), "Red Key": ("key_red_key",),
    "Commander's Head": ("key_commander_head",), "Airstrike Marker": ("key_airstrike_target",),
    "Health": ("item_health", "item_health_small", "item_health_large", "item_health_mega"),
}


# what a consumable does to the situation variables (baseq2 g_items.c): armor pieces add
# to armor up to their cap, health adds health up to 100 (the mega health, picked up under
# the same name "Health", is counted as a large one)
ARMOR_PICKUPS: dict[str, tuple[int, int]] = {
    "Armor Shard": (2, 200), "Jacket Armor": (25, 50), "Combat Armor": (50, 100),
    "Body Armor": (100, 200),
}
HEALTH_PICKUPS: dict[str, tuple[int, int]] = {"Health": (25, 100), "Adrenaline": (1, 100)}


def weapon_item(model: pl.Expr) -> pl.Expr:
    """Item name of a view weapon model path; null for an unknown model.

    >>> pl.select(weapon_item(pl.lit("models/weapons/v_rail/tris.md2"))).item()
    'Railgun'
    """
    folder = model.str.extract(r"weapons/([^/]+)/", 1)
    return folder.replace_strict(WEAPON_MODELS, default=None, return_dtype=pl.String)


def canonical_item(name: pl.Expr) -> pl.Expr:
    """baseq2 spelling of an item name (case-insensitive); other names unchanged."""
    return name.str.to_lowercase().replace_strict(_CANONICAL, default=name, return_dtype=pl.String)


def canonical_name(name: str) -> str:
    """baseq2 spelling of one item name, e.g. for a parameter ('railgun' -> 'Railgun')."""
    return _CANONICAL.get(name.lower(), name)


def is_holdable(name: pl.Expr) -> pl.Expr:
    """True unless the item is a baseq2 consumable."""
    return ~name.str.to_lowercase().is_in(list(CONSUMABLES)) & name.is_not_null() & (name != "")
