"""A minimal IBSP v38 and PACK writer for tests: polygons and entities in, bytes out.

Written from the format description (``qfiles.h``), apart from the readers, so
tests can build maps with known faces, flags, models and entities, and break
them on purpose. Polygons are given counter-clockwise seen from their front and
stored clockwise, as qbsp stores them; every polygon is its own face with its
own plane, edges and texinfo (one texinfo per distinct flags value).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

N_LUMPS = 19
HEADER = 8 + 8 * N_LUMPS
ENTITIES, PLANES, VERTEXES, TEXINFO, FACES, EDGES, SURFEDGES, MODELS = 0, 1, 2, 5, 6, 11, 12, 13

Polygon = tuple[Sequence[Sequence[float]], int]  # (points counter-clockwise from the front, flags)


def box(lo: Sequence[float], hi: Sequence[float], flags: int = 0) -> list[Polygon]:
    """The six outward-facing faces of an axis-aligned box."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    return [
        ([(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)], flags),  # top, +z
        ([(x0, y0, z0), (x0, y1, z0), (x1, y1, z0), (x1, y0, z0)], flags),  # bottom, -z
        ([(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)], flags),  # +x
        ([(x0, y0, z0), (x0, y0, z1), (x0, y1, z1), (x0, y1, z0)], flags),  # -x
        ([(x0, y1, z0), (x0, y1, z1), (x1, y1, z1), (x1, y1, z0)], flags),  # +y
        ([(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)], flags),  # -y
    ]


def entity_text(entities: Sequence[Sequence[tuple[str, str]]]) -> bytes:
    out = []
    for ent in entities:
        out.append("{\n" + "".join(f'"{k}" "{v}"\n' for k, v in ent) + "}\n")
    return "".join(out).encode("latin-1") + b"\0"


def write_bsp(models: Sequence[Sequence[Polygon]], entities: Sequence[Sequence[tuple[str, str]]],
              *, version: int = 38, magic: bytes = b"IBSP") -> bytes:
    """A BSP whose model ``i`` holds the faces of ``models[i]`` (model 0 is the world)."""
    planes, verts, texinfo, faces, edges, surfedges, model_rec = [], [], {}, [], [(0, 0)], [], []
    for polys in models:
        first = len(faces)
        pts_all = []
        for points, flags in polys:
            p = np.asarray(points, np.float64)
            n = np.cross(p[1] - p[0], p[2] - p[0])
            n /= np.linalg.norm(n)
            planes.append(struct.pack("<4fi", *n, float(n @ p[0]), 0))
            ti = texinfo.setdefault(flags, len(texinfo))
            stored = p[::-1]  # clockwise from the front
            v0 = len(verts)
            verts.extend(stored)
            fe = len(surfedges)
            for k in range(len(stored)):
                edges.append((v0 + k, v0 + (k + 1) % len(stored)))
                surfedges.append(len(edges) - 1)
            faces.append(struct.pack("<HhihH4Bi", len(planes) - 1, 0, fe, len(stored), ti, 0, 0, 0, 0, -1))
            pts_all.append(p)
        allp = np.concatenate(pts_all) if pts_all else np.zeros((1, 3))
        model_rec.append(struct.pack("<9f3i", *allp.min(0), *allp.max(0), 0, 0, 0, 0, first,
                                     len(faces) - first))
    tex = b"".join(struct.pack("<8fIi32si", *([0.0] * 8), flags, 0, b"e1u1/wall", -1)
                   for flags in sorted(texinfo, key=texinfo.get))
    lumps = {ENTITIES: entity_text(entities), PLANES: b"".join(planes),
             VERTEXES: b"".join(struct.pack("<3f", *v) for v in verts), TEXINFO: tex,
             FACES: b"".join(faces), EDGES: b"".join(struct.pack("<2H", *e) for e in edges),
             SURFEDGES: struct.pack(f"<{len(surfedges)}i", *surfedges), MODELS: b"".join(model_rec)}
    body, table = b"", []
    for i in range(N_LUMPS):
        data = lumps.get(i, b"")
        table.append((HEADER + len(body), len(data)))
        body += data + b"\0" * (-len(data) % 4)
    return magic + struct.pack("<i", version) + b"".join(struct.pack("<ii", *t) for t in table) + body


def write_pak(members: Sequence[tuple[str, bytes]]) -> bytes:
    """A PACK archive holding ``members`` (name, bytes) in order."""
    body, directory = b"", b""
    for name, data in members:
        directory += struct.pack("<56sii", name.encode("latin-1"), 12 + len(body), len(data))
        body += data
    return b"PACK" + struct.pack("<ii", 12 + len(body), len(directory)) + body + directory


def lump_entry(data: bytes, lump: int) -> tuple[int, int]:
    """(offset, length) of ``lump`` in a BSP's header."""
    return struct.unpack_from("<ii", data, 8 + 8 * lump)


def set_lump(data: bytes, lump: int, offset: int, length: int) -> bytes:
    """A copy of ``data`` with lump ``lump``'s header entry replaced."""
    buf = bytearray(data)
    struct.pack_into("<ii", buf, 8 + 8 * lump, offset, length)
    return bytes(buf)
