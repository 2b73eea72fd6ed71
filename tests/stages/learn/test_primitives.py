"""Movement primitives: the same centroids, to the last bit, whatever the thread count."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import sklearn.cluster  # noqa: F401  (loaded, so a thread limit below reaches its OpenMP)
from threadpoolctl import threadpool_limits

from stages.learn.primitives import fit_primitives

# 3,000 rows: twelve of k-means' 256-row chunks, so two threads each sum a share
CODE = """
import numpy as np
from stages.learn.primitives import fit_primitives
x = np.random.default_rng(0).normal(size=(3000, 5)) * [3, 1, 200, 100, 50]
p, _ = fit_primitives(x, np.ones(len(x), bool), k=16, seed=0)
"""


def _fit(threads: int) -> np.ndarray:
    scope: dict = {}
    with threadpool_limits(threads):
        exec(CODE, scope)
    return scope["p"].centers


def test_the_centroids_do_not_depend_on_the_thread_count():
    """A fold's primitives fitted in the stage's process (every core) and in a pool worker
    (one thread) parted by 1e-13 before k-means ran on one OpenMP thread; ``bc_action``
    reads the centroids themselves, so its tables parted inline and in a pool."""
    one, two = _fit(1), _fit(2)
    assert np.array_equal(one, two), float(np.abs(one - two).max())


def test_a_pool_worker_fits_the_same_bits():
    """A fresh interpreter with one thread per library, as the executor starts its workers."""
    env = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"}
    import os

    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    out = subprocess.run([sys.executable, "-c", CODE + "print(p.centers.tobytes().hex())"],
                         capture_output=True, text=True, env=env, timeout=120, check=True)
    worker = np.frombuffer(bytes.fromhex(out.stdout.strip()), np.float64).reshape(16, 5)
    with threadpool_limits(2):
        here = _fit(2)
    assert np.array_equal(worker, here), float(np.abs(worker - here).max())
