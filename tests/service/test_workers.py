"""The stoppable worker pool: reuse, timeout and abort kill the worker (its CPU is released at
once) and a fresh one takes its place, a crash fails only its call, children die with the pool."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from concurrent.futures import Future

import pytest

from gtp.service.workers import (
    WorkerAborted,
    WorkerDied,
    WorkerFailed,
    WorkerPool,
    WorkerTimeout,
)


def burn(seconds: float) -> int:
    """Busy CPU (no sleep): a stuck analysis."""
    end = time.process_time() + seconds
    while time.process_time() < end:
        pass
    return os.getpid()


def pid() -> int:
    return os.getpid()


def boom() -> None:
    raise RuntimeError("secret internals")


def die() -> None:
    os._exit(7)


@pytest.fixture(scope="module")
def pool() -> Iterator[WorkerPool]:
    workers = WorkerPool(1, name="test-pool")
    yield workers
    workers.shutdown()


def _alive(process: int) -> bool:
    try:
        with open(f"/proc/{process}/stat") as stat:
            return stat.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def _wait_running(future: Future[object]) -> None:
    deadline = time.monotonic() + 30
    while not future.running() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert future.running()


def test_a_worker_is_reused_between_calls(pool: WorkerPool) -> None:
    first = pool.submit(pid).result(timeout=60)
    assert pool.submit(pid).result(timeout=60) == first
    assert pool.pids() == [first] and first != os.getpid()


def test_a_call_past_its_timeout_kills_the_worker_and_a_fresh_one_replaces_it(
    pool: WorkerPool,
) -> None:
    before = pool.submit(pid).result(timeout=60)
    with pytest.raises(WorkerTimeout):
        pool.submit(burn, 30.0, timeout=0.3).result(timeout=60)
    assert not _alive(before)  # killed: its CPU and memory are released
    after = pool.submit(pid).result(timeout=60)
    assert after != before and _alive(after)


def test_abort_kills_a_running_call(pool: WorkerPool) -> None:
    future = pool.submit(burn, 30.0)
    _wait_running(future)
    running = pool.pids()
    pool.abort(future)
    with pytest.raises(WorkerAborted):
        future.result(timeout=30)
    assert not any(_alive(p) for p in running)


def test_abort_drops_a_queued_call(pool: WorkerPool) -> None:
    blocker = pool.submit(burn, 30.0)
    queued = pool.submit(pid)
    pool.abort(queued)
    assert queued.cancelled()
    pool.abort(blocker)
    assert isinstance(pool.submit(pid).result(timeout=60), int)


def test_an_exception_fails_its_call_and_the_worker_lives_on(pool: WorkerPool) -> None:
    before = pool.submit(pid).result(timeout=60)
    with pytest.raises(WorkerFailed) as failed:
        pool.submit(boom).result(timeout=60)
    assert str(failed.value) == "RuntimeError"  # the class only; the traceback is logged
    assert pool.submit(pid).result(timeout=60) == before


def test_an_unpicklable_call_fails_to_its_caller_and_the_pool_lives_on(pool: WorkerPool
                                                                          ) -> None:
    """A local function cannot be sent by name: the caller gets the pickling error, the same
    worker (and its dispatching thread: it once died here, leaving the future unresolved)
    answers the next call."""
    before = pool.submit(pid).result(timeout=60)

    def local() -> None:
        raise AssertionError("never run")

    with pytest.raises((AttributeError, TypeError)):
        pool.submit(local).result(timeout=60)
    assert pool.healthy()
    assert pool.submit(pid).result(timeout=60) == before


def test_a_dying_worker_fails_only_its_call(pool: WorkerPool) -> None:
    with pytest.raises(WorkerDied):
        pool.submit(die).result(timeout=60)
    assert isinstance(pool.submit(pid).result(timeout=60), int)


def test_shutdown_kills_every_worker() -> None:
    workers = WorkerPool(2, name="test-shutdown")
    running = workers.submit(burn, 30.0)
    _wait_running(running)
    pids = workers.pids()
    workers.shutdown()
    assert running.done() and not any(_alive(p) for p in pids)
    with pytest.raises(RuntimeError, match="shut down"):
        workers.submit(pid)
