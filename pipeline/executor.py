"""Where per-item work runs: in-process, a process pool, or Dask distributed.

All three are ``concurrent.futures.Executor``s, so callers only ever ``submit``.
Dask workers must see the same filesystem as the client (the warehouse and the
corpus), as on a cluster with a shared disk.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Literal

from .errors import PipelineError

ExecutorKind = Literal["process", "dask"]
#: thread pools of the numeric libraries, sized when a worker first imports them
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "POLARS_MAX_THREADS",
               "NUMBA_NUM_THREADS")


@contextmanager
def worker_threads(workers: int) -> Iterator[None]:
    """Workers started inside get ``cores // workers`` threads per library pool.

    Each library sizes its pool to every core by default: two workers on two cores
    then run four BLAS and four polars threads that fight (OpenBLAS spins while it
    waits), which measured 1.3x the CPU time of the same jobs with one thread each.
    Variables the user set are left alone; this process's pools are not touched.
    """
    n = str(max(1, (os.cpu_count() or 1) // max(workers, 1)))
    saved = {k: os.environ.get(k) for k in THREAD_VARS}
    for k in THREAD_VARS:
        os.environ.setdefault(k, n)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class InlineExecutor(Executor):
    """Runs each job at submit time: one worker, easy to debug and profile."""

    def submit(self, fn, /, *args, **kwargs) -> Future:  # type: ignore[override]
        fut: Future = Future()
        try:
            fut.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # noqa: BLE001 - delivered through the future
            fut.set_exception(exc)
        return fut


@dataclass(frozen=True)
class ExecutorSpec:
    kind: ExecutorKind = "process"
    workers: int | None = None  # None: one per core
    scheduler: str | None = None  # dask scheduler address; None: a LocalCluster

    @property
    def n_workers(self) -> int:
        return max(1, self.workers or os.cpu_count() or 1)


@contextmanager
def open_executor(spec: ExecutorSpec, n_jobs: int) -> Iterator[Executor]:
    """An executor sized for ``n_jobs`` jobs (tiny batches stay in-process)."""
    if spec.kind == "dask":
        with _dask(spec) as ex:
            yield ex
        return
    if spec.kind != "process":
        raise PipelineError(f"unknown executor {spec.kind!r} (process, dask)")
    workers = min(spec.n_workers, max(1, n_jobs))
    if workers == 1:
        yield InlineExecutor()
        return
    ctx = multiprocessing.get_context("spawn")
    with worker_threads(workers), ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
        yield ex


@contextmanager
def _dask(spec: ExecutorSpec) -> Iterator[Any]:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - dask is a declared dependency
        raise PipelineError("--executor dask needs dask[distributed] installed") from None
    if spec.scheduler:
        try:
            client = Client(spec.scheduler, timeout="10s")
        except OSError as exc:
            raise PipelineError(f"cannot reach dask scheduler {spec.scheduler}: {exc}") from None
        with client:
            yield client.get_executor()
        return
    with worker_threads(spec.n_workers):
        cluster = LocalCluster(n_workers=spec.n_workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None, silence_logs=40)
    with cluster, Client(cluster) as client:
        yield client.get_executor()
