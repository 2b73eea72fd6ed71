"""id's PACK archives (``.pak``): the directory, and one member's bytes on demand.

A pak is a header (``PACK``, directory offset, directory length) and a
directory of 64-byte entries (a NUL-padded 56-byte name, offset, length).
Every offset and length is checked against the file size before it is used;
an entry pointing past the end is reported and skipped, the other entries stay
usable. Members are read with one seek, never by loading the whole archive (a
retail ``pak0.pak`` is 180 MB).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from .errors import MapError
from .formats import PAK_ENTRY, PAK_HEADER, PAK_MAGIC, PAK_NAME

_HEADER = struct.Struct("<4sii")
_ENTRY = struct.Struct(f"<{PAK_NAME}sii")


@dataclass(frozen=True)
class Member:
    """One directory entry: ``name`` as stored (``maps/q2dm1.bsp``), where its bytes lie,
    and ``entry`` the absolute offset of the directory record itself."""

    name: str
    offset: int
    length: int
    entry: int


def read_directory(path: str | Path) -> tuple[list[Member], list[MapError]]:
    """The members of a pak and one error per entry that cannot be used.

    Raises :class:`MapError` when the header itself is unusable (wrong magic,
    directory out of range); then nothing of the pak can be trusted.
    """
    path = Path(path)
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(PAK_HEADER)
        if len(head) < PAK_HEADER:
            raise MapError(str(path), len(head), f"pak header needs {PAK_HEADER} bytes, file has {len(head)}")
        magic, dirofs, dirlen = _HEADER.unpack(head)
        if magic != PAK_MAGIC:
            raise MapError(str(path), 0, f"not a pak: magic {magic!r}, expected {PAK_MAGIC!r}")
        if dirofs < PAK_HEADER or dirlen < 0 or dirofs + dirlen > size:
            raise MapError(str(path), 4, f"directory ({dirofs}, {dirlen} bytes) lies outside the "
                                          f"{size}-byte file")
        errors = []
        if dirlen % PAK_ENTRY:
            errors.append(MapError(str(path), 8, f"directory length {dirlen} is not a multiple of "
                                                  f"{PAK_ENTRY}; the last {dirlen % PAK_ENTRY} bytes ignored"))
        fh.seek(dirofs)
        raw = fh.read(dirlen - dirlen % PAK_ENTRY)
    members = []
    for i in range(len(raw) // PAK_ENTRY):
        at = dirofs + i * PAK_ENTRY
        name_raw, offset, length = _ENTRY.unpack_from(raw, i * PAK_ENTRY)
        name = name_raw.split(b"\0", 1)[0].decode("latin-1")
        if offset < 0 or length < 0 or offset + length > size:
            errors.append(MapError(str(path), at, f"entry {name!r} ({offset}, {length} bytes) "
                                                   f"points past the end of the {size}-byte file"))
            continue
        members.append(Member(name, offset, length, at))
    return members, errors


def read_member(path: str | Path, member: Member) -> bytes:
    """The bytes of one member (re-checked: the file may have changed since listing)."""
    with Path(path).open("rb") as fh:
        fh.seek(member.offset)
        data = fh.read(member.length)
    if len(data) != member.length:
        raise MapError(str(path), member.entry, f"entry {member.name!r} ends at byte "
                                                f"{member.offset + len(data)}, not {member.offset + member.length}")
    return data
