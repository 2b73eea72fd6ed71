"""sha256 of files, remembered with what ``stat`` said of them, so an unchanged file is
read once, not on every run.

Every run checks files before it trusts them: the corpus (its hashes are the keys),
each cached item before it is reused, each version before it counts as cached. Hashing
them all read the warehouse's every byte on every run and every ``status`` (at 2,560
demos, 1.9 GB of items: 2.4 s a rerun). Like DVC's state database and git's index, an
entry keeps the file's (device, inode), size, mtime and ctime with its checksum. A
write through the file system moves the ctime and nothing sets it back (``utime`` sets
it to now), so a file changed in place is hashed again however its mtime is restored.
The run's own hard links move the ctime too: ``remember`` keeps the files a run wrote or
linked with the checksum it took, if they are still as it knew them. A stat taken too soon
after a change is not trusted (``RACY_NS``). A change below the file system (a flipped bit on disk) is not
seen: ``trust=False`` (``--verify``) hashes every byte.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path
from typing import Any

from .keys import file_sha256

FORMAT = 2  # 1: (path, size, mtime) -> sha256


#: a stat taken this soon after the file's last change may not show a change made right
#: after it (the clock the file system stamps with ticks this coarsely; whole seconds where
#: its stamps are whole seconds): such an entry is not trusted, as git treats a "racily
#: clean" file
RACY_NS, RACY_COARSE_NS = 50_000_000, 2_000_000_000
SIZE, MTIME, CTIME, SHA, PATH, SEEN = range(6)  # an entry; SEEN: when its stat was taken


class HashCache:
    """(device, inode) -> size, mtime_ns, ctime_ns, sha256, path (for ``prune``) and when
    that was seen, persisted in ``path``; ``trust=False`` hashes every file it is asked
    about."""

    def __init__(self, path: Path, trust: bool = True) -> None:
        self.path, self.trust = path, trust
        try:
            data = json.loads(path.read_text())
            files = data["files"] if data.get("format") == FORMAT else {}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            files = {}
        self._data: dict[str, Any] = files if isinstance(files, dict) else {}
        self._dirty = False

    def sha256(self, p: Path) -> tuple[str, int]:
        """(sha256, size) of the file ``p``; read only when it changed since it was hashed
        (stat first, then read: a change while it is read shows in the next stat)."""
        seen = time.time_ns()
        st = os.stat(p)
        hit = self._data.get(_key(st))
        if self.trust and _valid(hit) and _unchanged(hit, st) and not _racy(hit):
            return hit[SHA], st.st_size
        sha = file_sha256(p)
        self._store(st, sha, p, seen)
        return sha, st.st_size

    def holds(self, p: Path, sha256: str) -> bool:
        """``p`` is a file with checksum ``sha256`` (False when it is gone)."""
        try:
            return self.sha256(p)[0] == sha256
        except OSError:
            return False

    def remember(self, p: Path, sha256: str, then: tuple[int, int, int] | None = None,
                 linked: bool = False) -> None:
        """``p`` holds ``sha256`` as this run knew it: ``then`` (inode, size, mtime_ns) when
        it wrote the file, else the entry of the file's last check, which must exist. A file
        the run ``linked`` since (a hard link moves the ctime) may differ from that in its
        ctime only; any other file in nothing. Otherwise it is forgotten: hashed again when
        next asked about (so is a file with no record to compare with)."""
        seen = time.time_ns()
        st = os.stat(p)
        key, old = _key(st), self._data.get(_key(st))
        if then is not None:
            kept = tuple(then) == (st.st_ino, st.st_size, st.st_mtime_ns)
        elif not _valid(old) or old[SHA] != sha256:
            kept = False
        else:
            kept = (old[SIZE], old[MTIME]) == (st.st_size, st.st_mtime_ns) and (
                linked or old[CTIME] == st.st_ctime_ns)
            if kept and not linked:
                seen = old[SEEN]  # (unchanged since that stat: no later than it)
        if kept:
            self._store(st, sha256, p, seen)
        elif key in self._data:
            del self._data[key]
            self._dirty = True

    def _store(self, st: os.stat_result, sha: str, p: Path, seen: int) -> None:
        if st.st_ino:  # (a file system without inode numbers: nothing to know a file by)
            self._data[_key(st)] = [st.st_size, st.st_mtime_ns, st.st_ctime_ns, sha,
                                    os.path.abspath(p), seen]
            self._dirty = True

    def prune(self) -> int:
        """Drop the entries of files that are gone (``pipeline gc``); returns how many."""
        gone = []
        for key, entry in self._data.items():
            try:
                alive = _valid(entry) and _key(os.stat(entry[PATH])) == key
            except (OSError, ValueError, TypeError):
                alive = False
            if not alive:
                gone.append(key)
        for key in gone:
            del self._data[key]
        self._dirty = self._dirty or bool(gone)
        return len(gone)

    def save(self) -> None:
        """Write the entries (atomically; where the warehouse is read-only, not at all:
        what is not saved is only hashed again)."""
        if not self._dirty:
            return
        tmp = self.path.with_suffix(f".{os.getpid()}.tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(json.dumps({"format": FORMAT, "files": self._data}))
            tmp.replace(self.path)
        except OSError:
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)
        self._dirty = False


def checksum(p: Path, hashes: HashCache | None) -> str:
    """sha256 of the file ``p``: as ``hashes`` remember it, or (None) read now."""
    return hashes.sha256(p)[0] if hashes is not None else file_sha256(p)


def _key(st: os.stat_result) -> str:
    return f"{st.st_dev}:{st.st_ino}"


def _valid(entry: Any) -> bool:
    """An entry as ``_store`` makes them (the file is shared: it may hold anything)."""
    return (isinstance(entry, list) and len(entry) == 6 and isinstance(entry[SHA], str)
            and isinstance(entry[PATH], str)
            and all(isinstance(entry[k], int) for k in (SIZE, MTIME, CTIME, SEEN)))


def _unchanged(entry: list, st: os.stat_result) -> bool:
    return (entry[SIZE], entry[MTIME], entry[CTIME]) == (st.st_size, st.st_mtime_ns, st.st_ctime_ns)


def _racy(entry: list) -> bool:
    """The entry's stat came too soon after the file's last change to rule out a later one
    in the same tick of the file system's clock."""
    coarse = entry[CTIME] % 1_000_000_000 == 0 and entry[MTIME] % 1_000_000_000 == 0
    return entry[SEEN] - entry[CTIME] < (RACY_COARSE_NS if coarse else RACY_NS)
