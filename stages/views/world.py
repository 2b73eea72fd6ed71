"""world recording: each map's level, its spawn points and its items, a tab per map.

* ``/world/<map>/level``: the visible faces as a ``Mesh3D`` (at most
  ``max_triangles``, smallest dropped first), coloured by normal
  (:mod:`stages.views.worldmesh`);
* ``/world/<map>/spawns``: every ``info_player_*`` as a labelled green point,
  with ``/world/<map>/spawns/facing`` an arrow the way the player faces;
* ``/world/<map>/items/<kind>``: weapons (red), ammo (yellow), other items
  (cyan), keys (magenta), labelled with their class name;
* ``/docs/world/<map>``: where the map came from, what it holds, what was
  left out of the mesh; ``/docs/world/summary``: every map the demos named,
  found or not, and every error with its file and byte offset.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import recording as R

from . import path, tables, xyz
from .worldmesh import MAX_TRIANGLES, world_mesh

MAX_MAPS = 12
ARROW_QU = 48.0
SPAWN_COLOR = (60, 220, 90)
ITEM_KINDS = {"weapon": ("weapon_", (235, 70, 60)), "ammo": ("ammo_", (250, 205, 50)),
              "item": ("item_", (70, 210, 230)), "key": ("key_", (220, 90, 220))}


def _label(classname: str, prefix: str) -> str:
    return classname[len(prefix):] if classname.startswith(prefix) else classname


def _log_points(rec: R.Recording, m: str, spawns: pl.DataFrame, items: pl.DataFrame) -> None:
    if spawns.height:
        pos = xyz(spawns.to_arrow())
        rec.static_points(path("world", m, "spawns"), pos, colors=[SPAWN_COLOR], radii=R.ui_radius(6),
                          labels=[_label(c, "info_player_") for c in spawns["classname"]],
                          show_labels=True)
        yaw = np.radians(spawns["angle"].fill_null(0).to_numpy().astype(np.float64))
        vec = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1) * ARROW_QU
        rec.static_arrows(path("world", m, "spawns", "facing"), pos, vec, colors=[SPAWN_COLOR])
    for kind, (prefix, color) in ITEM_KINDS.items():
        sub = items.filter(pl.col("classname").str.starts_with(prefix))
        if sub.height:
            rec.static_points(path("world", m, "items", kind), xyz(sub.to_arrow()), colors=[color],
                              radii=R.ui_radius(4), labels=[_label(c, prefix) for c in sub["classname"]],
                              show_labels=True)


def map_doc(row: dict, mesh: dict | None, spawns: pl.DataFrame, items: pl.DataFrame) -> str:
    """Markdown: source, counts by class, what the mesh left out."""
    src = f"`{row['path']}`" + (f" entry `{row['member']}`" if row["member"] else "")
    lines = [f"## {row['map']}: {row['title'] or ''}".rstrip(": ").replace("\n", " "),
             f"- from {src} ({row['size_bytes']} bytes), status **{row['status']}**",
             f"- {row['entities']} entities, {row['spawns']} spawn points, {row['items']} items"]
    for name, df in (("spawns", spawns), ("items", items)):
        counts = df.group_by("classname").len().sort(["len", "classname"], descending=[True, False])
        if counts.height:
            lines.append(f"- {name}: " + ", ".join(f"{c} x{n}" for c, n in counts.iter_rows()))
    if mesh:
        lines.append(f"- mesh: {mesh['triangles']} triangles from {mesh['faces']} of "
                     f"{mesh['faces_total']} faces (left out: {mesh['faces_sky']} sky, "
                     f"{mesh['faces_nodraw']} no-draw, {mesh['faces_trigger']} trigger)")
    return "\n".join(lines)


def summary_doc(maps: pl.DataFrame, errors: pl.DataFrame) -> str:
    lines = ["| map | status | spawns | items | triangles |", "|---|---|---:|---:|---:|"]
    for r in maps.sort("map").iter_rows(named=True):
        lines.append(f"| {r['map']} | {r['status']} | {r['spawns'] or ''} | {r['items'] or ''} "
                     f"| {r['triangles'] or ''} |")
    for r in errors.iter_rows(named=True):
        where = f"{r['path']}:{r['member']}" if r["member"] else r["path"]
        lines.append(f"\n- `{where}` at byte {r['offset']}: {r['message']}")
    return "\n".join(lines)


def log(ctx, rec: R.Recording, params=None, *, max_maps: int = MAX_MAPS,
        max_triangles: int = MAX_TRIANGLES) -> None:
    """Log at most ``max_maps`` maps (found ones by name), ``max_triangles`` each."""
    t = {k: pl.from_arrow(v) for k, v in tables(ctx, "world", ["maps", "spawns", "items", "meshes",
                                                               "errors"]).items()}
    maps, meshes = t["maps"], t["meshes"]
    rec.document(path("docs", "world", "summary"), summary_doc(maps, t["errors"]))
    shown = maps.filter(pl.col("status").is_in(["ok", "partial"])).sort("map").head(max_maps)
    views = {}
    for row in shown.iter_rows(named=True):
        m = row["map"]
        spawns, items = (t[k].filter(pl.col("map") == m) for k in ("spawns", "items"))
        mesh_rows = meshes.filter(pl.col("map") == m).to_dicts()
        vertices = world_mesh(ctx, rec, m, max_triangles)
        _log_points(rec, m, spawns, items)
        rec.document(path("docs", "world", m), map_doc(row, mesh_rows[0] if mesh_rows else None,
                                                       spawns, items))
        views[m] = vertices if vertices is not None else xyz(spawns.to_arrow())
    rec.set_blueprint(blueprint(views))


def blueprint(map_points: dict[str, np.ndarray]):
    """Per map: the level in 3D (camera over the whole mesh) beside its document."""
    per_map = [R.row(R.view_3d(path("world", m), name=m, eye=R.eye_over(p)),
                     R.column(R.view_doc(path("docs", "world", m), name=f"{m}: contents"),
                              R.view_doc(path("docs", "world", "summary"), name="maps"),
                              shares=[2, 1]),
                     shares=[3, 1], name=m)
               for m, p in map_points.items()]
    root = (per_map[0] if len(per_map) == 1 else R.tabs(*per_map)) if per_map \
        else R.view_doc(path("docs", "world", "summary"), name="maps")
    return R.layout(root, timeline=None)
