"""Where job items run: a local process pool or a Dask cluster, behind one futures interface.

Both executors hand out ``concurrent.futures.Future`` objects (Dask through
``Client.get_executor()``), so the job runner has one code path. Each item runs :func:`run_item`,
which imports the task code lazily inside the worker and returns a plain JSON-able dict.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from types import FrameType
from typing import Any

from gtp.analysis.errors import GtpError


class TaskTimeout(Exception):
    """Raised inside a worker when an item exceeds the per-task timeout."""


@contextmanager
def _deadline(seconds: float | None) -> Iterator[None]:
    """SIGALRM-based timeout; only possible in a worker's main thread (process-pool workers).

    Dask runs tasks in worker threads, where the runner's own deadline applies instead.
    """
    if not seconds or threading.current_thread() is not threading.main_thread():
        yield
        return

    def _expire(_signum: int, _frame: FrameType | None) -> None:
        raise TaskTimeout

    previous = signal.signal(signal.SIGALRM, _expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def run_item(task: str, design: str, timeout: float | None = None) -> dict[str, Any]:
    """Run one (design, task): ``{"result": <task document>}`` or ``{"error": <message>}``.

    ``design`` is the canonical JSON text of a design document. Errors never escape: a bad design
    or a failing solver fails this item only.
    """
    try:
        with _deadline(timeout):
            from gtp.service.loading import validate_design
            from gtp.service.tasks import run_task

            doc = run_task(task, validate_design(json.loads(design)))
            return {"result": doc.model_dump(mode="json")}
    except TaskTimeout:
        return {"error": f"task {task!r} timed out after {timeout:g} s"}
    except GtpError as err:
        return {"error": str(err)}
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as err:  # a bug (or a Rust solver's panic) fails this item only
        return {"error": f"internal error ({err.__class__.__name__}: {err})"}


class TaskExecutor(ABC):
    """A ``concurrent.futures`` executor plus what the runner needs: capacity and health."""

    name = "executor"

    def __init__(self, pool: Executor) -> None:
        self._pool = pool

    @property
    @abstractmethod
    def capacity(self) -> int:
        """How many items can run at the same time."""

    def submit(self, fn: Callable[..., Any], /, *args: Any) -> Future[Any]:
        return self._pool.submit(fn, *args)

    @abstractmethod
    def healthy(self) -> bool:
        """True when new work can be submitted and will run."""

    @abstractmethod
    def shutdown(self) -> None:
        """Stop now: queued work is dropped, running work abandoned (the store re-queues it)."""


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _ignore_interrupts() -> None:
    # Ctrl+C reaches the whole process group; the server drains and stops workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalPool(TaskExecutor):
    """A process pool on this machine (``--workers N``, default one per core)."""

    name = "local"

    def __init__(self, workers: int) -> None:
        # One single-threaded process per core: a multithreaded BLAS in every worker would
        # oversubscribe the cores (measured: 2 threads buy ~8 % on one item, and cost the
        # second worker its core). Child processes inherit this; explicit user settings win.
        for var in _THREAD_VARS:
            os.environ.setdefault(var, "1")
        # forkserver: the server process has threads, so plain fork would copy held locks.
        context = multiprocessing.get_context("forkserver")
        # Its default preload is __main__, which re-runs an unguarded calling script.
        context.set_forkserver_preload(["gtp.service.batch.executors"])
        super().__init__(ProcessPoolExecutor(
            max_workers=workers, mp_context=context, initializer=_ignore_interrupts
        ))
        self.workers = workers

    @property
    def capacity(self) -> int:
        return self.workers

    def healthy(self) -> bool:
        pool = self._pool
        assert isinstance(pool, ProcessPoolExecutor)
        # A worker killed from outside marks the pool broken; every later submit would fail.
        return not getattr(pool, "_broken", False) and not getattr(pool, "_shutdown_thread", False)

    def shutdown(self) -> None:
        pool = self._pool
        assert isinstance(pool, ProcessPoolExecutor)
        processes = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        # The stdlib cannot stop a running call (terminate_workers() arrives in 3.14); the items
        # are re-queued in the store, so ending the processes loses nothing.
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=5)


class DaskExecutor(TaskExecutor):
    """A Dask distributed cluster (``--dask tcp://scheduler:8786``) via its futures executor."""

    name = "dask"

    def __init__(self, address: str, connect_timeout: float = 10.0) -> None:
        from distributed import Client

        try:
            self._client = Client(address, timeout=connect_timeout)
        except OSError as err:
            raise GtpError("dask", f"cannot reach the Dask scheduler at {address}: {err}") from None
        # pure=False: identical items are separate tasks, so cancelling one leaves the other.
        super().__init__(self._client.get_executor(pure=False))

    @property
    def capacity(self) -> int:
        threads: dict[str, int] = self._client.nthreads()
        return max(1, sum(threads.values()))

    def healthy(self) -> bool:
        try:
            return self._client.status == "running" and bool(self._client.nthreads())
        except OSError:
            return False

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False)
        self._client.close()


def make_executor(workers: int, dask: str | None) -> TaskExecutor:
    """The Dask executor when an address is given, the local process pool otherwise."""
    if dask:
        return DaskExecutor(dask)
    return LocalPool(workers or os.cpu_count() or 1)
