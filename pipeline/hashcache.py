"""sha256 of files, remembered with what ``stat`` said of them, so an unchanged file is
read once, not on every run.

Every run checks files before it trusts them: the corpus (its hashes are the keys),
each cached item before it is reused, each version before it counts as cached. Hashing
them all read the warehouse's every byte on every run and every ``status`` (at 2,560
demos, 1.9 GB of items: 2.4 s a rerun). Like DVC's state database and git's index, an
entry keeps the file's (device, inode), size, mtime and ctime with its checksum. A
write through the file system moves the ctime and nothing sets it back (``utime`` sets
it to now), so a file changed in place is hashed again however its mtime is restored.
The run's own hard links move the ctime too: it remembers those files again with the
checksum it just checked (``remember``). A change below the file system (a flipped bit
on disk) is not seen: ``trust=False`` (``--verify``) hashes every byte.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .keys import file_sha256

FORMAT = 2  # 1: (path, size, mtime) -> sha256


class HashCache:
    """(device, inode) -> size, mtime_ns, ctime_ns, sha256 (and the path, for ``prune``),
    persisted in ``path``; ``trust=False`` hashes every file it is asked about."""

    def __init__(self, path: Path, trust: bool = True) -> None:
        self.path, self.trust = path, trust
        try:
            data = json.loads(path.read_text())
            self._data: dict[str, list] = data["files"] if data.get("format") == FORMAT else {}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            self._data = {}
        self._dirty = False

    def sha256(self, p: Path) -> tuple[str, int]:
        """(sha256, size) of the file ``p``; read only when it changed since it was hashed."""
        st = os.stat(p)
        key = f"{st.st_dev}:{st.st_ino}"
        hit = self._data.get(key)
        if (self.trust and hit and hit[0] == st.st_size and hit[1] == st.st_mtime_ns
                and hit[2] == st.st_ctime_ns):
            return hit[3], st.st_size
        sha = file_sha256(p)
        self._store(key, st, sha, p)
        return sha, st.st_size

    def holds(self, p: Path, sha256: str) -> bool:
        """``p`` is a file with checksum ``sha256`` (False when it is gone)."""
        try:
            return self.sha256(p)[0] == sha256
        except OSError:
            return False

    def remember(self, p: Path, sha256: str) -> None:
        """``p`` holds ``sha256``, as this run just wrote or checked it (its ctime moved
        since: a hard link to it was made)."""
        st = os.stat(p)
        self._store(f"{st.st_dev}:{st.st_ino}", st, sha256, p)

    def _store(self, key: str, st: os.stat_result, sha: str, p: Path) -> None:
        self._data[key] = [st.st_size, st.st_mtime_ns, st.st_ctime_ns, sha, str(p)]
        self._dirty = True

    def prune(self) -> int:
        """Drop the entries of files that are gone (``pipeline gc``); returns how many."""
        gone = []
        for key, entry in self._data.items():
            try:
                st = os.stat(entry[4])
                alive = f"{st.st_dev}:{st.st_ino}" == key
            except (OSError, IndexError, TypeError):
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
            tmp.unlink(missing_ok=True)
        self._dirty = False
