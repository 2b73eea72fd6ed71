"""``world``: the maps the demos ran on, read from BSP files (loose or in ``.pak``s).

Input: ingest's ``demos.map`` names and the run's map files (``--maps DIR``,
repeatable; ``make all MAPS=DIR``; ``[inputs] maps`` in ``params.toml``): every
``*.bsp`` and ``*.pak`` under those folders, whose content hashes are part of
this stage's key, so adding a pak reruns ``world`` and nothing upstream. Point
it at a ``baseq2/`` folder and it finds ``maps/<name>.bsp`` inside
``pak0.pak``; the search order is in :mod:`stages.maps.find`.

Tables (``schemas/world.py``): ``maps`` (one row per map a demo names, found or
``missing``), ``spawns`` (every ``info_player_*``), ``items`` (every
``weapon_*``, ``ammo_*``, ``item_*``, ``key_*``), ``entities`` (all key/values,
long form), ``meshes`` (one row per map with the ``.npz`` of its visible
triangles, see :mod:`stages.maps.mesh`), ``pickups`` (each pickup event matched
to the item entity it took, :mod:`stages.maps.pickups`) and ``errors`` (file,
byte offset, message). A missing map is a note in the summary; a bad file an
errors row, and the run goes on. Without map files every table is empty.

Cost: linear in the bytes of the map files the demos name (and in the pickup
events matched); it does not grow with the frames. The navigation graph costs
5-25 s a map (box traces over its floor area; ``navigation = false`` skips it).
"""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl
import pyarrow as pa

from pipeline.stage import Stage
from schemas.world import TABLES
from stages.maps.pickups import RADIUS_QU, match_pickups
from stages.maps.tables import MESH_DIR, build_world

INPUTS = {"maps": ("*.bsp", "*.pak")}


@dataclass(frozen=True)
class Params:
    """``brush_entities``: draw doors, buttons and other drawn brush entities at their
    start position (``trigger_*`` never). ``pickup_radius_qu``: farthest a pickup may
    lie from the item entity it is matched to (128: touching is within ~60). ``navigation``:
    build each map's navigation graph (the ``nav_*`` tables; empty when off)."""

    brush_entities: bool = True
    pickup_radius_qu: float = RADIUS_QU
    navigation: bool = True

    def __post_init__(self) -> None:
        if self.pickup_radius_qu <= 0:
            raise ValueError("pickup_radius_qu must be > 0")


def pickups(ctx, items: pa.Table, maps: list[str], radius: float) -> pa.Table:
    """Pickup events of the demos on ``maps``, matched; frames read only for those demos."""
    demos = ctx.table("ingest", "demos", columns=["demo_id", "map"])
    ids = pl.from_arrow(demos).filter(pl.col("map").is_in(maps))["demo_id"].to_list()
    if not ids or not items.num_rows:
        return TABLES["pickups"].empty_table()
    on_maps = pl.col("demo_id").is_in(ids)
    events = (ctx.scan("ingest", "events").filter(on_maps & (pl.col("kind") == "pickup"))
              .select("demo_id", "client", "frame", "kind", "item").collect())
    frames = (ctx.scan("ingest", "frames").filter(on_maps)
              .select("demo_id", "client", "frame", "valid", "origin_x", "origin_y", "origin_z")
              .join(events.lazy().select("demo_id", "client").unique(), on=["demo_id", "client"],
                    how="semi")
              .collect())
    return match_pickups(events.to_arrow(), frames.to_arrow(), demos, items, maps, radius)


def run(ctx, params: Params) -> dict[str, pa.Table]:
    files = ctx.inputs("maps")
    demos = ctx.table("ingest", "demos", columns=["map"])
    names = pl.from_arrow(demos)["map"].drop_nulls().unique().sort().to_list()
    if not files:  # no --maps: nothing to read, nothing to say
        return {name: schema.empty_table() for name, schema in TABLES.items()}
    world = build_world(names, [f.path for f in files], params.brush_entities,
                        params.navigation)
    for relpath, data in world.files.items():
        ctx.write_file(relpath, data)
    for note in world.notes:
        ctx.warn(note)
    read = [r["map"] for r in world.tables["maps"].to_pylist() if r["status"] in ("ok", "partial")]
    world.tables["pickups"] = pickups(ctx, world.tables["items"], read, params.pickup_radius_qu)
    return world.tables


STAGE = Stage(
    name="world",
    version="5",  # 5: swim edges out of water (maps/navswim.py)
    params=Params,
    outputs=TABLES,
    upstream=("ingest",),
    run=run,
    inputs=INPUTS,
    files={"meshes": f"{MESH_DIR}/*.npz"},
    doc=__doc__.splitlines()[0],
)
