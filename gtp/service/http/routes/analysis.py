"""Synchronous analyses: POST a design document, get the same JSON the CLI prints.

Each route returns the model's own JSON (``model_dump_json``): letting FastAPI re-validate and
re-encode the result against ``response_model`` cost more than the paper design's whole analysis
(1.4 ms of 3.6 ms per request, measured). ``response_model`` still documents the body in OpenAPI.
Numerical work runs in the thread pool, off the event loop; only a small design's spectrum (well
under a millisecond, less than the thread hand-off itself) is answered on the loop.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Query, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel

from gtp.service.http.limits import Design
from gtp.service.http.results_cache import SYNC_RESULTS
from gtp.service.schemas.design import DesignDocument
from gtp.service.schemas.margins import MarginsResponse
from gtp.service.schemas.simulation import AnalyzeResponse, SimulateResponse
from gtp.service.schemas.spectrum import SpectrumResponse
from gtp.service.tasks import run_task

router = APIRouter(prefix="/v1", tags=["analysis"])

# Spectra of designs up to this many agents are cheaper than a thread-pool hand-off (~0.5 ms).
INLINE_SPECTRUM_AGENTS = 32


def _json(result: BaseModel, exclude_none: bool = False) -> Response:
    return Response(result.model_dump_json(exclude_none=exclude_none),
                    media_type="application/json")


def _run(kind: str, design: DesignDocument, **options: Any) -> BaseModel:
    return SYNC_RESULTS.run(run_task, kind, design, **options)


@router.post("/spectrum", response_model=SpectrumResponse)
async def post_spectrum(design: Design) -> Response:
    """Eigenvalues of -L, feasible (mu_a, mu_b) pairs with theta_f, g_f, omegas, rejected edges."""
    if design.network.n <= INLINE_SPECTRUM_AGENTS:
        return _json(_run("spectrum", design))
    return _json(await run_in_threadpool(_run, "spectrum", design))


@router.post("/margins", response_model=MarginsResponse)
def post_margins(design: Design) -> Response:
    """Worst case alpha/beta with witness, certified alpha_upper and gap, margin eps* and the
    per-agent sensitivities, for ``uncertainty.bound`` and ``pair`` of the document."""
    return _json(_run("margins", design))


@router.post("/simulate", response_model=SimulateResponse, response_model_exclude_none=True)
def post_simulate(
    design: Design,
    series: int | None = Query(None, ge=1, le=100_000,
                               description="also return positions at K+1 equally spaced times"),
) -> Response:
    """DOB, ISC, MRAC and fixed gains against the reference trajectory: per-controller metrics."""
    return _json(_run("simulate", design, series=series), exclude_none=True)


@router.post("/analyze", response_model=AnalyzeResponse, response_model_exclude_none=True)
def post_analyze(design: Design) -> Response:
    """Spectrum, margins (when available) and the simulated comparison in one document."""
    return _json(_run("analyze", design), exclude_none=True)
