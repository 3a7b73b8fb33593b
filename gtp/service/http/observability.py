"""Metrics (Prometheus, ``GET /metrics``), request ids and structured JSON logs.

Metric names:
- ``gtp_http_requests_total{method, route, status}`` and ``gtp_http_request_duration_seconds``
  ``{method, route}``: every HTTP request, labelled by the route template (``/v1/jobs/{job_id}``),
  so cardinality does not grow with ids.
- ``gtp_task_duration_seconds{kind}`` and ``gtp_tasks_total{kind, outcome}``: analysis tasks run
  in this process (synchronous endpoints); outcome is ok, rejected (bad input) or error.
- ``gtp_solver_failures_total{kind}``: tasks that ended in a ``SolverFailure``.
- ``gtp_job_queue_depth``: batch items waiting or running, read from the job store at scrape time.
Process metrics (``process_resident_memory_bytes`` ...) come with the registry.
"""

from __future__ import annotations

import json
import logging
import os
import re
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from datetime import UTC, datetime
from typing import Any

from fastapi import FastAPI, Request, Response
from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
)
from prometheus_client.gc_collector import GCCollector
from prometheus_client.multiprocess import MultiProcessCollector
from prometheus_client.platform_collector import PlatformCollector
from prometheus_client.process_collector import ProcessCollector
from starlette.routing import BaseRoute, Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from gtp.core.tasks import TASK_OBSERVERS
from gtp.errors import GtpError, SolverFailure
from gtp.service.settings import Settings

log = logging.getLogger("gtp.http")

# One registry per process: metrics are process-wide, like the tasks they count.
REGISTRY = CollectorRegistry()
ProcessCollector(registry=REGISTRY)
PlatformCollector(registry=REGISTRY)
GCCollector(registry=REGISTRY)

HTTP_REQUESTS = Counter(
    "gtp_http_requests", "HTTP requests by route template, method and status code",
    ["method", "route", "status"], registry=REGISTRY,
)
HTTP_LATENCY = Histogram(
    "gtp_http_request_duration_seconds", "HTTP request latency by route template",
    ["method", "route"], registry=REGISTRY,
    buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60),
)
TASK_DURATION = Histogram(
    "gtp_task_duration_seconds", "Analysis task wall time by kind", ["kind"], registry=REGISTRY,
    buckets=(0.001, 0.005, 0.01, 0.05, 0.1, 0.5, 1, 5, 10, 30, 60, 120, 300, 600),
)
TASKS = Counter(
    "gtp_tasks", "Analysis tasks by kind and outcome (ok, rejected, error)",
    ["kind", "outcome"], registry=REGISTRY,
)
SOLVER_FAILURES = Counter(
    "gtp_solver_failures", "Tasks that ended in a numerical solver failure, by kind",
    ["kind"], registry=REGISTRY,
)
JOB_QUEUE_DEPTH = Gauge(
    "gtp_job_queue_depth", "Batch job items waiting or running", registry=REGISTRY,
    multiprocess_mode="mostrecent",  # every HTTP process reads the same store
)

_request_id: ContextVar[str | None] = ContextVar("gtp_request_id", default=None)
_job_id: ContextVar[str | None] = ContextVar("gtp_job_id", default=None)
_GOOD_REQUEST_ID = re.compile(r"[A-Za-z0-9._\-]{1,64}")


def current_request_id() -> str | None:
    return _request_id.get()


@contextmanager
def job_context(job_id: str) -> Iterator[None]:
    """Tag every log line written inside the block with ``job_id``."""
    token = _job_id.set(job_id)
    try:
        yield
    finally:
        _job_id.reset(token)


def observe_task(kind: str, seconds: float, error: BaseException | None) -> None:
    """Record one task run (hooked into ``gtp.core.tasks.run_task``)."""
    TASK_DURATION.labels(kind).observe(seconds)
    if error is None:
        outcome = "ok"
    elif isinstance(error, SolverFailure):
        SOLVER_FAILURES.labels(kind).inc()
        outcome = "error"
    else:
        outcome = "rejected" if isinstance(error, GtpError) else "error"
    TASKS.labels(kind, outcome).inc()


def render_metrics(queue_depth: Callable[[], int | None]) -> tuple[bytes, str]:
    """The exposition text and its content type; the queue depth is read now.

    With ``PROMETHEUS_MULTIPROC_DIR`` set (an empty directory, before the server starts), every
    HTTP process writes its samples there and a scrape of any one of them sums them all: the
    setup for ``gtp serve --http-workers N``.
    """
    depth = queue_depth()
    if depth is not None:
        JOB_QUEUE_DEPTH.set(depth)
    if os.environ.get("PROMETHEUS_MULTIPROC_DIR"):
        registry = CollectorRegistry()
        MultiProcessCollector(registry)
        return generate_latest(registry), CONTENT_TYPE_LATEST
    return generate_latest(REGISTRY), CONTENT_TYPE_LATEST


def queue_depth(app: FastAPI) -> int | None:
    """Batch items pending in the job store; None when the app has no job service or it is down."""
    jobs = getattr(app.state, "jobs", None)
    if jobs is None:
        return None
    from gtp.service.batch.jobs import (
        JobRefused,  # the job machinery is only there when the app runs it
    )

    try:
        return int(jobs.store.pending_count())
    except JobRefused:
        return None


# --- logs ------------------------------------------------------------------------------------

# Attributes every LogRecord has; anything else was passed as ``extra=`` and is logged as a field.
_STANDARD = set(logging.makeLogRecord({}).__dict__) | {"message", "asctime", "taskName",
                                                        "color_message"}


def _fields(record: logging.LogRecord) -> dict[str, Any]:
    """request_id and job_id (when known) and whatever the call passed as ``extra=``."""
    found = {k: v for k, v in (("request_id", _request_id.get()), ("job_id", _job_id.get()))
             if v is not None}
    found.update({k: v for k, v in record.__dict__.items() if k not in _STANDARD})
    return found


class JsonFormatter(logging.Formatter):
    """One JSON object per line: time, level, logger, message, request_id, job_id, extras."""

    def format(self, record: logging.LogRecord) -> str:
        entry: dict[str, Any] = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
            **_fields(record),
        }
        if record.exc_info:
            entry["exception"] = self.formatException(record.exc_info)
        return json.dumps(entry, default=str)


class TextFormatter(logging.Formatter):
    """``time level logger: message key=value ...`` for people reading a terminal."""

    def __init__(self) -> None:
        super().__init__("%(asctime)s %(levelname)s %(name)s: %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        line = super().format(record)
        extras = " ".join(f"{k}={v}" for k, v in _fields(record).items())
        return f"{line} {extras}" if extras else line


_HANDLER_MARK = "_gtp_handler"


def configure_logging(fmt: str, level: str) -> None:
    """Route the app's and uvicorn's logs through one stderr handler (idempotent).

    Called again when the server starts, because uvicorn installs its own handlers after the app
    is built. uvicorn's access log is silenced: the request middleware logs each request itself,
    with its id, route and duration.
    """
    handler = logging.StreamHandler(sys.stderr)
    formatter = JsonFormatter() if fmt == "json" else TextFormatter()
    handler.setFormatter(formatter)
    setattr(handler, _HANDLER_MARK, True)
    root = logging.getLogger()
    for old in [h for h in root.handlers if getattr(h, _HANDLER_MARK, False)]:
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level)
    for name in ("uvicorn", "uvicorn.error"):
        logger = logging.getLogger(name)
        logger.handlers.clear()
        logger.propagate = True
    logging.getLogger("uvicorn.access").disabled = True


# --- middleware ------------------------------------------------------------------------------


class ObservabilityMiddleware:
    """Request id (``X-Request-ID``, taken from the client when sane), metrics and a log line per
    request. Sees exceptions before the server-error handler and counts them as 500s."""

    def __init__(self, app: ASGIApp, log_format: str, log_level: str) -> None:
        self.app = app
        self.log_format = log_format
        self.log_level = log_level

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "lifespan":
            configure_logging(self.log_format, self.log_level)
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        request_id = _incoming_id(scope) or uuid.uuid4().hex
        token = _request_id.set(request_id)
        status, started, created = 500, False, None
        start = time.perf_counter()

        async def send_with_id(message: Message) -> None:
            nonlocal status, started, created
            if message["type"] == "http.response.start":
                status, started = message["status"], True
                created = _created_job(message.get("headers", []))
                message["headers"] = [*message.get("headers", []),
                                      (b"x-request-id", request_id.encode())]
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        except Exception:
            # A bug: the traceback goes to the log (with the request id), never to the client.
            log.exception("unhandled error", extra={"path": scope.get("path")})
            if started:
                raise
            await _internal_error(send_with_id, request_id)
        finally:
            self._record(scope, status, time.perf_counter() - start, created)
            _request_id.reset(token)

    @staticmethod
    def _record(scope: Scope, status: int, seconds: float, created: str | None) -> None:
        route = _route_template(scope)
        method = scope.get("method", "")
        HTTP_REQUESTS.labels(method, route, str(status)).inc()
        HTTP_LATENCY.labels(method, route).observe(seconds)
        fields: dict[str, Any] = {
            "method": method, "path": scope.get("path"), "route": route, "status": status,
            "duration_ms": round(seconds * 1000, 3),
        }
        # The job a request created (Location header) or addresses (path), to follow it in logs.
        job_id = created or scope.get("path_params", {}).get("job_id")
        if job_id:
            fields["job_id"] = job_id
        if log.isEnabledFor(logging.INFO):
            # Built directly: Logger.info would walk the stack for its caller on every request.
            log.handle(log.makeRecord(log.name, logging.INFO, __file__, 0, "request", (), None,
                                      extra=fields))


def _created_job(headers: Iterable[tuple[bytes, bytes]]) -> str | None:
    for name, value in headers:
        if name.lower() == b"location" and value.startswith(b"/v1/jobs/"):
            return value.decode("latin-1").removeprefix("/v1/jobs/").split("/")[0]
    return None


def _route_template(scope: Scope) -> str:
    """The matched route's path template (also for the plain Starlette routes: /openapi.json,
    /docs), or "unmatched" (404s: one label, whatever the path)."""
    matched = getattr(scope.get("route"), "path", None)
    if matched:
        return str(matched)
    app = scope.get("app")
    for route in getattr(app, "routes", ()):
        if isinstance(route, BaseRoute) and route.matches(scope)[0] is Match.FULL:
            return str(getattr(route, "path", "unmatched"))
    return "unmatched"


def _incoming_id(scope: Scope) -> str | None:
    for name, value in scope.get("headers", ()):
        if name == b"x-request-id":
            text = value.decode("latin-1")
            return text if _GOOD_REQUEST_ID.fullmatch(text) else None
    return None


async def _internal_error(send: Send, request_id: str) -> None:
    body = json.dumps({
        "detail": f"internal error (request id {request_id}); the server log has the details"
    }).encode()
    await send({
        "type": "http.response.start",
        "status": 500,
        "headers": [(b"content-type", b"application/json"),
                    (b"content-length", str(len(body)).encode())],
    })
    await send({"type": "http.response.body", "body": body})


def install_observability(app: FastAPI, settings: Settings) -> None:
    """Request middleware (outermost, so refusals by other middleware are counted) and
    ``GET /metrics`` (open, outside the API schema)."""
    app.add_middleware(
        ObservabilityMiddleware, log_format=settings.log_format, log_level=settings.log_level
    )
    configure_logging(settings.log_format, settings.log_level)
    if observe_task not in TASK_OBSERVERS:
        TASK_OBSERVERS.append(observe_task)

    @app.get("/metrics", include_in_schema=False)
    def metrics(request: Request) -> Response:
        body, content_type = render_metrics(lambda: queue_depth(request.app))
        return Response(body, media_type=content_type)
