"""An independent minimal reading of a BSP for expected values: struct and a regex.

Deliberately simple and unlike the readers under test: the entity lump by one
regular expression over brace blocks, the faces by a Python loop over
``struct`` records. Slow, but only run on three maps.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

BLOCK = re.compile(r"\{([^{}]*)\}")
PAIR = re.compile(r'"([^"]*)"\s*"([^"]*)"')


def lumps(data: bytes) -> list[tuple[int, int]]:
    return [struct.unpack_from("<ii", data, 8 + 8 * i) for i in range(19)]


def entities(data: bytes) -> list[list[tuple[str, str]]]:
    ofs, n = lumps(data)[0]
    text = data[ofs:ofs + n].split(b"\0")[0].decode("latin-1")
    return [PAIR.findall(block) for block in BLOCK.findall(text)]


def by_class(data: bytes, prefixes: tuple[str, ...]) -> list[tuple[str, tuple[float, ...]]]:
    """(classname, origin) of every entity whose classname starts with a prefix, in order."""
    out = []
    for ent in entities(data):
        d = dict(ent)
        if d.get("classname", "").startswith(prefixes):
            out.append((d["classname"], tuple(float(v) for v in d["origin"].split())))
    return out


def drawn_faces(data: bytes) -> tuple[int, int, int]:
    """(faces drawn, their fan triangles, faces skipped as sky or no-draw): world model
    plus the brush models of entities that are not triggers."""
    L = lumps(data)
    models = [struct.unpack_from("<9f3i", data, L[13][0] + 48 * i) for i in range(L[13][1] // 48)]
    keep = [0]
    for ent in entities(data):
        d = dict(ent)
        if d.get("model", "").startswith("*") and not d.get("classname", "").startswith("trigger_"):
            keep.append(int(d["model"][1:]))
    drawn = tris = hidden = 0
    for m in keep:
        first, count = models[m][10], models[m][11]
        for f in range(first, first + count):
            _, _, _, numedges, texinfo = struct.unpack_from("<HhihH", data, L[6][0] + 20 * f)
            flags = struct.unpack_from("<I", data, L[5][0] + 76 * texinfo + 32)[0]
            if flags & (0x4 | 0x80):
                hidden += 1
            else:
                drawn += 1
                tris += numedges - 2
    return drawn, tris, hidden


def read(path: Path) -> bytes:
    return Path(path).read_bytes()
