"""Probes: /healthz (the process answers) and /readyz (store and executor usable)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from gtp.service.schemas.health import Health, Readiness

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health)
async def healthz() -> Health:
    """Liveness: answers as long as the event loop runs (no I/O, so it never queues)."""
    return Health()


@router.get("/readyz", response_model=Readiness,
            responses={503: {"model": Readiness,
                             "description": "not ready: the store or the executor is not usable, "
                                            "or the server is draining"}})
def readyz(request: Request) -> JSONResponse:
    """Readiness: the job store accepts a write transaction and the executor takes work."""
    report: Readiness = request.app.state.jobs.readiness()
    return JSONResponse(status_code=200 if report.ready else 503,
                        content=report.model_dump(mode="json"))
