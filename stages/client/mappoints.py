"""The spawn points and items a bot plays with, from the ``world`` stage's tables.

The entity lump is read by ``stages.maps`` alone (the ``world`` stage's
readers): :func:`from_world` takes its ``spawns`` and ``items`` tables (what
the arena has), :func:`read_bsp` reads one ``.bsp`` file through the same
readers (a map outside any warehouse, as the live tests play). Both keep what a deathmatch
server spawns: ``info_player_deathmatch`` points and the pickups not flagged
``SPAWNFLAG_NOT_DEATHMATCH``.

``PICKUP_NAMES`` maps baseq2 item class names to the pickup names a server
puts in ``CS_ITEMS`` (what a pickup event says): ``learn.inventory``'s
table read the other way, without the keys (a deathmatch task never asks for one).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import polars as pl

from ..learn.inventory import ITEM_CLASSNAMES
from ..maps.bsp import open_bsp, parse_entities
from ..maps.errors import MapError
from ..maps.formats import SPAWNFLAG_NOT_DEATHMATCH
from ..maps.tables import entity_tables

PICKUP_NAMES: dict[str, str] = {c: name for name, classes in ITEM_CLASSNAMES.items()
                                for c in classes if not c.startswith("key_")}
SPAWN_CLASS = "info_player_deathmatch"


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


def _entities(rows: pl.DataFrame, defaults: dict) -> list[MapEntity]:
    rows = rows.drop_nulls(["x", "y", "z"])  # an entity without an origin is nowhere to go
    return [MapEntity(r["classname"], float(r["x"]), float(r["y"]), float(r["z"]),
                      float(r.get("angle", defaults.get("angle", 0.0)) or 0.0),
                      int(r.get("spawnflags", defaults.get("spawnflags", 0)) or 0))
            for r in rows.to_dicts()]


def from_world(spawns: pl.DataFrame, items: pl.DataFrame,
               map_name: str) -> tuple[list[MapEntity], list[MapEntity]]:
    """Deathmatch spawns and the items a deathmatch server spawns on ``map_name``, in lump
    order, from the world stage's ``spawns`` and ``items`` tables."""
    sp = spawns.filter((pl.col("map") == map_name) & (pl.col("classname") == SPAWN_CLASS))
    it = items.filter((pl.col("map") == map_name)
                      & ((pl.col("spawnflags").fill_null(0) & SPAWNFLAG_NOT_DEATHMATCH) == 0))
    return (_entities(sp, {"spawnflags": 0}),
            [e for e in _entities(it, {"angle": 0.0}) if e.pickup is not None])


def read_bsp(path: str | Path) -> tuple[list[MapEntity], list[MapEntity]]:
    """:func:`from_world` of one ``.bsp`` file; a :class:`MapError` (file and byte) if its
    header or entity lump is bad."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MapError(str(path), 0, f"cannot read: {exc.strerror or exc}") from None
    entities, fault = parse_entities(open_bsp(data, str(path)))
    if fault is not None:
        raise fault
    t = entity_tables(path.stem, entities)
    return from_world(pl.from_arrow(t["spawns"]), pl.from_arrow(t["items"]), path.stem)
