"""A map's visible faces as one triangle mesh: fans, flat normals, no sky or no-draw.

Quake II stores each face as a convex polygon: ``numedges`` surfedges from
``firstedge``, a surfedge ``e >= 0`` starting at ``edges[e].v[0]``, ``e < 0``
at ``edges[-e].v[1]``; the vertices run clockwise seen from the front (the
side the plane normal points to, flipped when ``side`` is set). Each polygon
becomes a fan ``(v0, v[i+1], v[i])`` -- reversed, so triangles are
counter-clockwise from the front, as renderers expect -- with its own copy of
its vertices, so every vertex carries its face's normal (flat shading: walls
read as walls).

Which faces: the world model (model 0) and the brush models of entities that
are drawn (doors, buttons, ``func_wall``; moved by their ``origin`` key, as
the game places them at spawn), never ``trigger_*`` brushes (the game does not
draw them) and never faces whose texinfo has ``SURF_SKY`` or ``SURF_NODRAW``.
All of it is array code: no Python loop over faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bsp import Bsp, Entity, value, vector
from .errors import MapError
from .formats import TRIGGER_PREFIX, Lump, Surf


@dataclass(frozen=True)
class Mesh:
    """Triangles of one map; ``face`` and ``model`` name each triangle's source."""

    vertices: np.ndarray   # (n, 3) float32, qu
    normals: np.ndarray    # (n, 3) float32, unit, the face's normal at each of its vertices
    triangles: np.ndarray  # (m, 3) int32 into vertices, counter-clockwise from the front
    face: np.ndarray       # (m,) int32, face lump index
    model: np.ndarray      # (m,) int16, brush model index (0 = world)
    counts: dict[str, int]  # faces: total, in_models, drawn, sky, nodraw, trigger

    def arrays(self) -> dict[str, np.ndarray]:
        """What goes into the ``.npz`` (everything but the counts)."""
        return {"vertices": self.vertices, "normals": self.normals, "triangles": self.triangles,
                "face": self.face, "model": self.model}


def drawn_models(bsp: Bsp, entities: list[Entity], brush_entities: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, int]:
    """Brush models to draw, each with its translation, and the faces of trigger models.

    Model 0 is the world. An entity names its brush model ``"model" "*N"``;
    one whose classname starts ``trigger_`` is left out, the rest are drawn at
    their ``origin`` when ``brush_entities`` is set.
    """
    models = bsp.records(Lump.MODELS)
    ids, shifts, trigger_faces = [0], [(0.0, 0.0, 0.0)], 0
    for ent in entities:
        ref = value(ent, "model")
        if not ref or not ref.startswith("*") or not ref[1:].isdigit():
            continue
        n = int(ref[1:])
        if not 0 < n < len(models):
            continue  # names no brush model of this file: nothing to draw
        if n in ids:
            continue  # one model drawn once, where the first entity naming it puts it
        if (value(ent, "classname") or "").startswith(TRIGGER_PREFIX):
            trigger_faces += int(models["numfaces"][n])
            ids.append(n)
            shifts.append(None)
        elif brush_entities:
            ids.append(n)
            shifts.append(vector(value(ent, "origin")) or (0.0, 0.0, 0.0))
    drawn = [i for i, sh in enumerate(shifts) if sh is not None]
    return (np.array([ids[i] for i in drawn], np.int64),
            np.array([shifts[i] for i in drawn], np.float32).reshape(-1, 3), trigger_faces)


def _ranges(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Concatenation of ``arange(s, s + c)`` for each pair, without a loop."""
    counts = counts.astype(np.int64)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    offsets = np.cumsum(counts) - counts
    return np.repeat(starts.astype(np.int64) - offsets, counts) + np.arange(total, dtype=np.int64)


def _first_bad(bad: np.ndarray) -> int | None:
    hits = np.flatnonzero(bad)
    return int(hits[0]) if len(hits) else None


def _model_faces(bsp: Bsp, ids: np.ndarray, shifts: np.ndarray) -> tuple[np.ndarray, ...]:
    """Face indices of the chosen models, with each face's model and translation."""
    models = bsp.records(Lump.MODELS)
    n_faces = len(bsp.records(Lump.FACES))
    if not len(models):
        raise bsp.error(8 + 8 * Lump.MODELS, "no brush models: a map has at least the world")
    first, count = models["firstface"][ids].astype(np.int64), models["numfaces"][ids].astype(np.int64)
    i = _first_bad((first < 0) | (count < 0) | (first + count > n_faces))
    if i is not None:
        raise bsp.error(bsp.offset_of(Lump.MODELS, ids[i]),
                        f"model {ids[i]} faces {first[i]}..{first[i] + count[i]} outside the "
                        f"{n_faces} faces")
    faces = _ranges(first, count)
    return faces, np.repeat(ids, count).astype(np.int16), np.repeat(shifts, count, axis=0)


def build_mesh(bsp: Bsp, entities: list[Entity], brush_entities: bool = True) -> Mesh:
    """Triangulate the drawn faces of ``bsp`` (raises :class:`MapError` on a bad index)."""
    ids, shifts, trigger_faces = drawn_models(bsp, entities, brush_entities)
    faces_rec = bsp.records(Lump.FACES)
    face_ids, face_model, face_shift = _model_faces(bsp, ids, shifts)
    rec = faces_rec[face_ids]

    def fail(lump: Lump, index, message: str) -> MapError:
        return bsp.error(bsp.offset_of(lump, index), message)

    texinfo = bsp.records(Lump.TEXINFO)
    ti = rec["texinfo"].astype(np.int64)
    i = _first_bad((ti < 0) | (ti >= len(texinfo)))
    if i is not None:
        raise fail(Lump.FACES, face_ids[i], f"face {face_ids[i]}: texinfo {ti[i]} of {len(texinfo)}")
    flags = texinfo["flags"][ti]
    sky = (flags & Surf.SKY) != 0
    nodraw = ((flags & Surf.NODRAW) != 0) & ~sky
    keep = ~(sky | nodraw)
    face_ids, rec, face_model, face_shift = face_ids[keep], rec[keep], face_model[keep], face_shift[keep]

    planes = bsp.records(Lump.PLANES)
    surfedges, edges = bsp.records(Lump.SURFEDGES), bsp.records(Lump.EDGES)["v"]
    points = bsp.records(Lump.VERTEXES)["point"]
    first, n = rec["firstedge"].astype(np.int64), rec["numedges"].astype(np.int64)
    pn = rec["planenum"].astype(np.int64)
    i = _first_bad((n < 3) | (first < 0) | (first + n > len(surfedges)) | (pn >= len(planes)))
    if i is not None:
        raise fail(Lump.FACES, face_ids[i], f"face {face_ids[i]}: {n[i]} edges from surfedge "
                   f"{first[i]} of {len(surfedges)}, plane {pn[i]} of {len(planes)}")

    if n.sum() > 2 * len(surfedges):  # qbsp gives each face its own run: sum == count
        raise bsp.error(bsp.lumps[Lump.FACES][0], f"faces use {n.sum()} surfedges, the lump "
                        f"has {len(surfedges)}: runs overlap")
    se_index = _ranges(first, n)
    se = surfedges[se_index].astype(np.int64)
    i = _first_bad(np.abs(se) >= len(edges))
    if i is not None:
        raise fail(Lump.SURFEDGES, se_index[i], f"surfedge {se_index[i]}: edge {se[i]} of {len(edges)}")
    e = np.abs(se)
    vert = np.where(se >= 0, edges[e, 0], edges[e, 1]).astype(np.int64)
    i = _first_bad(vert >= len(points))
    if i is not None:
        raise fail(Lump.EDGES, e[i], f"edge {e[i]}: vertex {vert[i]} of {len(points)}")

    i = _first_bad(~np.isfinite(points[vert]).all(axis=1))
    if i is not None:
        raise fail(Lump.VERTEXES, vert[i], f"vertex {vert[i]} is not a finite point")
    i = _first_bad(~np.isfinite(planes["normal"][pn]).all(axis=1))
    if i is not None:
        raise fail(Lump.PLANES, pn[i], f"plane {pn[i]} has no finite normal")
    with np.errstate(over="ignore", invalid="ignore"):  # a huge origin key may overflow float32
        vertices = points[vert] + np.repeat(face_shift, n, axis=0)
    normal = planes["normal"][pn] * np.where(rec["side"] != 0, -1.0, 1.0).astype(np.float32)[:, None]
    normals = np.repeat(normal.astype(np.float32), n, axis=0)

    # fan of each face: (v0, v[k+1], v[k]) for k = 1 .. n-2, v0 at the face's first vertex
    n_tri = n - 2
    tri_face = np.repeat(np.arange(len(n)), n_tri)
    start = (np.cumsum(n) - n)[tri_face]
    k = _ranges(np.ones(len(n), np.int64), n_tri)
    triangles = np.stack([start, start + k + 1, start + k], axis=1).astype(np.int32)

    counts = {"faces": len(faces_rec), "in_models": int(keep.size), "drawn": int(keep.sum()),
              "sky": int(sky.sum()), "nodraw": int(nodraw.sum()), "trigger": int(trigger_faces)}
    return Mesh(vertices.astype(np.float32), normals, triangles.reshape(-1, 3),
                face_ids[tri_face].astype(np.int32), face_model[tri_face], counts)
