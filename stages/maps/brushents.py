"""Brush entities as the game spawns them: which submodels are solid, which doors open on touch,
and where teleporters lead.

A map's doors, walls and buttons are BSP submodels (the models lump), named by their entity's
``"model" "*N"`` and placed at its ``origin``. The world's collision knows nothing of them;
the server clips each move against them too. Which are solid at spawn follows the game's
spawn functions (``g_func.c``, ``g_misc.c``; read in yquake2, not copied):

* ``func_wall``: solid unless it is a TRIGGER_SPAWN wall (spawnflags 1-3) without START_ON (4);
* ``func_door``, ``func_door_rotating``: closed and solid; one with neither a ``targetname``
  nor ``health`` spawns a trigger around itself and opens when a player touches it
  (Think_SpawnDoorTrigger): a **touch door**, left out of the collision and crossed by edges
  of kind ``door``; START_OPEN (1) doors are open (left out);
* ``func_plat``: solid, lowered by its ``height`` (else its own height less ``lip``, 8) when it
  has no ``targetname`` (it waits at the bottom);
* ``func_button``, ``func_rotating``, ``func_train``, ``func_conveyor``, ``func_door_secret``:
  solid where they spawn; ``func_explosive`` and ``func_object`` unless TRIGGER_SPAWN (1);
* ``trigger_*`` never; entities with the NOT_DEATHMATCH spawnflag (0x800) are not spawned.

Every ``info_player_deathmatch`` (in deathmatch), ``misc_teleporter_dest`` and
``misc_teleporter`` stands on a pad, a solid box (-32,-32,-24)..(32,32,-16) about its origin
(SP_misc_teleporter_dest, SOLID_BBOX): a step onto it, or a wall where it floats higher.
``misc_teleporter`` (a point entity) sends a player touching the box (-8,-8,8)..(8,8,24)
around its origin to the ``misc_teleporter_dest`` its ``target`` names, 10 qu above the
destination's origin (teleporter_touch).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .bsp import Bsp, Entity, value, vector
from .collision import Hull, load_hull, with_boxes, with_models
from .formats import SPAWNFLAG_NOT_DEATHMATCH, Lump

ALWAYS_SOLID = ("func_button", "func_rotating", "func_train", "func_conveyor", "func_door_secret")
TRIGGER_SPAWNED = ("func_explosive", "func_object")  # spawnflag 1: absent until triggered
DOORS = ("func_door", "func_door_rotating")
DOOR_START_OPEN = 1
WALL_TRIGGER_SPAWN, WALL_START_ON = 7, 4  # TRIGGER_SPAWN | TOGGLE | START_ON; START_ON
PLAT_LIP = 8.0
TELEPORT_UP_QU = 10.0
TELEPORTER_MINS, TELEPORTER_MAXS = np.array([-8.0, -8.0, 8.0]), np.array([8.0, 8.0, 24.0])
PAD_MINS, PAD_MAXS = np.array([-32.0, -32.0, -24.0]), np.array([32.0, 32.0, -16.0])
PADDED = ("info_player_deathmatch", "misc_teleporter_dest", "misc_teleporter")


@dataclass(frozen=True)
class BrushEntities:
    """Submodels by role, each with its spawn origin; ``*_lo``/``*_hi`` are world bounds."""

    solid: np.ndarray        # (k,) model indices solid at spawn
    solid_origin: np.ndarray  # (k, 3)
    door_lo: np.ndarray      # (d, 3) touch doors' bounds
    door_hi: np.ndarray
    teleport_from: np.ndarray  # (t, 3) teleporter origins
    teleport_to: np.ndarray    # (t, 3) where a player comes out (the destination + 10 qu)
    pad_lo: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (p, 3) the pads
    pad_hi: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


def _flags(ent: Entity) -> int:
    try:
        return int(float(value(ent, "spawnflags", "0")))
    except ValueError:
        return 0


def _model(ent: Entity, n_models: int) -> int | None:
    ref = value(ent, "model") or ""
    if not ref.startswith("*") or not ref[1:].isdigit():
        return None
    n = int(ref[1:])
    return n if 0 < n < n_models else None


def _number(ent: Entity, key: str) -> float:
    try:
        return float(value(ent, key, "0"))
    except ValueError:
        return 0.0


def role(ent: Entity) -> str | None:
    """``"solid"``, ``"door"`` (opens on touch) or None (not solid at spawn) for a brush
    entity, as its spawn function leaves it."""
    cls = value(ent, "classname") or ""
    flags = _flags(ent)
    if flags & SPAWNFLAG_NOT_DEATHMATCH or cls.startswith("trigger_"):
        return None
    if cls == "func_wall":
        return "solid" if flags & WALL_TRIGGER_SPAWN == 0 or flags & WALL_START_ON else None
    if cls in DOORS:
        if flags & DOOR_START_OPEN:
            return None
        touch = value(ent, "targetname") is None and _number(ent, "health") <= 0
        return "door" if touch else "solid"
    if cls == "func_plat" or cls in ALWAYS_SOLID:
        return "solid"
    if cls in TRIGGER_SPAWNED:
        return None if flags & 1 else "solid"
    return None


def brush_entities(bsp: Bsp, entities: list[Entity]) -> BrushEntities:
    """Every brush entity's role at spawn, and the teleporters (see the module docstring)."""
    models = bsp.records(Lump.MODELS)
    solid, origin, door_lo, door_hi = [], [], [], []
    for ent in entities:
        n = _model(ent, len(models))
        what = role(ent) if n is not None else None
        if what is None:
            continue
        org = np.array(vector(value(ent, "origin")) or (0.0, 0.0, 0.0))
        if value(ent, "classname") == "func_plat" and value(ent, "targetname") is None:
            height = _number(ent, "height") or (float(models["maxs"][n][2] - models["mins"][n][2])
                                                - (_number(ent, "lip") or PLAT_LIP))
            org = org - [0.0, 0.0, height]
        if what == "solid":
            solid.append(n)
            origin.append(org)
        else:
            door_lo.append(models["mins"][n] + org)
            door_hi.append(models["maxs"][n] + org)
    dests = {value(e, "targetname"): vector(value(e, "origin")) for e in entities
             if value(e, "classname") == "misc_teleporter_dest" and value(e, "targetname")}
    tfrom, tto = [], []
    for ent in entities:
        if value(ent, "classname") != "misc_teleporter" or _flags(ent) & SPAWNFLAG_NOT_DEATHMATCH:
            continue
        src, dst = vector(value(ent, "origin")), dests.get(value(ent, "target"))
        if src is not None and dst is not None:
            tfrom.append(src)
            tto.append((dst[0], dst[1], dst[2] + TELEPORT_UP_QU))
    pads = [vector(value(e, "origin")) for e in entities
            if value(e, "classname") in PADDED and not _flags(e) & SPAWNFLAG_NOT_DEATHMATCH]
    pads = np.asarray([p for p in pads if p is not None], np.float64).reshape(-1, 3)
    v3 = lambda rows: np.asarray(rows, np.float64).reshape(-1, 3)  # noqa: E731
    return BrushEntities(np.asarray(solid, np.int64), v3(origin), v3(door_lo), v3(door_hi),
                         v3(tfrom), v3(tto), pads + PAD_MINS, pads + PAD_MAXS)


def nav_hull(bsp: Bsp, entities: list[Entity]) -> tuple[Hull, BrushEntities]:
    """The world's hull with the brush entities and pads solid at spawn, and those entities."""
    ents = brush_entities(bsp, entities)
    hull = with_models(load_hull(bsp), bsp, ents.solid, ents.solid_origin)
    return with_boxes(hull, ents.pad_lo, ents.pad_hi), ents
