"""Where the demos' maps are: loose ``.bsp`` files and ``maps/<name>.bsp`` inside ``.pak``s.

The files come from the run's ``--maps`` folders (the framework lists every
``*.bsp`` and ``*.pak`` under them, in discovery order). For each map name the
first hit wins, in this order:

1. a loose file ``.../maps/<name>.bsp`` (a game folder's own layout);
2. a loose file ``<name>.bsp`` anywhere else;
3. the entry ``maps/<name>.bsp`` of a pak, paks in discovery order (within a
   pak, its first such entry, as Quake II's lookup does).

Loose files come first so a map you unpacked or rebuilt wins over the pak it
came from. Names match case-insensitively (Windows-made paks and folders mix
cases). Pak directories are read only while a name is still missing, and a
pak's members are never read here: only the maps a demo names are read at all.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from .errors import MapError
from .pak import Member, read_directory, read_member


@dataclass(frozen=True)
class Source:
    """One map's bytes on disk: a loose file, or ``member`` of the pak at ``path``."""

    map: str
    path: Path
    member: Member | None = None

    @property
    def base(self) -> int:
        """Absolute offset of the map's first byte in ``path``."""
        return self.member.offset if self.member else 0

    @property
    def member_name(self) -> str | None:
        return self.member.name if self.member else None

    def read(self) -> bytes:
        return read_member(self.path, self.member) if self.member else self.path.read_bytes()


def _key(name: str) -> str:
    return name.replace("\\", "/").lower()


def locate(names: Iterable[str], files: Sequence[str | Path]) -> tuple[dict[str, Source], list[MapError]]:
    """The source of each map name found among ``files``, and the faults of the paks opened.

    ``names`` are the demos' map names (``q2dm1``); ``files`` are ``.bsp`` and
    ``.pak`` paths in discovery order. A name found nowhere is simply absent.
    """
    wanted = {_key(n): n for n in names if n}
    paths = [Path(p) for p in files]
    found: dict[str, Source] = {}
    loose = [p for p in paths if p.suffix.lower() == ".bsp"]
    for in_maps in (True, False):  # 1. .../maps/<name>.bsp, 2. <name>.bsp
        for p in loose:
            k = _key(p.stem)
            if k in wanted and wanted[k] not in found and (p.parent.name.lower() == "maps") == in_maps:
                found[wanted[k]] = Source(wanted[k], p)
    errors: list[MapError] = []
    for p in (p for p in paths if p.suffix.lower() == ".pak"):  # 3. paks
        if len(found) == len(wanted):
            break
        try:
            members, bad = read_directory(p)
        except MapError as exc:
            errors.append(exc)
            continue
        errors.extend(bad)
        for m in members:
            k = _key(m.name)
            if k.startswith("maps/") and k.endswith(".bsp"):
                name = wanted.get(k[5:-4])
                if name is not None and name not in found:
                    found[name] = Source(name, p, m)
    return found, errors
