"""Where job items run: a local pool of stoppable worker processes or a Dask cluster.

Both executors hand out ``concurrent.futures.Future`` objects (Dask through
``Client.get_executor()``), so the job runner has one code path. Each item runs :func:`run_item`,
which returns a plain JSON-able dict. The local pool (:class:`gtp.service.workers.WorkerPool`)
enforces the per-task timeout by killing the worker, so a timed-out or cancelled item stops
using CPU at once, even inside a long C call; the synchronous HTTP analyses run
:func:`run_document` in their own pool of the same kind.
"""

from __future__ import annotations

import json
import logging
import os
import traceback
import uuid
from abc import ABC, abstractmethod
from collections.abc import Callable
from concurrent.futures import Executor, Future, InvalidStateError
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Any

from gtp.core.limits import DesignLimits
from gtp.core.tasks import TASKS, Task
from gtp.errors import GtpError
from gtp.service.cost import SyncCaps, check_cost
from gtp.service.workers import WorkerDied, WorkerPool, WorkerTimeout

if TYPE_CHECKING:
    from gtp.core.schemas.design import DesignDocument

log = logging.getLogger("gtp.jobs")


def internal_error(task: str) -> str:
    """The user's text for a bug (or a Rust solver's panic): no internals, a reference to the
    log line that has them (written by the caller's ``log.error`` with the traceback)."""
    ref = uuid.uuid4().hex[:12]
    log.error("internal error %s in task %r:\n%s", ref, task, traceback.format_exc())
    return (f"internal error while running task {task!r} (reference {ref}; the server log has "
            "the details)")


def run_item(task: Task, design: str, options: str | None = None) -> dict[str, Any]:
    """Run one (design, task): ``{"result": <task document>}`` or ``{"error": <message>}``.

    ``design`` is the canonical JSON text of a design document, ``options`` the JSON text of the
    task's options (validated when the job was accepted). The registry entry travels with the
    call, so a task registered after the workers started runs too. Errors never escape: a bad
    design or a failing solver fails this item only.
    """
    from gtp.core.loading import stored_design
    from gtp.core.tasks import run_task

    try:
        doc = run_task(task, stored_design(design),
                       **(json.loads(options) if options else {}))
        return {"result": doc.model_dump(mode="json")}
    except GtpError as err:
        return {"error": str(err)}
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException:  # a bug (or a Rust solver's panic) fails this item only
        return {"error": internal_error(task.name)}


def run_document(task: Task, design: DesignDocument, options: dict[str, Any]
                 ) -> tuple[str, ...]:
    """A synchronous HTTP analysis in a worker: ``("ok", json_text)``, ``("domain", class name,
    field, message)`` for a ``GtpError`` (re-raised by the server) or ``("internal", message)``.

    The registry entry travels with the call, so a task registered after the workers started
    runs too, and so does the document the HTTP process validated (pickled with its Laplacian):
    the worker validates nothing again. Domain errors travel as fields because ``GtpError``'s
    two-argument constructor does not survive pickling."""
    return _replying(task, lambda: design, options, None)


def run_body(task: Task, raw: bytes, options: dict[str, Any], limits: DesignLimits,
             caps: SyncCaps) -> tuple[str, ...]:
    """:func:`run_document` for a large request body: parsed, validated within the server's
    ``limits`` and checked against its ``caps`` here, so the HTTP event loop never does it."""
    from gtp.service.http.body import design_from_body

    return _replying(task, lambda: design_from_body(raw, limits), options, caps)


def _replying(task: Task, design: Callable[[], DesignDocument], options: dict[str, Any],
              caps: SyncCaps | None) -> tuple[str, ...]:
    from gtp.core.tasks.context import DesignContext

    try:
        document = design()
        if caps is not None:
            check_cost(caps, task.name, document, options)
        doc = task.run(DesignContext(document), **options)
        return "ok", doc.to_json()
    except GtpError as err:
        return "domain", err.__class__.__name__, err.field, err.message
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException:
        return "internal", internal_error(task.name)


class TaskExecutor(ABC):
    """A ``concurrent.futures`` executor plus what the runner needs: capacity and health."""

    name = "executor"

    @property
    @abstractmethod
    def capacity(self) -> int:
        """How many items can run at the same time."""

    @abstractmethod
    def run(self, task: str, design: str, timeout: float, options: str | None = None
            ) -> Future[dict[str, Any]]:
        """:func:`run_item` ``(task, design, options)``; cancelling the future stops the item."""

    @abstractmethod
    def healthy(self) -> bool:
        """True when new work can be submitted and will run."""

    @abstractmethod
    def shutdown(self) -> None:
        """Stop now: queued work is dropped, running work abandoned (the store re-queues it)."""


class LocalPool(TaskExecutor):
    """Stoppable worker processes on this machine (``--workers N``, default one per core)."""

    name = "local"

    def __init__(self, workers: int) -> None:
        self._pool = WorkerPool(workers, name="gtp-batch")
        self.workers = workers

    @property
    def capacity(self) -> int:
        return self.workers

    def run(self, task: str, design: str, timeout: float, options: str | None = None
            ) -> Future[dict[str, Any]]:
        inner = self._pool.submit(run_item, TASKS[task], design, options, timeout=timeout)
        outer: Future[dict[str, Any]] = Future()

        def settle(done: Future[dict[str, Any]]) -> None:
            try:
                if done.cancelled():
                    outer.cancel()
                elif isinstance(error := done.exception(), WorkerTimeout):
                    outer.set_result({"error": f"task {task!r} timed out after {timeout:g} s"})
                elif isinstance(error, WorkerDied):
                    outer.set_exception(BrokenProcessPool("a worker process died"))
                elif error is not None:
                    outer.set_exception(error)
                else:
                    outer.set_result(done.result())
            except InvalidStateError:  # the runner cancelled the item first
                pass

        # The runner cancels items of cancelled or expired jobs: that kills the worker.
        outer.add_done_callback(lambda f: self._pool.abort(inner) if f.cancelled() else None)
        inner.add_done_callback(settle)
        return outer

    def healthy(self) -> bool:
        return self._pool.healthy()

    def shutdown(self) -> None:
        self._pool.shutdown()


class DaskExecutor(TaskExecutor):
    """A Dask distributed cluster (``--dask tcp://scheduler:8786``) via its futures executor.

    Dask threads cannot be stopped: the runner's own deadline applies to its items."""

    name = "dask"

    def __init__(self, address: str, connect_timeout: float = 10.0) -> None:
        from distributed import Client

        try:
            self._client = Client(address, timeout=connect_timeout)
        except OSError as err:
            raise GtpError("dask", f"cannot reach the Dask scheduler at {address}: {err}") from None
        # pure=False: identical items are separate tasks, so cancelling one leaves the other.
        self._pool: Executor = self._client.get_executor(pure=False)

    @property
    def capacity(self) -> int:
        threads: dict[str, int] = self._client.nthreads()
        return max(1, sum(threads.values()))

    def run(self, task: str, design: str, timeout: float, options: str | None = None
            ) -> Future[dict[str, Any]]:
        return self._pool.submit(run_item, TASKS[task], design, options)

    def healthy(self) -> bool:
        try:
            return self._client.status == "running" and bool(self._client.nthreads())
        except OSError:
            return False

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False)
        self._client.close()


def make_executor(workers: int, dask: str | None) -> TaskExecutor:
    """The Dask executor when an address is given, the local worker pool otherwise."""
    if dask:
        return DaskExecutor(dask)
    return LocalPool(workers or os.cpu_count() or 1)
