"""Bounds-checked little-endian reads over a demo buffer.

One small method per wire primitive, all of one shape, and a single bounds
check (``_take``) that raises :class:`DemoError` carrying the absolute byte
offset in the (inflated) file, so every decoding fault can name where it is.
"""

from __future__ import annotations

import struct

_U16 = struct.Struct("<H").unpack_from
_I16 = struct.Struct("<h").unpack_from
_I32 = struct.Struct("<i").unpack_from
_U32 = struct.Struct("<I").unpack_from
_I8 = struct.Struct("<b").unpack_from
_POS = struct.Struct("<3h").unpack_from

COORD_SCALE = 1.0 / 8.0  # coords are i16 in 1/8 units
ANGLE8_SCALE = 360.0 / 256.0
ANGLE16_SCALE = 360.0 / 65536.0


class DemoError(Exception):
    """A demo cannot be decoded past ``offset`` (absolute byte offset in the file)."""

    def __init__(self, message: str, offset: int) -> None:
        super().__init__(f"{message} (at byte {offset})")
        self.message = message
        self.offset = offset


class ByteReader:
    """Cursor (``offset``) over ``buf[start:end]``; offsets are absolute positions in ``buf``.

    Integer primitives return raw wire integers; ``coord``/``angle8``/
    ``angle16`` return floats for callers that want units (the decoders keep
    raw integers and scale whole columns at the end).

    >>> r = ByteReader(b"\\x10\\x00ab\\x00")
    >>> r.i16(), r.string(), r.remaining
    (16, 'ab', 0)
    """

    __slots__ = ("buf", "offset", "end")

    def __init__(self, buf: bytes | bytearray | memoryview, start: int = 0,
                 end: int | None = None) -> None:
        self.buf = buf
        self.offset = start
        self.end = len(buf) if end is None else end

    @property
    def remaining(self) -> int:
        return self.end - self.offset

    def _take(self, n: int) -> int:
        """Reserve ``n`` bytes; return their start offset or raise at the read position."""
        at = self.offset
        if at + n > self.end:
            raise DemoError(f"read of {n} bytes past end of message", at)
        self.offset = at + n
        return at

    # ---- integers -------------------------------------------------------

    def u8(self) -> int:
        return self.buf[self._take(1)]

    def i8(self) -> int:
        return _I8(self.buf, self._take(1))[0]

    def u16(self) -> int:
        return _U16(self.buf, self._take(2))[0]

    def i16(self) -> int:
        return _I16(self.buf, self._take(2))[0]

    def i32(self) -> int:
        return _I32(self.buf, self._take(4))[0]

    def u32(self) -> int:
        return _U32(self.buf, self._take(4))[0]

    def raw(self, n: int) -> bytes:
        if n < 0:
            raise DemoError(f"negative length {n}", self.offset)
        start = self._take(n)
        return bytes(self.buf[start:start + n])

    def skip(self, n: int) -> None:
        self._take(n)

    def pos3(self) -> tuple[int, int, int]:
        """Three raw coords (i16, 1/8 units)."""
        return _POS(self.buf, self._take(6))

    # ---- strings --------------------------------------------------------

    def string(self) -> str:
        """NUL-terminated string, decoded latin-1 (Quake's high-bit "green" text kept)."""
        start = self.offset
        stop = self._find_nul(start)
        if stop < 0:
            raise DemoError("unterminated string", start)
        self.offset = stop + 1
        return bytes(self.buf[start:stop]).decode("latin-1")

    def _find_nul(self, start: int) -> int:
        buf = self.buf
        if isinstance(buf, memoryview):  # memoryview has no find(): search a copy of the rest
            stop = bytes(buf[start:self.end]).find(b"\0")
            return stop if stop < 0 else start + stop
        return buf.find(b"\0", start, self.end)

    # ---- scaled values --------------------------------------------------

    def coord(self) -> float:
        return self.i16() * COORD_SCALE

    def pos(self) -> tuple[float, float, float]:
        x, y, z = self.pos3()
        return x * COORD_SCALE, y * COORD_SCALE, z * COORD_SCALE

    def angle8(self) -> float:
        return self.i8() * ANGLE8_SCALE

    def angle16(self) -> float:
        return self.i16() * ANGLE16_SCALE
