"""Items, weapons and configstrings of the synthetic corpus (baseq2 names and rules).

Item names follow baseq2's ``itemlist`` order (``CS_ITEMS + i``), so a pickup
decodes to the same names as in real baseq2 demos. Rules are baseq2's, slightly
simplified: armor protection 30/60/80 %, health 25 (mega 100), respawn after
20 s (armor) or 30 s, weapons give ammo, obituaries in ``ClientObituary``
wording.
"""

from __future__ import annotations

from dataclasses import dataclass

from stages.demo.protocol import (
    CS_AIRACCEL,
    CS_CDTRACK,
    CS_IMAGES,
    CS_ITEMS,
    CS_LIGHTS,
    CS_MAPCHECKSUM,
    CS_MAXCLIENTS,
    CS_MODELS,
    CS_NAME,
    CS_PLAYERSKINS,
    CS_SKY,
    CS_SKYAXIS,
    CS_SKYROTATE,
    CS_SOUNDS,
    CS_STATUSBAR,
)

from .level import MAP_NAME, MAP_TITLE

MAXCLIENTS = 8

#: baseq2 itemlist pickup names, index = position (0 is the null item)
ITEM_NAMES: tuple[str, ...] = (
    "", "Body Armor", "Combat Armor", "Jacket Armor", "Armor Shard", "Power Screen",
    "Power Shield", "Blaster", "Shotgun", "Super Shotgun", "Machinegun", "Chaingun", "Grenades",
    "Grenade Launcher", "Rocket Launcher", "HyperBlaster", "Railgun", "BFG10K", "Shells",
    "Bullets", "Cells", "Rockets", "Slugs", "Quad Damage", "Invulnerability", "Silencer",
    "Rebreather", "Environment Suit", "Ancient Head", "Adrenaline", "Bandolier", "Ammo Pack",
    "Data CD", "Power Cube", "Pyramid Key", "Data Spinner", "Security Pass", "Blue Key",
    "Red Key", "Commander's Head", "Airstrike Marker", "Health",
)
ITEM_INDEX = {name: i for i, name in enumerate(ITEM_NAMES) if name}

MODELS: tuple[str, ...] = (  # CS_MODELS + 2 onwards (CS_MODELS + 1 is the map)
    "models/weapons/v_blast/tris.md2", "models/weapons/v_shotg2/tris.md2",
    "models/weapons/v_rocket/tris.md2", "models/weapons/v_rail/tris.md2",
    "models/weapons/g_rail/tris.md2", "models/weapons/g_rocket/tris.md2",
    "models/weapons/g_shotg2/tris.md2", "models/items/ammo/slugs/medium/tris.md2",
    "models/items/ammo/rockets/medium/tris.md2", "models/items/ammo/shells/medium/tris.md2",
    "models/items/armor/combat/tris.md2", "models/items/armor/jacket/tris.md2",
    "models/items/armor/body/tris.md2", "models/items/armor/shard/tris.md2",
    "models/items/healing/medium/tris.md2", "models/items/mega_h/tris.md2",
    "players/male/tris.md2", "#w_blaster.md2", "#w_sshotgun.md2", "#w_rlauncher.md2",
    "#w_railgun.md2",
)
SOUNDS: tuple[str, ...] = (  # CS_SOUNDS + 1 onwards
    "items/pkup.wav", "items/n_health.wav", "items/m_health.wav", "misc/ar1_pkup.wav",
    "misc/ar2_pkup.wav", "misc/w_pkup.wav", "items/respawn1.wav", "player/male/pain50_1.wav",
    "player/male/death1.wav", "weapons/railgf1a.wav", "weapons/rocklf1a.wav",
    "weapons/sshotf1b.wav", "weapons/blastf1a.wav",
)
IMAGES: tuple[str, ...] = (  # CS_IMAGES + 1 onwards
    "i_health", "i_jacketarmor", "i_combatarmor", "i_bodyarmor", "a_shells", "a_rockets",
    "a_slugs", "w_blaster", "w_sshotgun", "w_rlauncher", "w_railgun", "p_megahealth",
)


def model_index(name: str) -> int:
    return MODELS.index(name) + 2


def sound_index(name: str) -> int:
    return SOUNDS.index(name) + 1


def image_index(name: str) -> int:
    return IMAGES.index(name) + 1


@dataclass(frozen=True)
class Weapon:
    item: str
    view_model: str
    icon: str
    ammo: str | None  # ammo item name; None: infinite (blaster)
    damage: int
    refire: int  # frames between shots
    accuracy: float  # hit probability at point blank
    flash: int  # MZ_* muzzle flash number
    sound: str
    obituary: tuple[str, str]  # ClientObituary message, message2
    means: str
    rank: int  # auto-switch preference


WEAPONS: dict[str, Weapon] = {w.item: w for w in (
    Weapon("Blaster", "models/weapons/v_blast/tris.md2", "w_blaster", None, 15, 5, 0.45, 0,
           "weapons/blastf1a.wav", ("was blasted by", ""), "blaster", 0),
    Weapon("Super Shotgun", "models/weapons/v_shotg2/tris.md2", "w_sshotgun", "Shells", 60, 10,
           0.7, 13, "weapons/sshotf1b.wav", ("was blown away by", "'s super shotgun"),
           "super shotgun", 1),
    Weapon("Rocket Launcher", "models/weapons/v_rocket/tris.md2", "w_rlauncher", "Rockets", 100,
           8, 0.45, 7, "weapons/rocklf1a.wav", ("ate", "'s rocket"), "rocket", 2),
    Weapon("Railgun", "models/weapons/v_rail/tris.md2", "w_railgun", "Slugs", 100, 15, 0.5, 6,
           "weapons/railgf1a.wav", ("was railed by", ""), "railgun", 3),
)}


@dataclass(frozen=True)
class ItemKind:
    """How an item on the map behaves when picked up (``spot``: the ItemSpot name)."""

    spot: str
    item: str  # ITEM_NAMES entry shown in the pickup string
    kind: str  # health | armor | shard | weapon | ammo
    model: str
    icon: str
    sound: str
    amount: int
    limit: int  # health/armor/ammo cap the pickup fills to
    protection: float = 0.0  # armor only
    respawn: int = 300  # frames


ITEM_KINDS: dict[str, ItemKind] = {k.spot: k for k in (
    ItemKind("Health", "Health", "health", "models/items/healing/medium/tris.md2", "i_health",
             "items/n_health.wav", 25, 100),
    ItemKind("Mega Health", "Health", "health", "models/items/mega_h/tris.md2", "p_megahealth",
             "items/m_health.wav", 100, 200, respawn=200),
    ItemKind("Jacket Armor", "Jacket Armor", "armor", "models/items/armor/jacket/tris.md2", "i_jacketarmor",
             "misc/ar1_pkup.wav", 25, 50, 0.3, 200),
    ItemKind("Combat Armor", "Combat Armor", "armor", "models/items/armor/combat/tris.md2", "i_combatarmor",
             "misc/ar1_pkup.wav", 50, 100, 0.6, 200),
    ItemKind("Body Armor", "Body Armor", "armor", "models/items/armor/body/tris.md2", "i_bodyarmor",
             "misc/ar1_pkup.wav", 100, 200, 0.8, 200),
    ItemKind("Armor Shard", "Armor Shard", "shard", "models/items/armor/shard/tris.md2", "i_jacketarmor",
             "misc/ar2_pkup.wav", 2, 200, respawn=200),
    ItemKind("Super Shotgun", "Super Shotgun", "weapon", "models/weapons/g_shotg2/tris.md2", "w_sshotgun",
             "misc/w_pkup.wav", 10, 100),
    ItemKind("Rocket Launcher", "Rocket Launcher", "weapon", "models/weapons/g_rocket/tris.md2", "w_rlauncher",
             "misc/w_pkup.wav", 5, 50),
    ItemKind("Railgun", "Railgun", "weapon", "models/weapons/g_rail/tris.md2", "w_railgun",
             "misc/w_pkup.wav", 5, 50),
    ItemKind("Shells", "Shells", "ammo", "models/items/ammo/shells/medium/tris.md2", "a_shells",
             "items/pkup.wav", 10, 100),
    ItemKind("Rockets", "Rockets", "ammo", "models/items/ammo/rockets/medium/tris.md2", "a_rockets",
             "items/pkup.wav", 5, 50),
    ItemKind("Slugs", "Slugs", "ammo", "models/items/ammo/slugs/medium/tris.md2", "a_slugs",
             "items/pkup.wav", 10, 50),
)}

#: ammo item a weapon pickup fills
WEAPON_AMMO = {w.item: w.ammo for w in WEAPONS.values() if w.ammo}

NAMES: tuple[str, ...] = ("Ana", "Boris", "Cleo", "Dax", "Eli", "Fenn", "Gus", "Hale")
SKINS: tuple[str, ...] = ("male/grunt", "male/viper", "female/athena", "male/cypher",
                          "female/jezebel", "male/razor", "cyborg/oni911", "female/venus")


def configstrings(names: list[str], skins: list[str]) -> dict[int, str]:
    """The configstrings a baseq2 server would send for ``synth1`` with these players."""
    cs = {
        CS_NAME: MAP_TITLE,
        CS_CDTRACK: "0",
        CS_SKY: "unit1_",
        CS_SKYAXIS: "0.000000 0.000000 0.000000",
        CS_SKYROTATE: "0.000000",
        CS_STATUSBAR: "yb -24 xv 0 hnum xv 50 pic 0 if 2 xv 100 anum xv 150 pic 2 endif ",
        CS_AIRACCEL: "0",
        CS_MAXCLIENTS: str(MAXCLIENTS),
        CS_MAPCHECKSUM: "1794325601",
        CS_MODELS + 1: f"maps/{MAP_NAME}.bsp",
        CS_LIGHTS + 0: "m",
    }
    cs.update({CS_MODELS + 2 + i: m for i, m in enumerate(MODELS)})
    cs.update({CS_SOUNDS + 1 + i: s for i, s in enumerate(SOUNDS)})
    cs.update({CS_IMAGES + 1 + i: s for i, s in enumerate(IMAGES)})
    cs.update({CS_ITEMS + i: n for i, n in enumerate(ITEM_NAMES) if n})
    cs.update({CS_PLAYERSKINS + i: f"{n}\\{s}" for i, (n, s) in enumerate(zip(names, skins))})
    return cs
