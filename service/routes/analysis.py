"""Synchronous analyses: POST a design document, get the same JSON the CLI prints.

Routes are plain ``def`` so FastAPI runs the numerical work in its thread pool, off the event loop.
"""

from __future__ import annotations

from fastapi import APIRouter, Query

from service.results_cache import SYNC_RESULTS
from service.schemas.design import DesignDocument
from service.schemas.margins import MarginsResponse
from service.schemas.simulation import AnalyzeResponse, SimulateResponse
from service.schemas.spectrum import SpectrumResponse
from service.tasks import run_task

router = APIRouter(prefix="/v1", tags=["analysis"])


@router.post("/spectrum", response_model=SpectrumResponse)
def post_spectrum(design: DesignDocument) -> SpectrumResponse:
    """Eigenvalues of -L, feasible (mu_a, mu_b) pairs with theta_f, g_f, omegas, rejected edges."""
    result = SYNC_RESULTS.run(run_task, "spectrum", design)
    assert isinstance(result, SpectrumResponse)
    return result


@router.post("/margins", response_model=MarginsResponse)
def post_margins(design: DesignDocument) -> MarginsResponse:
    """Worst case alpha/beta with witness, certified alpha_upper and gap, margin eps* and the
    per-agent sensitivities, for ``uncertainty.bound`` and ``pair`` of the document."""
    result = SYNC_RESULTS.run(run_task, "margins", design)
    assert isinstance(result, MarginsResponse)
    return result


@router.post("/simulate", response_model=SimulateResponse, response_model_exclude_none=True)
def post_simulate(
    design: DesignDocument,
    series: int | None = Query(None, ge=1, le=100_000,
                               description="also return positions at K+1 equally spaced times"),
) -> SimulateResponse:
    """DOB, ISC, MRAC and fixed gains against the reference trajectory: per-controller metrics."""
    result = SYNC_RESULTS.run(run_task, "simulate", design, series=series)
    assert isinstance(result, SimulateResponse)
    return result


@router.post("/analyze", response_model=AnalyzeResponse, response_model_exclude_none=True)
def post_analyze(design: DesignDocument) -> AnalyzeResponse:
    """Spectrum, margins (when available) and the simulated comparison in one document."""
    result = SYNC_RESULTS.run(run_task, "analyze", design)
    assert isinstance(result, AnalyzeResponse)
    return result
