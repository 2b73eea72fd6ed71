"""Drop stale compiled decoders before numba loads them.

numba's on-disk cache (``cache=True``) is keyed by the source file of each
compiled function, but the constants it freezes into the machine code come
from other modules too (``protocol.py``'s message numbers and flag bits,
``delta.py``'s field positions). Edit one of those and numba would go on
loading code compiled with the old values. So the compiled modules import
this first: it hashes every source the compiled code depends on and, when
that hash differs from the one stored beside the cache, deletes the cache
files of the compiled modules, which numba then rebuilds.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

_HERE = Path(__file__).resolve().parent
#: sources whose values end up inside compiled code
SOURCES = ("protocol.py", "delta.py", "bytereader.py", "fastwire.py", "dm2_fast.py", "mvd2_fast.py",
           "mvd_messages.py", "fastevents.py", "tablekernels.py", "jitcache.py")
#: modules with ``@njit(cache=True)`` functions
COMPILED = ("fastwire", "dm2_fast", "mvd2_fast", "tablekernels")
STAMP = "jit-sources.sha256"


def sources_digest(folder: Path = _HERE) -> str:
    h = hashlib.sha256()
    for name in SOURCES:
        h.update(name.encode() + b"\0" + (folder / name).read_bytes())
    return h.hexdigest()


def drop_if_stale(folder: Path = _HERE) -> bool:
    """Delete the compiled modules' cache files if the sources changed; True if it did.

    Only numba's default place is looked after (``__pycache__`` beside the sources);
    a cache moved elsewhere with ``NUMBA_CACHE_DIR`` is not checked."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    cache = folder / "__pycache__"
    stamp = cache / STAMP
    digest = sources_digest(folder)
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    dropped = False
    for stem in COMPILED:
        for f in list(cache.glob(f"{stem}.*.nbi")) + list(cache.glob(f"{stem}.*.nbc")):
            f.unlink(missing_ok=True)
            dropped = True
    try:
        cache.mkdir(exist_ok=True)
        tmp = cache / f"{STAMP}.{os.getpid()}.tmp"
        tmp.write_text(digest)
        tmp.replace(stamp)
    except OSError:  # a read-only install: numba cannot cache there either
        pass
    return dropped


drop_if_stale()
