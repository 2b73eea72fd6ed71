"""A map's level geometry under any stage's 3D data: ``world_mesh(ctx, rec, map_name)``.

Views of the stages that draw positions (ingest, cluster, graph, model,
evaluate) call this once per map they show, so paths run through corridors.
It reads the ``world`` stage's ``meshes`` table and ``.npz`` (the stage
declares ``view_reads=("world",)``) and does nothing when no map was read.
The mesh goes to ``/world/<map>/level``, inside the map's 3D view.

Recordings stay quick to open: above ``max_triangles`` the smallest triangles
are dropped first (trim and bevels go, walls and floors stay). Colours follow
the normal, so floors, walls and ceilings read apart even without lighting:
floors warm grey, ceilings dark, walls light with a tint by the way they face.
Quake's faces point into the playable space, so with back faces culled a
camera outside the level looks through its roof and outer walls into the
rooms where the players ran.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline import recording as R

from . import path

MAX_TRIANGLES = 60_000   # per map and recording (urbanjungle has 29,383; retail maps ~10-30k)
FLOOR = np.array((150, 135, 115), np.float64)
CEILING = np.array((70, 70, 80), np.float64)
WALL = np.array((175, 180, 190), np.float64)


def load_mesh(ctx, map_name: str) -> dict[str, np.ndarray] | None:
    """The map's mesh arrays from the world stage, or None (no maps, or not this one)."""
    if not ctx.has("world", "meshes"):
        return None
    rows = pl.from_arrow(ctx.table("world", "meshes", columns=["map", "path"])).filter(
        pl.col("map") == map_name)
    if rows.is_empty():
        return None
    with np.load(ctx.files("world") / rows["path"][0]) as npz:
        return {k: npz[k] for k in npz.files}


def decimate(vertices: np.ndarray, triangles: np.ndarray, max_triangles: int
             ) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_triangles``, the largest by area kept (in their order), and only the
    vertices they use (indices renumbered). Returns (vertex indices kept, triangles)."""
    if len(triangles) > max_triangles:
        v = vertices[triangles].astype(np.float64)
        area = np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
        keep = np.sort(np.argsort(-area, kind="stable")[:max(max_triangles, 0)])
        triangles = triangles[keep]
    used, inverse = np.unique(triangles, return_inverse=True)
    return used, inverse.reshape(-1, 3).astype(np.uint32)


def normal_colors(normals: np.ndarray) -> np.ndarray:
    """RGB per vertex from its normal: floor, ceiling or wall (shaded by facing)."""
    n = np.nan_to_num(np.asarray(normals, np.float64))
    nz = n[:, 2:3]
    wall = WALL * (0.78 + 0.14 * np.abs(n[:, 0:1]) + 0.08 * np.abs(n[:, 1:2]))
    rgb = np.where(nz > 0.7, FLOOR * (0.8 + 0.2 * nz), np.where(nz < -0.7, CEILING, wall))
    return rgb.clip(0, 255).round().astype(np.uint8)


def world_mesh(ctx, rec: R.Recording, map_name: str, max_triangles: int = MAX_TRIANGLES,
               entity: str | None = None) -> np.ndarray | None:
    """Log ``map_name``'s level mesh (at most ``max_triangles``); returns its vertices
    (for a camera) or None when the world stage has no mesh of that map."""
    mesh = load_mesh(ctx, map_name)
    if mesh is None or not len(mesh["triangles"]):
        return None
    used, tris = decimate(mesh["vertices"], mesh["triangles"], max_triangles)
    vertices, normals = mesh["vertices"][used], mesh["normals"][used]
    rec.static_mesh(entity or path("world", map_name, "level"), vertices, tris,
                    normals=normals, colors=normal_colors(normals), front_only=True)
    return vertices
