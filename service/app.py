"""FastAPI application: routes validate, call one function, return; errors map to HTTP here."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from analysis.errors import GtpError
from service.errors import describe_errors
from service.routes import analysis as analysis_routes
from service.settings import Settings


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse(status_code=status, content={"detail": message})


async def _on_validation(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    return _error(422, describe_errors(exc.errors()))


async def _on_domain(_: Request, exc: Exception) -> JSONResponse:
    return _error(422, str(exc))


def create_app(settings: Settings | None = None) -> FastAPI:
    app = FastAPI(
        title="gtp",
        summary="Design and robustness analysis for generalized-topology-pursuit formations",
        version="0.1.0",
    )
    app.state.settings = settings or Settings()
    app.add_exception_handler(RequestValidationError, _on_validation)
    app.add_exception_handler(GtpError, _on_domain)

    @app.get("/healthz", tags=["health"])
    def healthz() -> dict[str, str]:
        return {"status": "ok"}

    app.include_router(analysis_routes.router)
    return app
