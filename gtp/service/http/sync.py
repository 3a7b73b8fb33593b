"""Synchronous analyses under a deadline: the one place every ``POST /v1/<task>`` goes through.

- **Cheap work inline.** A design within the task's ``inline_agents`` (registry; a small
  spectrum: well under a millisecond, less than any hand-off) is answered on the event loop.
- **Everything else in a stoppable worker** (:class:`gtp.service.workers.WorkerPool`, pre-started
  processes reused between requests). Past the deadline (``GTP_SYNC_TIMEOUT``, counted from the
  request's arrival, queueing included), when the client disconnects, or when a SIGTERM's drain
  grace is over, the worker is killed, which frees its CPU and memory at once, and replaced.
  The client gets 503 naming the deadline and pointing to ``POST /v1/jobs``.
- **Hopeless requests are refused before they start** (422 naming the field that makes them
  expensive): :func:`gtp.service.cost.estimate` is an *optimistic* cost, so only a request that
  cannot finish within the deadline even on a fast, idle machine is refused; the rest are tried.
- **A large body is parsed, validated, checked and analysed in the worker** (see http/body.py):
  the event loop only collects its bytes. Its answer is not cached (the cache key is the
  validated document's hash, which only the worker has).
"""

from __future__ import annotations

import asyncio
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from types import FrameType
from typing import Any
from weakref import WeakValueDictionary

from fastapi import Request, Response
from fastapi.responses import JSONResponse
from starlette.types import Receive

from gtp import errors
from gtp.core.tasks import TASK_OBSERVERS, Task, run_task
from gtp.errors import GtpError
from gtp.service.batch.executors import Reply, run_body, run_document, run_render
from gtp.service.batch.jobs import Rendering
from gtp.service.cost import SyncCaps, check_cost
from gtp.service.http.limits import DesignInput
from gtp.service.http.results_cache import SYNC_RESULTS
from gtp.service.settings import Settings
from gtp.service.workers import WorkerAborted, WorkerPool

JSON = "application/json"


async def _disconnected(receive: Receive) -> None:
    """Returns when the client goes away (the body has been read: only that message is left)."""
    while (await receive())["type"] != "http.disconnect":
        pass


def _observe(kind: str, seconds: float, error: BaseException | None) -> None:
    # Tasks in a worker are timed here, where the metrics live.
    for observe in TASK_OBSERVERS:
        observe(kind, seconds, error)


class SyncRunner:
    """The synchronous analyses of one HTTP process: its worker pool, deadline and drain."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.caps = SyncCaps(settings.max_series, settings.sync_timeout)
        self._pool: WorkerPool | None = None
        self._lock = threading.Lock()
        self._draining = False
        self._stop: asyncio.Event | None = None
        self._restore: Callable[[], None] | None = None
        # One lock per item being rendered (dropped with its last waiter).
        self._render_locks: WeakValueDictionary[Path, asyncio.Lock] = WeakValueDictionary()

    @property
    def pool(self) -> WorkerPool:
        with self._lock:
            if self._pool is None:
                self._pool = WorkerPool(self.settings.sync_workers, name="gtp-sync")
            return self._pool

    def start(self, on_drain: Callable[[], None]) -> None:
        """Pre-start the workers and hook SIGTERM (wrapping uvicorn's own handler) to begin the
        drain: new requests get 503 at once, running ones get ``drain_grace`` to finish."""
        _ = self.pool
        self._stop = asyncio.Event()
        if threading.current_thread() is not threading.main_thread():
            return  # signals are the main thread's (TestClient runs the app elsewhere)
        loop = asyncio.get_running_loop()
        previous = signal.getsignal(signal.SIGTERM)

        def restore() -> None:
            signal.signal(signal.SIGTERM, previous)

        def on_sigterm(signum: int, frame: FrameType | None) -> None:
            loop.call_soon_threadsafe(self._begin_drain, loop)
            on_drain()
            if callable(previous):
                previous(signum, frame)
            elif previous is signal.SIG_DFL:  # no server handler: what SIGTERM did before
                restore()
                signal.raise_signal(signum)

        signal.signal(signal.SIGTERM, on_sigterm)
        self._restore = restore

    def _begin_drain(self, loop: asyncio.AbstractEventLoop) -> None:
        self._draining = True
        stop = self._stop
        if stop is not None:
            loop.call_later(self.settings.drain_grace, stop.set)

    def stop(self) -> None:
        self._draining = True
        if self._stop is not None:
            self._stop.set()
        if self._restore is not None:
            self._restore()
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown()

    async def run(self, request: Request, task: Task, given: DesignInput,
                  options: dict[str, Any]) -> Response:
        """The task's JSON (from the cache, inline or from a worker) or the refusal."""
        started = time.monotonic()
        if self._draining:
            return _error(503, "the server is shutting down; retry shortly", retry_after=5)
        kind, design = task.name, given.document
        if design is None:  # a large body: everything in the worker
            call: tuple[Any, ...] = (run_body, task, given.raw, options, given.limits, self.caps)
            reply = await self._in_worker(request, kind, f"{kind} analysis", call, started)
            return reply if isinstance(reply, Response) else Response(reply, media_type=JSON)
        check_cost(self.caps, kind, design, options)
        key = SYNC_RESULTS.key(kind, design, options)
        cached = SYNC_RESULTS.get(key)
        if cached is not None:
            return Response(cached, media_type=JSON)
        if design.graph.agents <= task.inline_agents:  # cheaper than any hand-off
            text = run_task(kind, design, **options).to_json()
        else:
            # The validated document itself (pickled with its Laplacian): the worker trusts it.
            call = (run_document, task, design, options)
            reply = await self._in_worker(request, kind, f"{kind} analysis", call, started)
            if isinstance(reply, Response):
                return reply
            text = reply
        SYNC_RESULTS.put(key, text)
        return Response(text, media_type=JSON)

    def _abandon(self, future: Future[Any], waiter: asyncio.Future[Any]) -> None:
        """Stop the call; its outcome (WorkerAborted) is nobody's, so the waiter is cancelled:
        an unread exception would be logged as "Future exception was never retrieved"."""
        waiter.cancel()
        self.pool.abort(future)

    async def render(self, request: Request, rendering: Rendering) -> Response | None:
        """Render a job item's figures or report in a worker, under the same deadline and
        disconnect rules as the analyses; None once it is on disk, else the refusal. One render
        per item at a time (a second request for it waits, then finds it on disk); different
        items render side by side, one per worker."""
        started = time.monotonic()
        if rendering.call is None:
            return None
        lock = self._render_locks.setdefault(rendering.path, asyncio.Lock())
        async with lock:
            if rendering.path.exists():  # rendered while this request waited
                return None
            call = (run_render, *rendering.call)
            reply = await self._in_worker(request, "render", "rendering", call, started)
        return reply if isinstance(reply, Response) else None

    async def _in_worker(self, request: Request, kind: str, what: str, call: tuple[Any, ...],
                         started: float) -> str | Response:
        deadline = self.settings.sync_timeout
        future = self.pool.submit(*call)
        result = asyncio.wrap_future(future)
        gone = asyncio.ensure_future(_disconnected(request.receive))
        stop = asyncio.ensure_future(self._stop.wait()) if self._stop else None
        watched = {result, gone} | ({stop} if stop else set())
        try:
            done, _ = await asyncio.wait(watched, return_when=asyncio.FIRST_COMPLETED,
                                         timeout=max(0.0, deadline - (time.monotonic() - started)))
        except asyncio.CancelledError:  # uvicorn's own shutdown timeout: stop the work too
            self._abandon(future, result)
            raise
        finally:
            for waiter in (gone, stop):
                if waiter is not None:
                    waiter.cancel()
        seconds = time.monotonic() - started
        if result not in done:
            self._abandon(future, result)
            _observe(kind, seconds, TimeoutError())
            if gone in done:
                return Response(status_code=499)  # nobody is listening; logged as such
            if stop is not None and stop in done:
                return _error(503, "the server is shutting down and stopped this analysis; "
                                   "retry shortly or submit it as a batch job: POST /v1/jobs",
                              retry_after=5)
            return _error(503, f"the {what} did not finish within this server's "
                               f"synchronous deadline of {deadline:g} s (GTP_SYNC_TIMEOUT) and was "
                               "stopped; submit it as a batch job: POST /v1/jobs")
        try:
            reply: Reply = result.result()
        except WorkerAborted:
            return _error(503, "the server is shutting down; retry shortly", retry_after=5)
        except Exception:
            _observe(kind, seconds, RuntimeError())
            return _error(500, f"internal error during the {what}; the worker process "
                               "ended unexpectedly (the server log has the details)")
        if reply.result is not None:
            _observe(kind, seconds, None)
            return reply.result
        if reply.error_class is not None:
            error = getattr(errors, reply.error_class, GtpError)(reply.field, reply.message)
            _observe(kind, seconds, error)
            raise error
        _observe(kind, seconds, RuntimeError())
        return _error(500, reply.message)


def _error(status: int, message: str, retry_after: int | None = None) -> JSONResponse:
    response = JSONResponse(status_code=status, content={"detail": message})
    if retry_after is not None:
        response.headers["Retry-After"] = str(retry_after)
    return response

