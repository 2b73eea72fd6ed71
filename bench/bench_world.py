"""World stage speed: read and mesh the three shared maps, loose and from a pak.

Figures per pass (median of ``PASSES``): seconds to read all three maps into
every world table and mesh file (``build_world``), triangles made, and the
ratio against a per-face Python fan of the same faces (what the array code
replaced), measured in the same run. Run: ``.venv/bin/python -m bench.bench_world``.
"""

from __future__ import annotations

import json
import statistics
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "maps"
MAPS = ("terminal", "city", "urbanjungle")
PASSES = 5


def _pak(members: list[tuple[str, bytes]]) -> bytes:
    body, directory = b"", b""
    for name, data in members:
        directory += struct.pack("<56sii", name.encode(), 12 + len(body), len(data))
        body += data
    return b"PACK" + struct.pack("<ii", 12 + len(body), len(directory)) + body + directory


def python_fans(bsp) -> int:
    """The per-face loop the vectorised mesh replaces (same faces, same triangles)."""
    from stages.maps.formats import HIDDEN, Lump

    faces, tex = bsp.records(Lump.FACES), bsp.records(Lump.TEXINFO)
    se, edges, pts = bsp.records(Lump.SURFEDGES), bsp.records(Lump.EDGES)["v"], bsp.records(Lump.VERTEXES)["point"]
    m = bsp.records(Lump.MODELS)[0]
    tris = []
    for f in faces[m["firstface"]:m["firstface"] + m["numfaces"]]:
        if tex["flags"][f["texinfo"]] & HIDDEN:
            continue
        ring = [pts[edges[e][0]] if e >= 0 else pts[edges[-e][1]]
                for e in se[f["firstedge"]:f["firstedge"] + f["numedges"]]]
        tris.extend((ring[0], ring[k + 1], ring[k]) for k in range(1, len(ring) - 1))
    return len(tris)


def main() -> dict:
    from stages.maps.bsp import open_bsp, parse_entities
    from stages.maps.mesh import build_mesh
    from stages.maps.tables import build_world

    if not all((SHARED / f"{m}.bsp").exists() for m in MAPS):
        res = {"bench": "world", "skipped": "needs ../shared/maps"}
        print(json.dumps(res))
        return res
    files = [SHARED / f"{m}.bsp" for m in MAPS]
    with tempfile.TemporaryDirectory() as tmp:
        pak = Path(tmp) / "pak0.pak"
        pak.write_bytes(_pak([(f"maps/{m}.bsp", f.read_bytes()) for m, f in zip(MAPS, files)]))
        loose_s, pak_s, mesh_s, loop_s = [], [], [], []
        for _ in range(PASSES):
            t0 = time.perf_counter()
            w = build_world(MAPS, files)
            t1 = time.perf_counter()
            build_world(MAPS, [pak])
            t2 = time.perf_counter()
            bsps = [open_bsp(f.read_bytes(), str(f)) for f in files]
            t3 = time.perf_counter()
            meshes = [build_mesh(b, parse_entities(b)[0], brush_entities=False) for b in bsps]
            t4 = time.perf_counter()
            loop_tris = sum(python_fans(b) for b in bsps)
            t5 = time.perf_counter()
            loose_s.append(t1 - t0)
            pak_s.append(t2 - t1)
            mesh_s.append(t4 - t3)
            loop_s.append(t5 - t4)
    tris = int(w.tables["meshes"]["triangles"].to_numpy().sum())
    assert loop_tris == sum(len(m.triangles) for m in meshes)  # the loop does the same work
    med = statistics.median
    res = {"bench": "world", "maps": len(MAPS), "passes": PASSES,
           "bytes": sum(f.stat().st_size for f in files), "triangles": tris,
           "build_world_loose_s": round(med(loose_s), 4), "build_world_pak_s": round(med(pak_s), 4),
           "mesh_s": round(med(mesh_s), 4), "python_loop_mesh_s": round(med(loop_s), 4),
           "loop_over_vectorised": round(med(loop_s) / med(mesh_s), 1),
           "triangles_per_s": int(np.round(tris / med(loose_s)))}
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
