"""The shared pool: this process takes its share of the jobs, a pool only when worth it."""

from __future__ import annotations

import os
import time
from concurrent.futures.process import BrokenProcessPool

import pytest

from pipeline.executor import ExecutorSpec, SharedPool, as_completed, open_executor


def pid_after(seconds: float, k: int) -> tuple[int, int]:
    """(k, the pid of the process that ran the job) after ``seconds``."""
    time.sleep(seconds)
    return k, os.getpid()


def span(seconds: float, k: int) -> tuple[int, int, float, float]:
    """(k, pid, when the job began, when it ended) of a job of ``seconds``."""
    t0 = time.time()
    time.sleep(seconds)
    return k, os.getpid(), t0, time.time()


def fail(k: int) -> None:
    raise ValueError(f"job {k} fails")


def die(parent: int) -> int:
    """Kills the pool process it runs in; in the parent, returns its pid after 0.2 s."""
    if os.getpid() != parent:
        os._exit(3)
    time.sleep(0.2)
    return os.getpid()


def test_a_short_batch_runs_here_and_starts_no_pool():
    """Jobs whose waiting work never reaches a pool process's cold start run in this
    process, in order, and no process is started (with ProcessPoolExecutor, both would
    have been spawned for them)."""
    with SharedPool(2, cold_start_s=5.0) as ex:
        futs = [ex.submit(pid_after, 0.01, k) for k in range(6)]
        got = [f.result() for f in futs]
        assert ex._pool is None
    assert got == [(k, os.getpid()) for k in range(6)]


def wait_until(pred, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.02)


def test_a_long_batch_is_shared_with_the_pool_and_every_result_comes_back():
    """Jobs of 0.3 s with 4.5 s of them waiting: the pool starts after the second job
    here (the first one's time says nothing), its process takes some jobs, this process
    goes on taking others, and every job's result comes back once, through as_completed."""
    with SharedPool(1, cold_start_s=0.5) as ex:
        futs = {ex.submit(pid_after, 0.3, k): k for k in range(16)}
        got = {}
        for fut in as_completed(futs):
            k, pid = fut.result()
            assert k == futs[fut] and k not in got
            got[k] = pid
    assert sorted(got) == list(range(16))
    here = [k for k, pid in got.items() if pid == os.getpid()]
    assert {0, 1} <= set(here)  # the first jobs ran here, before any pool existed
    assert len(here) < 16, got  # the pool took some


def test_a_long_first_job_starts_the_pool_while_it_runs():
    """A first job here that has taken longer than a cold start, with jobs waiting,
    starts the pool before it ends: a pool process begins a job while it still runs."""
    with SharedPool(1, cold_start_s=0.3) as ex:
        futs = [ex.submit(span, 4.0, 0)] + [ex.submit(span, 0.5, k) for k in range(1, 4)]
        got = [f.result() for f in futs]
    first_end = got[0][3]
    assert got[0][1] == os.getpid()
    assert any(pid != os.getpid() and began < first_end for _, pid, began, _ in got[1:]), got


def test_a_cold_process_gets_no_job_once_the_waiting_work_is_short():
    """A long first job starts the pool; once its process is ready, the jobs that come
    are short (1 s in all, less than a cold start at their pace): it is handed none of
    them, since its first job would end after this process has done them all."""
    with SharedPool(1, cold_start_s=1.5) as ex:
        first = ex.submit(pid_after, 2.5, 0)
        ex.submit(pid_after, 0.0, -1).cancel()  # (waiting, so the pool starts; never sent)
        assert first.result()[1] == os.getpid()
        assert ex._pool is not None  # (it ran longer than a cold start)
        wait_until(lambda: ex._ready_n == 1)  # the pool's process has imported
        rest = [ex.submit(pid_after, 0.05, k) for k in range(1, 21)]
        pids = {f.result()[1] for f in rest}
        assert ex._sent == 0
    assert pids == {os.getpid()}


def test_errors_come_back_through_the_futures_from_here_and_from_the_pool():
    with SharedPool(1, cold_start_s=0.0) as ex:
        slow = [ex.submit(pid_after, 0.2, k) for k in range(4)]
        bad = [ex.submit(fail, k) for k in range(4)]
        for k, f in enumerate(bad):
            with pytest.raises(ValueError, match=f"job {k} fails"):
                f.result()
        assert [f.result()[0] for f in slow] == list(range(4))


def test_a_killed_pool_process_fails_its_job_and_the_rest_run_here():
    """A job that kills its pool process fails with BrokenProcessPool (and so does the
    one queued behind it there); the jobs after them still run, in this process, and
    the shutdown does not hang."""
    parent = os.getpid()
    with SharedPool(1, cold_start_s=0.0) as ex:
        futs = [ex.submit(pid_after, 0.3, 0)] + [ex.submit(die, parent) for _ in range(20)]
        outcomes = []
        for f in futs[1:]:
            try:
                outcomes.append(f.result())
            except BrokenProcessPool:
                outcomes.append("broken")
    assert 1 <= outcomes.count("broken") <= 2  # the pool got jobs and died of the first
    assert outcomes.count(parent) == len(outcomes) - outcomes.count("broken")  # the rest: here


def test_open_executor_is_this_process_alone_for_one_worker_or_one_job():
    for spec, jobs in ((ExecutorSpec("process", 1), 8), (ExecutorSpec("process", 4), 1)):
        with open_executor(spec, jobs) as ex:
            assert isinstance(ex, SharedPool) and ex._processes == 0
            assert ex.submit(pid_after, 0.0, 1).result() == (1, os.getpid())


def test_as_completed_refuses_futures_of_two_pools():
    """(The jobs of a pool run only while its own as_completed waits.)"""
    with SharedPool() as a, SharedPool() as b:
        futs = [a.submit(pid_after, 0.0, 1), b.submit(pid_after, 0.0, 2)]
        with pytest.raises(ValueError, match="one SharedPool"):
            as_completed(futs)
        assert [f.result()[0] for f in futs] == [1, 2]
