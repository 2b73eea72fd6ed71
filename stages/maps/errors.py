"""The one error every map reader raises: which file, which byte, what is wrong."""

from __future__ import annotations


class MapError(Exception):
    """A map file cannot be read at ``offset``.

    ``path`` is the file on disk (a ``.bsp`` or the ``.pak`` holding it),
    ``member`` the pak entry when there is one, and ``offset`` the absolute
    byte offset in ``path`` (so ``xxd -s OFFSET PATH`` shows the fault).
    """

    def __init__(self, path: str, offset: int, message: str, member: str | None = None) -> None:
        where = f"{path}:{member}" if member else str(path)
        super().__init__(f"{where}: {message} (at byte {offset})")
        self.path = str(path)
        self.member = member
        self.offset = int(offset)
        self.message = message
