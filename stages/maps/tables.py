"""The ``world`` stage's core: map names and map files in, tables and mesh files out.

:func:`build_world` is pure (files in, tables out; no context), so it is
tested directly; ``stages/world.py`` wraps it. Per map name the demos use:
locate its BSP (``find``), read its entity lump into the long ``entities``
table and the ``spawns`` and ``items`` it places, and its faces into a mesh
(``mesh``) stored as an ``.npz`` named by the BSP's hash (never by a name a
demo carries). A fault in one part of a map loses only that part: a bad face
lump keeps the entities (``status = partial``), a bad file keeps the other
maps, and every fault is an ``errors`` row with the file and byte offset.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas import world as schema

from .bsp import Entity, open_bsp, parse_entities, value, vector
from .errors import MapError
from .find import Source, locate
from .formats import ITEM_PREFIXES, SPAWN_PREFIX, Lump
from .brushents import nav_hull
from .mesh import Mesh, build_mesh
from .navtables import nav_tables

MESH_DIR = "meshes"


@dataclass
class World:
    """What :func:`build_world` returns: tables, files to store, notes for the summary."""

    tables: dict[str, pa.Table]
    files: dict[str, bytes] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An ``.npz`` (readable by ``np.load``) whose bytes depend only on the arrays:
    entries in sorted order with a fixed timestamp (``np.savez`` stamps the clock)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w") as fh:
                np.lib.format.write_array(fh, np.ascontiguousarray(arrays[name]), allow_pickle=False)
    return buf.getvalue()


def _yaw(ent: Entity) -> float | None:
    """The spawn's facing: ``angle`` (yaw), else the yaw of ``angles``; 0 when neither
    is set, as the game does."""
    angle = value(ent, "angle")
    if angle is not None:
        try:
            return float(angle)
        except ValueError:
            return None
    angles = vector(value(ent, "angles"))
    return angles[1] if angles else 0.0


def _int(text: str | None) -> int | None:
    try:
        return int(text) if text is not None else 0
    except ValueError:
        return None


def entity_tables(map_name: str, entities: list[Entity]) -> dict[str, pa.Table]:
    """``entities`` (long form), ``spawns`` (``info_player_*``) and ``items`` of one map."""
    ent_rows = [(i, k, v) for i, ent in enumerate(entities) for k, v in ent]
    spawns, items = [], []
    for i, ent in enumerate(entities):
        cls = value(ent, "classname") or ""
        xyz = vector(value(ent, "origin")) or (None, None, None)
        if cls.startswith(SPAWN_PREFIX):
            spawns.append((i, cls, *xyz, _yaw(ent)))
        elif cls.startswith(ITEM_PREFIXES):
            items.append((i, cls, *xyz, _int(value(ent, "spawnflags"))))

    def build(sch: pa.Schema, rows: list[tuple]) -> pa.Table:
        cols = list(zip(*rows)) if rows else [[] for _ in sch.names[1:]]
        arrays = [pa.array([map_name] * len(rows), pa.string())]
        arrays += [pa.array(list(c), fld.type) for c, fld in zip(cols, list(sch)[1:])]
        return pa.Table.from_arrays(arrays, schema=sch)

    return {"entities": build(schema.ENTITIES, ent_rows), "spawns": build(schema.SPAWNS, spawns),
            "items": build(schema.ITEMS, items)}


def _mesh_row(map_name: str, relpath: str, mesh: Mesh) -> dict:
    lo = mesh.vertices.min(axis=0) if len(mesh.vertices) else [None] * 3
    hi = mesh.vertices.max(axis=0) if len(mesh.vertices) else [None] * 3
    c = mesh.counts
    return {"map": map_name, "path": relpath, "vertices": len(mesh.vertices),
            "triangles": len(mesh.triangles), "faces": c["drawn"], "faces_total": c["faces"],
            "faces_sky": c["sky"], "faces_nodraw": c["nodraw"], "faces_trigger": c["trigger"],
            **{f"min_{a}": lo[i] for i, a in enumerate("xyz")},
            **{f"max_{a}": hi[i] for i, a in enumerate("xyz")}}


def _error_row(map_name: str | None, exc: MapError) -> dict:
    return {"map": map_name, "path": exc.path, "member": exc.member, "offset": exc.offset,
            "message": exc.message}


NAV_TABLES = ("nav_nodes", "nav_edges", "nav_coverage")


def read_map(source: Source, brush_entities: bool = True, navigation: bool = True) -> World:
    """Every table of one located map, and its mesh file (never raises on bad bytes).

    With ``navigation``, also its navigation graph (:mod:`stages.maps.navgraph`) from the
    brushes and the world's floors; a map whose collision lumps are bad loses only that."""
    name = source.map
    row = {"map": name, "status": "error", "path": str(source.path), "member": source.member_name}
    errors: list[dict] = []
    tables = entity_tables(name, [])
    tables.update({t: schema.TABLES[t].empty_table() for t in NAV_TABLES})
    files: dict[str, bytes] = {}
    meshes = []
    try:
        data = source.read()
        row.update(size_bytes=len(data), sha256=hashlib.sha256(data).hexdigest())
        bsp = open_bsp(data, str(source.path), source.member_name, source.base)
    except (MapError, OSError) as exc:
        err = exc if isinstance(exc, MapError) else MapError(str(source.path), 0, str(exc), source.member_name)
        errors.append(_error_row(name, err))
    else:
        entities, fault = parse_entities(bsp)
        if fault is not None:
            errors.append(_error_row(name, fault))
        tables.update(entity_tables(name, entities))
        message = value(entities[0], "message") if entities else None
        # the game turns the two characters \n into a newline (ED_NewString), as CS_NAME shows
        row["title"] = message.replace("\\n", "\n") if message is not None else None
        try:
            mesh = build_mesh(bsp, entities, brush_entities)
        except MapError as exc:
            errors.append(_error_row(name, exc))
        else:
            relpath = f"{MESH_DIR}/{row['sha256'][:16]}.npz"
            files[relpath] = npz_bytes(mesh.arrays())
            meshes.append(_mesh_row(name, relpath, mesh))
            row["triangles"] = len(mesh.triangles)
            if navigation and bsp.lumps[Lump.NODES][1] > 0:  # a faces-only map has no tree
                try:
                    hull, ents = nav_hull(bsp, entities)
                    nav, _, _ = nav_tables(name, hull, mesh, tables["spawns"], tables["items"], ents)
                    tables.update(nav)
                except MapError as exc:
                    errors.append(_error_row(name, exc))
        row["status"] = "partial" if errors else "ok"
    row["entities"] = len(set(tables["entities"].column("entity").to_pylist()))
    row["spawns"], row["items"] = tables["spawns"].num_rows, tables["items"].num_rows
    tables["maps"] = pa.Table.from_pylist([row], schema=schema.MAPS)
    tables["meshes"] = pa.Table.from_pylist(meshes, schema=schema.MESHES)
    tables["errors"] = pa.Table.from_pylist(errors, schema=schema.ERRORS)
    return World(tables, files)


def build_world(map_names: Iterable[str], files: Sequence[str | Path],
                brush_entities: bool = True, navigation: bool = True) -> World:
    """Read the maps named by ``map_names`` from ``files`` (``.bsp``/``.pak``, in order).

    Returns every ``world`` table (the ``nav_*`` ones empty without ``navigation``) but ``pickups`` (which needs the demos' frames;
    see :func:`stages.maps.pickups.match_pickups`), the mesh files and notes:
    which maps were not found, which files were bad.
    """
    names = sorted({n for n in map_names if n})
    found, pak_errors = locate(names, files)
    parts = [read_map(found[n], brush_entities, navigation) for n in names if n in found]
    missing = [n for n in names if n not in found]
    missing_rows = pa.Table.from_pylist([{"map": n, "status": "missing"} for n in missing],
                                        schema=schema.MAPS)
    pak_rows = pa.Table.from_pylist([_error_row(None, e) for e in pak_errors], schema=schema.ERRORS)
    tables = {}
    for name, sch in schema.TABLES.items():
        if name == "pickups":
            continue
        got = [p.tables[name] for p in parts]
        got += [missing_rows] if name == "maps" else [pak_rows] if name == "errors" else []
        tables[name] = pa.concat_tables(got) if got else sch.empty_table()
    world = World(tables, {k: v for p in parts for k, v in p.files.items()})
    if missing:
        world.notes.append(f"world: no map file for {', '.join(missing)} "
                           f"({len(names) - len(missing)} of {len(names)} maps found)")
    for row in tables["errors"].to_pylist():
        where = f"{row['path']}:{row['member']}" if row["member"] else row["path"]
        world.notes.append(f"world: {where}: {row['message']} (at byte {row['offset']})")
    return world
