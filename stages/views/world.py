"""world recording: each map's level, its spawn points and its items, a tab per map.

* ``/world/<map>/level``: the visible faces as a ``Mesh3D`` (at most
  ``max_triangles``, smallest dropped first), coloured by normal
  (:mod:`stages.views.worldmesh`);
* ``/world/<map>/spawns``: every ``info_player_*`` as a labelled green point,
  with ``/world/<map>/spawns/facing`` an arrow the way the player faces;
* ``/world/<map>/items/<kind>``: weapons (red), ammo (yellow), other items
  (cyan), keys (magenta), labelled with their class name;
* ``/world/<map>/nav/nodes``: the navigation graph's nodes, blue in the spawns'
  component, red elsewhere; ``/world/<map>/nav/edges/<kind>``: its moves (walk
  grey, step green, drop orange, jump magenta, ladder cyan, door brown, teleport
  white, swim deep blue), one segment per linked pair (at most ``max_edges``), both drawn ``NAV_DROP_QU`` below the player origin, just
  over the floor;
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
NAV_DROP_QU = 20.0
MAX_EDGES = 60_000
HOME_COLOR, AWAY_COLOR = (80, 150, 255), (230, 60, 60)
EDGE_COLORS = {"walk": (170, 170, 170), "step": (90, 220, 90), "drop": (255, 150, 40),
               "jump": (230, 80, 230), "ladder": (60, 220, 230), "door": (150, 100, 50),
               "teleport": (255, 255, 255), "swim": (40, 90, 255)}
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


def _log_nav(rec: R.Recording, m: str, nodes: pl.DataFrame, edges: pl.DataFrame, home: int,
             max_edges: int) -> None:
    if not nodes.height:
        return
    pos = xyz(nodes.to_arrow()) - [0.0, 0.0, NAV_DROP_QU]
    colors = np.where((nodes["component"].to_numpy() == home)[:, None], HOME_COLOR, AWAY_COLOR)
    rec.static_points(path("world", m, "nav", "nodes"), pos, colors=colors.astype(np.uint8),
                      radii=R.ui_radius(2))
    pairs = edges.with_columns(a=pl.min_horizontal("src", "dst"), b=pl.max_horizontal("src", "dst"))
    pairs = pairs.unique(["a", "b"], keep="first", maintain_order=True)
    pairs = pairs[R.downsample(pairs.height, max_edges)] if pairs.height > max_edges else pairs
    for kind, color in EDGE_COLORS.items():
        sub = pairs.filter(pl.col("kind") == kind)
        if sub.height:
            rec.segments(path("world", m, "nav", "edges", kind), pos[sub["src"].to_numpy()],
                         pos[sub["dst"].to_numpy()], colors=[color], radii=R.ui_radius(0.5))


def nav_home(coverage: pl.DataFrame) -> int:
    """The spawns' component: the one most spawns' nearest nodes lie in (0 when none)."""
    comp = coverage.filter(pl.col("what") == "spawn")["component"].drop_nulls()
    return int(comp.mode().sort()[0]) if comp.len() else 0


def nav_doc(nodes: pl.DataFrame, edges: pl.DataFrame, coverage: pl.DataFrame) -> list[str]:
    """Markdown lines: nodes, edges by kind, components, coverage of spawns and items."""
    if not nodes.height:
        return []
    kinds = edges.group_by("kind").len().sort("kind")
    lines = [f"- navigation: {nodes.height} nodes in {nodes['component'].n_unique()} components, "
             f"{edges.height} moves (" + ", ".join(f"{k} {n}" for k, n in kinds.iter_rows()) + ")"]
    for what in ("spawn", "item"):
        c = coverage.filter(pl.col("what") == what)
        if c.height:
            near = (c["distance"] <= 32).mean()
            lines.append(f"- {what}s within 32 qu of a node: {near:.0%}; of the spawns' "
                         f"component: {c['home'].mean():.0%} ({c.height})")
    return lines


def map_doc(row: dict, mesh: dict | None, spawns: pl.DataFrame, items: pl.DataFrame,
            nav: list[str] = ()) -> str:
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
    return "\n".join([*lines, *nav])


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
        max_triangles: int = MAX_TRIANGLES, max_edges: int = MAX_EDGES) -> None:
    """Log at most ``max_maps`` maps (found ones by name), ``max_triangles`` and
    ``max_edges`` navigation moves each."""
    t = {k: pl.from_arrow(v) for k, v in tables(ctx, "world", [
        "maps", "spawns", "items", "meshes", "errors", "nav_nodes", "nav_edges",
        "nav_coverage"]).items()}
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
        nodes, edges, cov = (t[k].filter(pl.col("map") == m)
                             for k in ("nav_nodes", "nav_edges", "nav_coverage"))
        _log_nav(rec, m, nodes, edges, nav_home(cov), max_edges)
        rec.document(path("docs", "world", m), map_doc(row, mesh_rows[0] if mesh_rows else None,
                                                       spawns, items, nav_doc(nodes, edges, cov)))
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
