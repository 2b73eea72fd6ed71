"""Where a map's rows come from for a fold or a fit: its assignments, states and actions
(table handles), its pickups and task lines (ingest ``events``) and its world tables.

Shared by the evaluate, model and arena stages, so no stage module imports another.
"""

from __future__ import annotations

import polars as pl

from stages.maps.formats import SPAWNFLAG_NOT_DEATHMATCH

from . import fold as F
from . import paper


def world_tables(ctx) -> dict[str, dict[str, pl.DataFrame]]:
    """The world tables of every map whose file was read (status ok or partial)."""
    if not ctx.has("world", "maps"):
        return {}
    maps = pl.from_arrow(ctx.table("world", "maps", ["map", "status"]))
    known = maps.filter(pl.col("status").is_in(["ok", "partial"]))["map"].to_list()
    tables = {t: pl.from_arrow(ctx.table("world", t)) for t in ("spawns", "items", "pickups")}
    items = tables["items"].filter((pl.col("spawnflags").fill_null(0) & SPAWNFLAG_NOT_DEATHMATCH) == 0)
    return {m: {"spawns": tables["spawns"].filter(pl.col("map") == m),
                "items": items.filter(pl.col("map") == m),
                "pickups": tables["pickups"].filter(pl.col("map") == m)} for m in known}


def map_sources(ctx, demos: dict[str, set[str]], folds: dict[str, int]) -> dict[str, F.MapSource]:
    """Each map's source (where its rows are, its pickups, world tables and task lines) for
    its ``demos``, to be cut into ``folds[map]`` folds; the arena's paper protocol reads
    its maps' sources here too."""
    events = pl.from_arrow(ctx.table("ingest", "events",
                                     ["demo_id", "client", "frame", "kind", "item", "text"]))
    pickups = events.filter(pl.col("kind") == "pickup").select(*F.KEY, "item")
    lines = paper.announced(events)
    del events
    world = world_tables(ctx)
    refs = [ctx.ref("cluster", "assignments"), ctx.ref("extract", "states"),
            ctx.ref("extract", "actions")]
    return {m: F.MapSource(m, *refs, pickups.filter(pl.col("demo_id").is_in(sorted(ids))),
                           world.get(m), folds[m],
                           lines.filter(pl.col("demo_id").is_in(sorted(ids))))
            for m, ids in sorted(demos.items())}
