"""Which item entity each pickup took: the nearest one of its class to the player.

A pickup event names the item (``Rocket Launcher``), not which of the map's
rocket launchers it was. The player touches the item in the frame the pickup
shows, so the player's origin then lies within a few dozen units of it (the
player's box is 32 x 32 x 56, an item's 30 x 30 x 30). The match is the
nearest item entity whose class gives that item (``learn.inventory.ITEM_CLASSNAMES``),
kept only within ``radius`` qu: farther means the item was not one the map
placed (a weapon a dead player dropped, a mod's item), and ``entity`` is null.
"""

from __future__ import annotations

import polars as pl
import pyarrow as pa

from schemas import world as schema
from stages.learn.inventory import ITEM_CLASSNAMES

RADIUS_QU = 128.0


def match_pickups(events: pa.Table, frames: pa.Table, demos: pa.Table, items: pa.Table,
                  maps: list[str], radius: float = RADIUS_QU) -> pa.Table:
    """One row per pickup event on a map in ``maps`` (the maps read), matched to ``items``.

    ``events`` needs demo_id, kind, client, frame, item; ``frames`` demo_id,
    client, frame, valid, origin_*; ``demos`` demo_id, map.
    """
    ev = (pl.from_arrow(events).filter(pl.col("kind") == "pickup")
            .select("demo_id", "client", "frame", "item")
            .join(pl.from_arrow(demos).select("demo_id", "map"), on="demo_id", how="inner")
            .filter(pl.col("map").is_in(maps))
            .with_row_index("_pickup"))
    if ev.is_empty():
        return schema.PICKUPS.empty_table()
    pos = (pl.from_arrow(frames).filter(pl.col("valid").fill_null(False))
             .select("demo_id", "client", "frame", "origin_x", "origin_y", "origin_z")
             .join(ev.select("demo_id", "client").unique(), on=["demo_id", "client"], how="semi")
             .sort("frame"))
    ev = ev.sort("frame").join_asof(pos, on="frame", by=["demo_id", "client"], strategy="nearest",
                                    check_sortedness=False)  # both sorted by frame above
    classes = pl.DataFrame({"item": list(ITEM_CLASSNAMES),
                            "classname": [list(v) for v in ITEM_CLASSNAMES.values()]}
                           ).explode("classname")
    cand = (ev.join(classes, on="item", how="inner")
              .join(pl.from_arrow(items).select("map", "entity", "classname", "x", "y", "z"),
                    on=["map", "classname"], how="inner")
              .with_columns(distance=((pl.col("x") - pl.col("origin_x")) ** 2
                                      + (pl.col("y") - pl.col("origin_y")) ** 2
                                      + (pl.col("z") - pl.col("origin_z")) ** 2).sqrt())
              .drop_nulls("distance")
              .sort("_pickup", "distance", "entity")
              .unique("_pickup", keep="first"))
    near = pl.col("distance") <= radius
    out = (ev.join(cand.select("_pickup", "entity", "classname", "x", "y", "z", "distance"),
                   on="_pickup", how="left")
             .with_columns([pl.when(near).then(pl.col(c)).alias(c)
                            for c in ("entity", "classname", "x", "y", "z")])
             .sort("_pickup"))
    return out.select(schema.PICKUPS.names).to_arrow().cast(schema.PICKUPS)
