"""Synchronous analyses: POST a design document, get the same JSON the CLI prints.

Each route hands the validated design to the app's :class:`gtp.service.http.sync.SyncRunner`,
the one place that decides inline vs worker, applies the deadline and stops abandoned work. The
answer is the model's own JSON (``model_dump_json``, serialised once): letting FastAPI
re-validate and re-encode the result against ``response_model`` cost more than the paper
design's whole analysis (1.4 ms of 3.6 ms per request, measured). ``response_model`` still
documents the body in OpenAPI.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Query, Request, Response

from gtp.service.http.sync import SyncRunner
from gtp.service.schemas.design import DesignDocument
from gtp.service.schemas.margins import MarginsResponse
from gtp.service.schemas.simulation import AnalyzeResponse, SimulateResponse
from gtp.service.schemas.spectrum import SpectrumResponse

router = APIRouter(prefix="/v1", tags=["analysis"])


async def _run(request: Request, kind: str, design: DesignDocument, exclude_none: bool = False,
               **options: Any) -> Response:
    runner: SyncRunner = request.app.state.sync
    return await runner.run(request, kind, design, options, exclude_none)


@router.post("/spectrum", response_model=SpectrumResponse)
async def post_spectrum(request: Request, design: DesignDocument) -> Response:
    """Eigenvalues of -L, feasible (mu_a, mu_b) pairs with theta_f, g_f, omegas, rejected edges."""
    return await _run(request, "spectrum", design)


@router.post("/margins", response_model=MarginsResponse)
async def post_margins(request: Request, design: DesignDocument) -> Response:
    """Worst case alpha/beta with witness, certified alpha_upper and gap, margin eps* and the
    per-agent sensitivities, for ``uncertainty.bound`` and ``pair`` of the document."""
    return await _run(request, "margins", design)


@router.post("/simulate", response_model=SimulateResponse, response_model_exclude_none=True)
async def post_simulate(
    request: Request,
    design: DesignDocument,
    series: int | None = Query(None, ge=1, le=100_000,
                               description="also return positions at K+1 equally spaced times"),
) -> Response:
    """DOB, ISC, MRAC and fixed gains against the reference trajectory: per-controller metrics."""
    return await _run(request, "simulate", design, exclude_none=True, series=series)


@router.post("/analyze", response_model=AnalyzeResponse, response_model_exclude_none=True)
async def post_analyze(request: Request, design: DesignDocument) -> Response:
    """Spectrum, margins (when available) and the simulated comparison in one document."""
    return await _run(request, "analyze", design, exclude_none=True)
