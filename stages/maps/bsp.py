"""IBSP version 38 (Quake II maps): the header, bounds-checked lumps, the entity lump.

Every lump is located through the header and checked before use: inside the
file, a whole number of records. Faults raise :class:`MapError` with the
absolute byte offset (``base`` is where the BSP starts inside a pak), so the
errors table can name the byte. The entity lump is text, blocks of
``"key" "value"`` pairs in braces (``{ "classname" "worldspawn" ... }``);
:func:`parse_entities` keeps every block parsed before a fault and reports
the fault instead of raising.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field

import numpy as np

from .errors import MapError
from .formats import BSP_HEADER, BSP_MAGIC, BSP_VERSION, N_LUMPS, RECORDS, Lump

_LUMPS = struct.Struct(f"<{2 * N_LUMPS}i")

Entity = list[tuple[str, str]]  # key/value pairs in file order (a key may repeat)


@dataclass(frozen=True)
class Bsp:
    """The bytes of one map and its lump table.

    ``path``/``member`` name the file (and pak entry) for errors, ``base`` is
    the absolute offset of the BSP's first byte in ``path``.
    """

    data: bytes
    lumps: tuple[tuple[int, int], ...]
    path: str
    member: str | None = None
    base: int = 0
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def error(self, offset: int, message: str) -> MapError:
        """A :class:`MapError` at ``offset`` bytes from the BSP's start."""
        return MapError(self.path, self.base + offset, message, self.member)

    def raw(self, lump: Lump) -> bytes:
        """The lump's bytes, checked to lie inside the file."""
        ofs, length = self.lumps[lump]
        if ofs < 0 or length < 0 or ofs + length > len(self.data):
            raise self.error(8 + 8 * lump, f"lump {lump.name} ({ofs}, {length} bytes) lies outside "
                                           f"the {len(self.data)}-byte file")
        return self.data[ofs:ofs + length]

    def records(self, lump: Lump) -> np.ndarray:
        """The lump as an array of its record dtype (read-only, a view of the bytes)."""
        if lump not in self._cache:
            dtype = RECORDS[lump]
            raw = self.raw(lump)
            if len(raw) % dtype.itemsize:
                ofs = self.lumps[lump][0]
                raise self.error(ofs + len(raw) - len(raw) % dtype.itemsize,
                                 f"lump {lump.name} is truncated: {len(raw)} bytes is not a whole "
                                 f"number of {dtype.itemsize}-byte records")
            self._cache[lump] = np.frombuffer(raw, dtype=dtype)
        return self._cache[lump]

    def offset_of(self, lump: Lump, index: int | np.integer) -> int:
        """Offset of record ``index`` of ``lump`` from the BSP's start (for :meth:`error`)."""
        return self.lumps[lump][0] + int(index) * RECORDS[lump].itemsize


def open_bsp(data: bytes, path: str, member: str | None = None, base: int = 0) -> Bsp:
    """Check the magic and version and read the lump table (lumps are checked on use)."""
    if len(data) < BSP_HEADER:
        raise MapError(path, base + len(data), f"BSP header needs {BSP_HEADER} bytes, "
                                                f"file has {len(data)}", member)
    if data[:4] != BSP_MAGIC:
        raise MapError(path, base, f"not a Quake II map: magic {data[:4]!r}, expected {BSP_MAGIC!r}",
                       member)
    version = int.from_bytes(data[4:8], "little", signed=True)
    if version != BSP_VERSION:
        raise MapError(path, base + 4, f"BSP version {version}, only {BSP_VERSION} (Quake II) is read",
                       member)
    v = _LUMPS.unpack_from(data, 8)
    return Bsp(data, tuple(zip(v[0::2], v[1::2])), path, member, base)


# ----------------------------------------------------------------------------- entities

# COM_Parse's tokens: a quoted string (no escapes, may span lines), a brace, a
# comment, or a bare word. An opening quote with no closing one is its own token.
_TOKEN = re.compile(rb'"([^"]*)"|([{}])|//[^\n]*|("[^"]*$)|([^\s{}"]+)')
_SPACE = re.compile(rb"[\s\x00]*")


def parse_entities(bsp: Bsp) -> tuple[list[Entity], MapError | None]:
    """Every entity block of the entity lump, and the fault that stopped parsing (or None).

    The lump ends at its first NUL (qbsp writes one). A block is kept only when
    it closes; a fault (an unclosed quote or block, a key without a value, a
    stray token) ends parsing with a :class:`MapError` at its byte.
    """
    try:
        raw = bsp.raw(Lump.ENTITIES)
    except MapError as exc:
        return [], exc
    text = raw.split(b"\0", 1)[0]
    base = bsp.lumps[Lump.ENTITIES][0]
    entities: list[Entity] = []
    current: Entity | None = None
    key: str | None = None
    pos = 0
    for m in _TOKEN.finditer(text):
        gap = _SPACE.match(text, pos).end()
        if gap < m.start():  # a byte no token matched (only a lone quote can leave one)
            return entities, bsp.error(base + gap, "unparsable byte in the entity lump")
        pos = m.end()
        quoted, brace, unclosed, word = m.group(1), m.group(2), m.group(3), m.group(4)
        if m.group(0).startswith(b"//"):
            continue
        at = base + m.start()
        if unclosed is not None:
            return entities, bsp.error(at, "unclosed quote in the entity lump")
        if brace == b"{":
            if current is not None:
                return entities, bsp.error(at, "'{' inside an entity block")
            current, key = [], None
        elif brace == b"}":
            if current is None:
                return entities, bsp.error(at, "'}' outside an entity block")
            if key is not None:
                return entities, bsp.error(at, f"key {key!r} has no value")
            entities.append(current)
            current = None
        else:
            if current is None:
                return entities, bsp.error(at, "text outside an entity block")
            token = (quoted if quoted is not None else word).decode("latin-1")
            if key is None:
                key = token
            else:
                current.append((key, token))
                key = None
    if current is not None:
        return entities, bsp.error(base + len(text), "entity lump ends inside a block")
    return entities, None


def value(entity: Entity, key: str, default: str | None = None) -> str | None:
    """The value of ``key``; when it repeats, the last (the game sets fields in file order)."""
    found = default
    for k, v in entity:
        if k == key:
            found = v
    return found


def vector(text: str | None) -> tuple[float, float, float] | None:
    """``"x y z"`` as floats; None when absent, not three numbers, or not a place in a
    map (non-finite, or beyond ``MAX_COORD``)."""
    if text is None:
        return None
    try:
        parts = [float(p) for p in text.split()]
    except ValueError:
        return None
    if len(parts) != 3 or not all(abs(p) <= MAX_COORD for p in parts):  # NaN fails too
        return None
    return (parts[0], parts[1], parts[2])


MAX_COORD = 1e6  # qu; Quake II maps span +-4096 (+-65536 in extended engines)
