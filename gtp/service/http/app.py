"""FastAPI application: routes validate, call one function, return; errors map to HTTP here."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from gtp import __version__
from gtp.core.validation import describe_errors
from gtp.errors import GtpError, SolverFailure
from gtp.service.batch.jobs import JobRefused, JobService, RefusalKind
from gtp.service.http.docs import install_docs, operation_id
from gtp.service.http.limits import install_limits
from gtp.service.http.observability import install_observability
from gtp.service.http.results_cache import SYNC_RESULTS
from gtp.service.http.routes import analysis as analysis_routes
from gtp.service.http.routes import health as health_routes
from gtp.service.http.routes import jobs as jobs_routes
from gtp.service.http.security import auth_dependency
from gtp.service.http.sync import SyncRunner
from gtp.service.schemas.errors import JOB_ERRORS, V1_ERRORS
from gtp.service.settings import Settings


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse(status_code=status, content={"detail": message})


async def _on_validation(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    return _error(422, describe_errors(exc.errors()))


async def _on_http(request: Request, exc: Exception) -> Response:
    """FastAPI answers a body it cannot decode (not UTF-8, ...) with a bare 400: that is invalid
    input, so a 422 naming the body; every other HTTP error as usual (headers kept)."""
    assert isinstance(exc, StarletteHTTPException)
    cause = exc.__cause__
    if exc.status_code == 400 and cause is not None and request.method in ("POST", "PUT"):
        reason = "not UTF-8 text" if isinstance(cause, UnicodeDecodeError) else \
            cause.__class__.__name__
        return _error(422, f"body: cannot be read as JSON ({reason})")
    return await http_exception_handler(request, exc)


async def _on_domain(_: Request, exc: Exception) -> JSONResponse:
    return _error(422, str(exc))


async def _on_solver(_: Request, exc: Exception) -> JSONResponse:
    """A solver could not produce a trustworthy answer for a valid design: the server failed
    the request, not the client (a 422 would tell the caller to fix input that is fine). 500,
    not 503: the same request fails the same way, so retrying does not help."""
    return _error(500, str(exc))


# How each refusal of the job service reads in HTTP.
_REFUSAL_STATUS: dict[RefusalKind, int] = {"too_large": 413, "unavailable": 503, "not_found": 404}


async def _on_refused(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, JobRefused)
    response = _error(_REFUSAL_STATUS[exc.kind], str(exc))
    if exc.retry_after is not None:
        response.headers["Retry-After"] = str(exc.retry_after)
    return response


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Open the job store, resume interrupted jobs, start the executors; drain on shutdown
    (SIGTERM: synchronous requests first, within the drain grace, then the batch items)."""
    jobs: JobService = app.state.jobs
    sync: SyncRunner = app.state.sync
    await run_in_threadpool(jobs.start)
    sync.start(on_drain=jobs.refuse_new)
    try:
        yield
    finally:
        sync.stop()
        await run_in_threadpool(jobs.stop)


def create_app(settings: Settings | None = None) -> FastAPI:
    app = FastAPI(
        title="gtp",
        summary="Design and robustness analysis for generalized-topology-pursuit formations",
        version=__version__,
        lifespan=_lifespan,
        docs_url=None, redoc_url=None,  # served from local assets by install_docs
        generate_unique_id_function=operation_id,
    )
    app.state.settings = settings or Settings()
    app.state.jobs = JobService(app.state.settings)
    app.state.sync = SyncRunner(app.state.settings)
    SYNC_RESULTS.resize(app.state.settings.sync_cache)
    app.add_exception_handler(RequestValidationError, _on_validation)
    app.add_exception_handler(StarletteHTTPException, _on_http)
    app.add_exception_handler(GtpError, _on_domain)
    app.add_exception_handler(SolverFailure, _on_solver)  # the more specific class wins
    app.add_exception_handler(JobRefused, _on_refused)
    app.add_exception_handler(jobs_routes._Answered, jobs_routes.answered)

    app.include_router(health_routes.router)
    # Every /v1 router: bearer auth (when tokens are set) and the documented error bodies.
    auth = [Depends(auth_dependency(app.state.settings))]
    routers = ((analysis_routes.build_router(), V1_ERRORS), (jobs_routes.router, JOB_ERRORS))
    for router, errors in routers:
        app.include_router(router, dependencies=auth, responses=errors)
    install_docs(app)
    install_limits(app, app.state.settings)
    install_observability(app, app.state.settings)  # last: outermost middleware
    return app
