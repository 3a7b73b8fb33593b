"""Worker processes that can be stopped: pre-started, reused, killed and replaced on demand.

A thread cannot be stopped and ``ProcessPoolExecutor`` cannot stop one running call, so both the
synchronous HTTP analyses and the batch items run here: one process per slot, each driven by one
dispatcher thread in the parent over a pipe. A call past its ``timeout``, or one the caller
:meth:`WorkerPool.abort`\\ s (client gone, shutdown), has its process SIGKILLed, which releases its
CPU and memory at once; a fresh process takes the slot.

Nothing is ever raised asynchronously inside a worker (no SIGALRM timer): an exception injected
between two bytecodes can land in the middle of an import, e.g. pydantic-core's Rust initialiser
importing ``datetime``, which PyO3 turns into ``PanicException: failed to import datetime C API``.
Workers are forked from a forkserver that has already imported the task code (the preload), so
a call never imports anything heavy either.

Children die with their parent: every worker asks Linux for SIGKILL when the forkserver (its
parent) ends, and the forkserver itself watches its own parent (``gtp serve``), see
:mod:`gtp.service.worker_init`. After ``kill -9`` of the server nothing is left running.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing
import os
import queue
import signal
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from multiprocessing.context import ForkServerContext
from multiprocessing.process import BaseProcess
from multiprocessing.reduction import ForkingPickler
from typing import Any

log = logging.getLogger("gtp.workers")

_PR_SET_PDEATHSIG = 1  # linux/prctl.h
# One single-threaded BLAS per worker: a multithreaded BLAS in every worker would oversubscribe
# the cores (measured: 2 threads buy ~8 % on one item and cost the second worker its core).
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class WorkerTimeout(Exception):
    """The call ran past its timeout; its worker was killed."""


class WorkerAborted(Exception):
    """The caller aborted the call (client gone, shutdown); its worker was killed."""


class WorkerDied(Exception):
    """The worker process ended during the call (killed from outside, a crash in C code)."""


class WorkerFailed(Exception):
    """The called function raised; the worker logged the traceback and lives on."""


def die_with_parent() -> None:
    """SIGKILL this process when the thread that forked it ends (Linux ``PR_SET_PDEATHSIG``).

    Only reliable when that thread lives as long as its process: true for the forkserver, which
    forks every worker from its main thread. Elsewhere use :func:`watch_parent`.
    """
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the parent's watchdog still stops us
        return
    if os.getppid() == 1:  # the parent died before the request was made
        os._exit(1)


# The pid a process started by the server must outlive no longer than: set by `gtp serve` (and
# each of its HTTP processes) for its children, read by :func:`watch_parent`.
PARENT_PID = "_GTP_PARENT_PID"


def expect_children() -> None:
    """Tell the processes this one starts from now on (forkserver, HTTP workers) whom to watch."""
    os.environ[PARENT_PID] = str(os.getpid())


def watch_parent(interval: float = 0.2) -> None:
    """A daemon thread that ends this process (and so, by their death signal, its workers) as
    soon as it is re-parented, i.e. its parent died without cleaning up (kill -9).

    The parent is the one :func:`expect_children` named when there is one: a process whose
    parent died before this call (kill -9 during its start-up) would otherwise watch init."""
    named = os.environ.get(PARENT_PID, "")
    parent = int(named) if named.isdigit() else os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(interval)
        os._exit(1)

    threading.Thread(target=watch, name="gtp-parent-watch", daemon=True).start()


def single_threaded_blas() -> None:
    """Workers inherit this environment (explicit user settings win)."""
    for var in _THREAD_VARS:
        os.environ.setdefault(var, "1")


def _context() -> ForkServerContext:
    # forkserver: the server has threads, so plain fork would copy locks held by other threads.
    context = multiprocessing.get_context("forkserver")
    assert isinstance(context, ForkServerContext)
    context.set_forkserver_preload(["gtp.service.worker_init"])
    return context


def _serve(conn: Connection) -> None:
    """A worker's life: run one ``(fn, args)`` at a time until the pipe closes."""
    die_with_parent()
    # Ctrl+C reaches the whole process group; the server stops its workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            fn, args = conn.recv()
        except (EOFError, OSError):
            return
        try:
            reply: tuple[str, Any] = ("ok", fn(*args))
        except Exception as err:
            log.error("worker call %s failed:\n%s", getattr(fn, "__name__", fn),
                      traceback.format_exc())
            reply = ("failed", err.__class__.__name__)
        conn.send(reply)


@dataclass
class _Call:
    fn: Callable[..., Any]
    args: tuple[Any, ...]
    timeout: float | None
    future: Future[Any] = field(default_factory=Future)
    aborted: bool = False


class _Slot:
    """One worker process and the pipe to it; started and replaced by its dispatcher thread."""

    def __init__(self, context: ForkServerContext) -> None:
        self._context = context
        self.process: BaseProcess | None = None
        self.conn: Connection | None = None

    def ensure(self) -> Connection:
        if self.process is None or not self.process.is_alive() or self.conn is None:
            self.stop()
            parent, child = multiprocessing.Pipe()
            process = self._context.Process(target=_serve, args=(child,), daemon=True,
                                            name="gtp-worker")
            process.start()
            child.close()
            self.process, self.conn = process, parent
        return self.conn

    def kill(self) -> None:
        if self.process is not None and self.process.is_alive():
            assert self.process.pid is not None
            # It may end between is_alive() and the signal (seen on shutdown under load).
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.process.pid, signal.SIGKILL)

    def stop(self) -> None:
        """Kill and reap (also when the process already ended)."""
        if self.process is not None:
            self.kill()
            self.process.join(timeout=5)
        if self.conn is not None:
            self.conn.close()
        self.process, self.conn = None, None


class WorkerPool:
    """``size`` worker processes; :meth:`submit` returns a ``concurrent.futures.Future``."""

    def __init__(self, size: int, name: str = "gtp-worker") -> None:
        single_threaded_blas()
        self.size = size
        self._context = _context()
        self._queue: queue.SimpleQueue[_Call | None] = queue.SimpleQueue()
        self._slots = [_Slot(self._context) for _ in range(size)]
        self._running: dict[int, _Call] = {}
        self._mu = threading.Lock()
        self._closed = False
        self._threads = [threading.Thread(target=self._dispatch, args=(k,), daemon=True,
                                          name=f"{name}-{k}") for k in range(size)]
        for thread in self._threads:
            thread.start()

    def submit(self, fn: Callable[..., Any], /, *args: Any,
               timeout: float | None = None) -> Future[Any]:
        """Run ``fn(*args)`` in a worker; past ``timeout`` seconds of running it is killed and
        the future raises :class:`WorkerTimeout`. ``fn`` must be importable (pickled by name)."""
        if self._closed:
            raise RuntimeError("the worker pool is shut down")
        call = _Call(fn, args, timeout)
        self._queue.put(call)
        return call.future

    def abort(self, future: Future[Any]) -> None:
        """Stop a call: dropped if still queued, its worker killed if running."""
        if future.cancel():
            return
        with self._mu:
            for k, call in self._running.items():
                if call.future is future:
                    call.aborted = True
                    self._slots[k].kill()

    def pids(self) -> list[int]:
        return [s.process.pid for s in self._slots
                if s.process is not None and s.process.pid is not None]

    def healthy(self) -> bool:
        return not self._closed and all(t.is_alive() for t in self._threads)

    def shutdown(self) -> None:
        """Stop now: queued calls are cancelled, running ones aborted, every worker killed."""
        with self._mu:
            self._closed = True
            for call in self._running.values():
                call.aborted = True
            for slot in self._slots:
                slot.kill()
        while True:
            try:
                pending = self._queue.get_nowait()
            except queue.Empty:
                break
            if pending is not None:
                pending.future.cancel()
        for _ in self._threads:
            self._queue.put(None)
        for thread in self._threads:
            thread.join(timeout=10)
        for slot in self._slots:
            slot.stop()

    def _dispatch(self, k: int) -> None:
        slot = self._slots[k]
        try:
            slot.ensure()  # pre-start: the first call does not wait for a process
        except Exception:
            log.exception("could not start a worker process")
        while (call := self._queue.get()) is not None:
            with self._mu:  # registered before it counts as running: abort() can always find it
                if self._closed:
                    call.future.cancel()
                if not call.future.set_running_or_notify_cancel():
                    continue
                self._running[k] = call
            try:
                outcome, value = self._call(slot, call)
            finally:
                with self._mu:
                    del self._running[k]
            lost = outcome == "error" and not isinstance(value, WorkerFailed)
            if lost:
                slot.stop()  # reaped before the caller hears of it: its CPU is free by then
            if outcome == "ok":
                call.future.set_result(value)
            else:
                call.future.set_exception(value)
            if lost and not self._closed:
                try:
                    slot.ensure()  # replace it now, so the next call finds a warm worker
                except Exception:
                    log.exception("could not restart a worker process")

    def _call(self, slot: _Slot, call: _Call) -> tuple[str, Any]:
        """("ok", value), ("error", a Worker* exception), or ("unsent", why the call could not
        be pickled: the caller's bug, raised to it; the worker untouched, this thread alive)."""
        try:
            message = ForkingPickler.dumps((call.fn, call.args))
        except Exception as exc:  # whatever a __reduce__ raises goes to the caller
            return "unsent", exc
        try:
            conn = slot.ensure()
            with self._mu:  # an abort() before this point must not reach a fresh process
                if call.aborted:
                    return "error", WorkerAborted()
                conn.send_bytes(message)  # what conn.send does after pickling
            if not wait([conn], timeout=call.timeout):
                slot.kill()
                return "error", WorkerTimeout(call.timeout)
            status, value = conn.recv()
        except (EOFError, OSError):
            if call.aborted:
                return "error", WorkerAborted()
            return "error", WorkerDied()
        if status == "failed":
            return "error", WorkerFailed(value)
        return "ok", value
