"""Where job items run: a local pool of stoppable worker processes or a Dask cluster.

Both executors hand out ``concurrent.futures.Future`` objects (Dask through
``Client.get_executor()``), so the job runner has one code path. Each item runs :func:`run_item`,
which returns a :class:`Reply`, the type the synchronous analyses get too. The local pool
(:class:`gtp.service.workers.WorkerPool`) enforces the per-task timeout by killing the worker, so
a timed-out or cancelled item stops using CPU at once, even inside a long C call; the synchronous
HTTP analyses run :func:`run_document` in their own pool of the same kind.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import traceback
import uuid
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, Future, InvalidStateError
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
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


@dataclass(frozen=True)
class Reply:
    """The one answer of a task run in a worker, for a job item and a synchronous request alike:
    the task document as JSON text, or an error. A domain error keeps the ``GtpError``'s class
    name and field, so the server can raise it again (its two-argument constructor does not
    survive pickling); ``error_class`` None is a bug, a timeout or a lost worker, and
    ``message`` is then the whole text."""

    result: str | None = None
    error_class: str | None = None
    field: str = ""
    message: str = ""

    @property
    def error(self) -> str | None:
        """The error as one line (``field: message``, as ``str(GtpError)``); None on success."""
        if self.result is not None:
            return None
        return f"{self.field}: {self.message}" if self.field else self.message


def run_item(task: Task, design: str, options: str | None = None) -> Reply:
    """One job item (design, task): ``design`` is the canonical JSON text of a design document,
    ``options`` the JSON text of the task's options (validated when the job was accepted). The
    registry entry travels with the call, so a task registered after the workers started runs
    too. Errors never escape: a bad design or a failing solver fails this item only."""
    from gtp.core.loading import stored_design
    from gtp.core.tasks import run_task
    from gtp.core.tasks.context import DesignContext

    def run() -> str:
        ctx = DesignContext(stored_design(design))
        spread = dask_chunk_map()
        if spread is not None:
            ctx.chunk_map = spread
        doc = run_task(task, ctx, **(json.loads(options) if options else {}))
        return json.dumps(doc.model_dump(mode="json"), separators=(",", ":"))

    return _replying(task.name, run)


def _dask_map(function: Callable[[Any], Any], items: Iterable[Any]) -> list[Any]:
    """A task's chunks as tasks of the cluster this item runs on (results in order)."""
    from distributed import worker_client

    with worker_client() as client:
        return list(client.gather(client.map(function, list(items), pure=False)))


def dask_chunk_map() -> Callable[[Callable[[Any], Any], Iterable[Any]], list[Any]] | None:
    """Inside a Dask worker: a map that spreads a task's chunks over the cluster (the
    probabilistic task's samples); None elsewhere (the chunks run in this process)."""
    if "distributed" not in sys.modules:  # a local pool worker never imports it
        return None
    from distributed import get_worker

    try:
        get_worker()
    except ValueError:
        return None
    return _dask_map


def run_document(task: Task, design: DesignDocument, options: dict[str, Any]) -> Reply:
    """A synchronous HTTP analysis in a worker. The registry entry travels with the call, so a
    task registered after the workers started runs too, and so does the document the HTTP
    process validated (pickled with its Laplacian): the worker validates nothing again."""
    from gtp.core.tasks.context import DesignContext

    return _replying(task.name, lambda: task.run(DesignContext(design), **options).to_json())


def run_body(task: Task, raw: bytes, options: dict[str, Any], limits: DesignLimits,
             caps: SyncCaps) -> Reply:
    """:func:`run_document` for a large request body: parsed, validated within the server's
    ``limits`` and checked against its ``caps`` here, so the HTTP event loop never does it."""
    from gtp.core.tasks.context import DesignContext
    from gtp.service.http.body import design_from_body

    def run() -> str:
        document = design_from_body(raw, limits)
        check_cost(caps, task.name, document, options)
        return task.run(DesignContext(document), **options).to_json()

    return _replying(task.name, run)


def run_render(render: Callable[..., Any], *args: Any) -> Reply:
    """A job item's figures or report rendered in a synchronous worker (the HTTP process never
    renders): an empty result once they are on disk, or the error."""
    def run() -> str:
        render(*args)
        return ""

    return _replying(getattr(render, "__name__", "render"), run)


def _replying(task: str, run: Callable[[], str]) -> Reply:
    """The one runner of a worker call: the document's JSON text, or the error as a Reply."""
    try:
        return Reply(result=run())
    except GtpError as err:
        return Reply(error_class=err.__class__.__name__, field=err.field, message=err.message)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException:  # a bug (or a Rust solver's panic) fails this call only
        return Reply(message=internal_error(task))


class TaskExecutor(ABC):
    """A ``concurrent.futures`` executor plus what the runner needs: capacity and health."""

    name = "executor"

    @property
    @abstractmethod
    def capacity(self) -> int:
        """How many items can run at the same time."""

    @abstractmethod
    def run(self, task: str, design: str, timeout: float, options: str | None = None
            ) -> Future[Reply]:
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
            ) -> Future[Reply]:
        inner = self._pool.submit(run_item, TASKS[task], design, options, timeout=timeout)
        outer: Future[Reply] = Future()

        def settle(done: Future[Reply]) -> None:
            try:
                if done.cancelled():
                    outer.cancel()
                elif isinstance(error := done.exception(), WorkerTimeout):
                    outer.set_result(Reply(message=f"task {task!r} timed out after {timeout:g} s"))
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
            ) -> Future[Reply]:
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
