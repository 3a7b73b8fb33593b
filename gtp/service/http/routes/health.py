"""Probes: /healthz (the process answers) and /readyz (store and executor usable)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

router = APIRouter(tags=["health"])


@router.get("/healthz")
async def healthz() -> dict[str, str]:
    """Liveness: answers as long as the event loop runs (no I/O, so it never queues)."""
    return {"status": "ok"}


@router.get("/readyz", responses={503: {"description": "store or executor not usable"}})
def readyz(request: Request) -> JSONResponse:
    """Readiness: the job store accepts a write transaction and the executor takes work."""
    report: dict[str, Any] = request.app.state.jobs.readiness()
    return JSONResponse(status_code=200 if report["ready"] else 503, content=report)
