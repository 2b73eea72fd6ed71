"""One writer per warehouse: an advisory ``flock`` on ``<warehouse>/.lock``.

The kernel drops the lock when the holder dies (even by SIGKILL), so a killed
run never leaves the warehouse locked.
"""

from __future__ import annotations

import fcntl
import os
import time
from contextlib import contextmanager
from pathlib import Path
from collections.abc import Iterator

from .errors import PipelineError


@contextmanager
def warehouse_lock(path: Path, wait_s: float = 0.0) -> Iterator[None]:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
                    raise PipelineError(
                        f"warehouse {path.parent} is in use by another run (pid {holder}); "
                        "wait for it or pass --wait SECONDS") from None
                time.sleep(0.2)
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        os.close(fd)
