"""Where per-item work runs: in this process with a pool of others, or Dask distributed.

Both are ``concurrent.futures.Executor``s, so callers only ever ``submit``, and wait
through ``as_completed`` or ``Future.result`` (where this process takes its share).
Dask workers must see the same filesystem as the client (the warehouse and the
corpus), as on a cluster with a shared disk.
"""

from __future__ import annotations

import functools
import importlib
import multiprocessing
import os
import queue
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import BrokenExecutor, CancelledError, Executor, Future, ProcessPoolExecutor
from concurrent.futures import as_completed as futures_as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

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


#: a pool process holds two jobs at once (one running, the next queued behind it) while
#: the jobs here take less than this, one otherwise. Handing a job over takes this
#: process's GIL, which the jobs it runs hold for up to the switch interval (5 ms) at a
#: time: too long a wait between jobs of ~20 ms (ingest's demos), nothing beside jobs of
#: seconds, where a job queued behind another may wait there while this process is free
#: (evaluate, with two held: 27.2 s against 21.7 s on the plain pool, in one run)
SHORT_JOB_S = 0.25

#: what a pool process's first job costs beyond the job (a fresh interpreter importing
#: and loading the stage's code: 1.5-2.5 s measured for ingest and cluster)
COLD_START_S = 2.0


class _Job(NamedTuple):
    future: Future
    fn: Callable[..., Any]
    args: tuple
    kwargs: dict


class SharedPool(Executor):
    """This process and up to ``processes`` pool processes, taking jobs in submission order.

    A pool process must import and load the stage's code before its first job, so a
    pool made a short batch slower than running it here (9 demos: 2.5 s against 1.0 s;
    cluster on the shared corpus: 3.2 s against 0.7 s). So jobs wait until someone
    takes them: jobs run only while someone waits (``as_completed``, ``Future.result``;
    one thread at a time), and the caller then runs the next one itself. A thread
    starts the pool, and hands jobs to it until it has been handed as many as it has
    processes (each one's first job pays for its imports), only while that looks worth
    a cold start (``cold_start_s``): while this process's first job has run longer than
    that (its own time pays for this process's imports too, so it says nothing once
    done), or while the jobs waiting, at the pace of the latest job here (or of the
    one running, if longer), would keep this process busy longer. After that, a free
    pool process takes the next job; each holds one at a time, two if they are short
    (``SHORT_JOB_S``). A pool that breaks (a
    process killed) fails the jobs it held; the rest run here. Jobs nobody waited for
    are cancelled at shutdown, and a pool that was handed none is stopped, not waited
    for. Unlike a plain pool, a job run here needs no pickling, and a job that crashes
    the interpreter takes this process with it (as with one worker).
    """

    def __init__(self, processes: int = 0, cold_start_s: float = COLD_START_S) -> None:
        self._processes, self._cold_s = processes, cold_start_s
        self._cond = threading.Condition()  # guards what follows
        self._waiting: deque[_Job] = deque()
        self._closing = False
        self._ready_n = 0  # pool processes ready (imported; none once the pool broke)
        self._in_pool = 0  # jobs handed to the pool and not ended
        self._sent = 0  # jobs handed to the pool
        self._here_n = 0  # jobs run here
        self._first_s = self._last_s = 0.0  # the first one's seconds; the latest other one's
        self._since: float | None = None  # when the job running here began
        self._modules: list[str] = []  # what the jobs need imported (from the first one)
        self._pool: ProcessPoolExecutor | None = None
        self._feeder: threading.Thread | None = None
        self._threads = max(1, (os.cpu_count() or 1) // (processes + 1))  # per library, each
        self._limits: Any = None  # this process's, while the pool runs (False: none set)

    # -- the Executor interface ---------------------------------------------
    def submit(self, fn, /, *args, **kwargs) -> Future:  # type: ignore[override]
        fut = _Future(self)
        with self._cond:
            if self._closing:
                raise RuntimeError("cannot schedule new futures after shutdown")
            self._waiting.append(_Job(fut, fn, args, kwargs))
            self._cond.notify_all()
        return fut

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        with self._cond:
            self._closing = True
            left, self._waiting = list(self._waiting), deque()
            self._cond.notify_all()
        for job in left:
            job.future.cancel()
        if self._feeder is not None:
            self._feeder.join()
        if self._pool is not None:
            if not self._sent:  # (still importing, maybe: nothing to wait for)
                _terminate(self._pool)
            self._pool.shutdown(wait=wait, cancel_futures=True)
        if self._limits:
            self._limits.restore_original_limits()

    def as_completed(self, futures: Iterable[Future]) -> Iterator[Future]:
        """Each of ``futures`` once done, running waiting jobs here meanwhile."""
        pending = set(futures)
        done: queue.SimpleQueue[Future] = queue.SimpleQueue()
        for f in pending:
            f.add_done_callback(done.put)  # (at once if done; else from where it ends)
        for _ in range(len(pending)):
            while True:
                try:
                    f = done.get_nowait()
                    break
                except queue.Empty:
                    pass
                if not self._run_one():
                    try:  # (a job the feeder gives back is seen within the timeout)
                        f = done.get(timeout=0.1)
                        break
                    except queue.Empty:
                        pass
            yield f

    # -- this process's share -------------------------------------------------
    def _run_one(self) -> bool:
        """Run the next waiting job here; False if none is waiting."""
        with self._cond:
            if not self._waiting:
                return False
            job = self._waiting.popleft()
            if self._feeder is None and self._processes:
                self._modules = _modules_of(job)
                self._feeder = threading.Thread(target=self._feed, name="pool feeder", daemon=True)
                self._feeder.start()
            if not job.future.set_running_or_notify_cancel():
                return True
            self._since = time.perf_counter()
            share = self._pool is not None and self._limits is None and not _sizes_chosen()
        if share:  # (here: OpenMP's thread count is the calling thread's)
            self._limits = _limit_loaded(self._threads) or False
        try:
            result = job.fn(*job.args, **job.kwargs)
        except BaseException as exc:  # delivered through the future (and Ctrl-C goes on)
            job.future.set_exception(exc)
            if not isinstance(exc, Exception):
                raise
        else:
            job.future.set_result(result)
        finally:
            with self._cond:
                took = time.perf_counter() - self._since
                if self._here_n:
                    self._last_s = took
                else:
                    self._first_s = took
                self._here_n += 1
                self._since = None
                self._cond.notify_all()
        return True

    def _worth_a_cold_start(self) -> bool:
        """(Holding the lock.) Whether the jobs waiting, at this process's pace, would take
        longer than a pool process's first job costs."""
        if not self._waiting:
            return False
        running = time.perf_counter() - self._since if self._since is not None else 0.0
        if self._here_n == 0:  # the first job, running
            return running > self._cold_s
        if self._here_n == 1 and self._since is None:  # only the first one's time: no pace
            return False
        return max(self._last_s, running) * len(self._waiting) > self._cold_s

    # -- the pool's share (the feeder thread) -----------------------------------
    def _feed(self) -> None:
        """Start the pool once worth it; then hand the next waiting job to each of its
        processes as it becomes free (to one that has done none only while worth it)."""
        with self._cond:
            while not (self._closing or self._worth_a_cold_start()):
                self._cond.wait(0.1)  # (the pace moves with time, not only on notify)
            if self._closing:
                return
        self._start()
        while True:
            with self._cond:
                while not (self._closing or (self._waiting and self._in_pool < self._room() and (
                        self._sent >= self._processes or self._worth_a_cold_start()))):
                    self._cond.wait(0.1)
                if self._closing:
                    return
                job = self._waiting.popleft()
                if job.future.cancelled():
                    continue
                self._in_pool += 1
            try:
                sent = self._pool.submit(job.fn, *job.args, **job.kwargs)
            except Exception:  # the pool broke: this job and the rest run here
                with self._cond:
                    self._waiting.appendleft(job)
                    self._in_pool -= 1
                    self._cond.notify_all()
                return
            with self._cond:
                self._sent += 1
            if job.future.set_running_or_notify_cancel():
                sent.add_done_callback(functools.partial(self._relay, job.future))
            else:
                sent.cancel()
                sent.add_done_callback(self._ended)

    def _room(self) -> int:
        """(Holding the lock.) How many jobs the pool may hold now."""
        short = self._here_n >= 2 and self._last_s < SHORT_JOB_S
        return self._ready_n * (2 if short else 1)

    def _start(self) -> None:
        """The pool processes, each with its share of the cores for the numeric libraries
        and, first, the modules the jobs need imported (how it tells it is ready)."""
        self._pool = ProcessPoolExecutor(self._processes, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_init_process, initargs=(self._threads,))
        for _ in range(self._processes):
            self._pool.submit(_import, self._modules).add_done_callback(self._ready)

    def _ready(self, done: Future) -> None:
        """(In the pool's thread.) A pool process has imported what the jobs need."""
        with self._cond:
            if not _broke(done):
                self._ready_n += 1
            self._cond.notify_all()

    def _ended(self, sent: Future) -> None:
        """(In the pool's thread.) A job handed to the pool ended; if the pool broke, it
        takes no more."""
        with self._cond:
            self._in_pool -= 1
            if _broke(sent):
                self._ready_n = 0
            self._cond.notify_all()

    def _relay(self, fut: Future, sent: Future) -> None:
        """(In the pool's thread.) A pool job's outcome into the future the caller holds."""
        exc = CancelledError() if sent.cancelled() else sent.exception()
        if exc is None:
            fut.set_result(sent.result())
        else:
            fut.set_exception(exc)
        self._ended(sent)


def _broke(done: Future) -> bool:
    return not done.cancelled() and isinstance(done.exception(), BrokenExecutor)


def _init_process(threads: int) -> None:
    """(In a new pool process, before any job.) ``threads`` threads per numeric library:
    each sizes its pool to every core by default, and processes side by side then run
    more threads than there are cores (two workers with full pools measured 1.3x the CPU
    time). Variables the user set are left alone; the libraries not loaded yet read the
    environment, those loaded (by a main module imported again here) are told."""
    if not _sizes_chosen():
        _limit_loaded(threads)
    for k in THREAD_VARS:
        os.environ.setdefault(k, str(threads))


def _sizes_chosen() -> bool:
    return any(k in os.environ for k in THREAD_VARS)


def _limit_loaded(threads: int) -> Any:
    """The BLAS and OpenMP pools loaded in this process (for the calling thread) cut to
    ``threads``; the limits (to restore) or None.

    This process's own, while a pool runs beside it: measured on evaluate's folds on the
    shared corpus, its first fold took 4.2-5.3 s with both cores' threads and 3.1-3.4 s
    with one, beside a pool process (the stage: 20.4-23.7 s against 17.5-18.7 s)."""
    if "numpy" not in sys.modules:
        return None
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None
    return threadpool_limits(threads)


def _modules_of(job: _Job) -> list[str]:
    """The modules of a job's function and of its arguments' types."""
    things = [job.fn, *map(type, job.args), *map(type, job.kwargs.values())]
    return sorted({m for m in (getattr(t, "__module__", None) for t in things) if isinstance(m, str)})


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop a pool's processes now (``terminate_workers`` from Python 3.14 on)."""
    stop = getattr(pool, "terminate_workers", None)
    if stop is not None:
        stop()
        return
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.terminate()


def _import(modules: list[str]) -> None:
    for name in modules:
        importlib.import_module(name)


class _Future(Future):
    """A future of a ``SharedPool``: waiting for it runs waiting jobs here."""

    def __init__(self, pool: SharedPool) -> None:
        super().__init__()
        self._pool = pool

    def result(self, timeout: float | None = None) -> Any:
        if timeout is None:
            for _ in self._pool.as_completed([self]):
                pass
        return super().result(timeout)

    def exception(self, timeout: float | None = None) -> BaseException | None:
        if timeout is None:
            for _ in self._pool.as_completed([self]):
                pass
        return super().exception(timeout)


def as_completed(futures: Iterable[Future]) -> Iterator[Future]:
    """``concurrent.futures.as_completed``; for the futures of a ``SharedPool``, its own
    (which runs waiting jobs here meanwhile)."""
    futures = list(futures)
    ours = [f for f in futures if isinstance(f, _Future)]
    if ours:
        pools = {f._pool for f in ours}
        if len(pools) > 1 or len(ours) != len(futures):  # (the others' jobs would never run)
            raise ValueError("as_completed: futures of one SharedPool only")
        return pools.pop().as_completed(futures)
    return futures_as_completed(futures)


@dataclass(frozen=True)
class ExecutorSpec:
    kind: ExecutorKind = "process"
    workers: int | None = None  # None: one per core (this process is one of them)
    scheduler: str | None = None  # dask scheduler address; None: a LocalCluster
    cold_start_s: float = COLD_START_S  # SharedPool's (0: a pool for any batch)

    @property
    def n_workers(self) -> int:
        return max(1, self.workers or os.cpu_count() or 1)


@contextmanager
def open_executor(spec: ExecutorSpec, n_jobs: int) -> Iterator[Executor]:
    """An executor of at most ``spec.n_workers`` processes for ``n_jobs`` jobs: this one
    and, when the jobs are worth it, a pool of the others."""
    if spec.kind == "dask":
        with _dask(spec) as ex:
            yield ex
        return
    if spec.kind != "process":
        raise PipelineError(f"unknown executor {spec.kind!r} (process, dask)")
    with SharedPool(min(spec.n_workers, max(1, n_jobs)) - 1, spec.cold_start_s) as ex:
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

