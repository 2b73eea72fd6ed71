"""One numba cache per version of the sources the compiled decoders depend on.

numba's on-disk cache (``cache=True``) is keyed by the source file of each
compiled function, but the constants it freezes into the machine code come
from other modules too (``protocol.py``'s message numbers and flag bits,
``delta.py``'s field positions). Edit one of those and numba would go on
loading code compiled with the old values. So the compiled modules import this
first: it points numba's cache at a folder named by a hash of every source the
compiled code depends on. Code built from other sources (an older checkout, or
a process that imported the old files before an edit and compiles later) lives
in another folder and is never loaded; a changed source costs one recompile
(about 20 s). numba's cache folder is one per process, so ``stages/learn/ng_kernels.py``
caches there too (its code depends on its own source only, and recompiles in a
few seconds after such an edit).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
from pathlib import Path

import numba

_HERE = Path(__file__).resolve().parent
#: sources whose values end up inside compiled code
SOURCES = ("protocol.py", "protocol_mvd.py", "delta.py", "bytereader.py", "fastwire.py",
           "fastmessages.py", "fastevents.py", "dm2/scan.py", "mvd2/scan.py", "mvd2/wire.py",
           "mvd2/messages.py", "tablekernels.py", "jitcache.py")
PREFIX = "q2imitate-jit-"
KEEP_DAYS = 7  # caches of other source versions unused this long are deleted


def sources_digest(folder: Path = _HERE) -> str:
    h = hashlib.sha256()
    for name in SOURCES:
        h.update(name.encode() + b"\0" + (folder / name).read_bytes())
    return h.hexdigest()[:16]


def cache_dir(folder: Path = _HERE, environ=os.environ) -> Path:
    """``<base>/q2imitate-jit-<digest>``; the base is ``NUMBA_CACHE_DIR`` if the user set it, else
    ``__pycache__`` beside the sources (a worker inherits the parent's choice)."""
    env = environ.get("NUMBA_CACHE_DIR")
    if env and Path(env).name.startswith(PREFIX):  # chosen by this module in a parent process
        base = Path(env).parent
    else:
        base = Path(env) if env else folder / "__pycache__"
    return base / f"{PREFIX}{sources_digest(folder)}"


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            return True
    except OSError:
        return False


def use_cache_for_these_sources(folder: Path = _HERE) -> Path | None:
    """Point numba (this process and the workers it starts) at ``cache_dir``; None, and
    numba's own choice, if neither that nor a per-user fallback can be written."""
    path = cache_dir(folder)
    if not _writable(path):  # a read-only install: this user's cache folder
        path = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "q2imitate" / path.name
        if not _writable(path):
            return None
    numba.config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"] = str(path)
    try:
        os.utime(path)  # in use: not pruned below
        _prune(path, folder)
    except OSError:
        pass
    return path


def _prune(path: Path, folder: Path) -> None:
    """Delete caches of other source versions unused for KEEP_DAYS, and the files numba
    kept beside the sources before this module existed (never loaded now)."""
    cutoff = time.time() - KEEP_DAYS * 86400
    for old in path.parent.glob(f"{PREFIX}*"):
        if old != path and old.stat().st_mtime < cutoff:
            shutil.rmtree(old, ignore_errors=True)
    for pycache in (folder / "__pycache__", folder.parent / "__pycache__"):
        for f in [*pycache.glob("*.nbi"), *pycache.glob("*.nbc"), pycache / "jit-sources.sha256"]:
            f.unlink(missing_ok=True)
        for d in pycache.glob("jit-*"):
            shutil.rmtree(d, ignore_errors=True)


use_cache_for_these_sources()
