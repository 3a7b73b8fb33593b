"""Synchronous analyses: POST a design document, get the same JSON the CLI prints.

Routes are plain ``def`` so FastAPI runs the numerical work in its thread pool, off the event loop.
"""

from __future__ import annotations

from fastapi import APIRouter

from service.schemas.design import DesignDocument
from service.schemas.spectrum import SpectrumResponse
from service.tasks import run_task

router = APIRouter(prefix="/v1", tags=["analysis"])


@router.post("/spectrum", response_model=SpectrumResponse)
def post_spectrum(design: DesignDocument) -> SpectrumResponse:
    """Eigenvalues of -L, feasible (mu_a, mu_b) pairs with theta_f, g_f, omegas, rejected edges."""
    result = run_task("spectrum", design)
    assert isinstance(result, SpectrumResponse)
    return result
