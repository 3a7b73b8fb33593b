"""Batch jobs: submit, follow, list, cancel, delete. Every route sees only the caller's own jobs."""

from __future__ import annotations

from pathlib import Path as FilePath
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Path, Query, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

from gtp.service.batch.jobs import JobService, Rendering
from gtp.service.http.body import document_body, parse_json, read_body
from gtp.service.http.sync import SyncRunner
from gtp.service.schemas.jobs import (
    JobPage,
    JobPlots,
    JobRequest,
    JobStatus,
    JobSummary,
    PlotLink,
)

router = APIRouter(prefix="/v1", tags=["jobs"])
# SQLite integers are 64-bit; bounding indices keeps absurd values a 422, not an overflow.
_MAX_INDEX = 2**31
DesignIndex = Path(ge=0, le=_MAX_INDEX, description="index of the design in the job (from 0)")


def principal(request: Request) -> str | None:
    """The caller's identity set by the auth dependency (None when auth is off)."""
    return getattr(request.state, "principal", None)


def jobs(request: Request) -> JobService:
    service: JobService = request.app.state.jobs
    return service


def _not_found(job_id: str) -> HTTPException:
    return HTTPException(status_code=404, detail=f"job {job_id!r} not found")


async def _raw_body(request: Request) -> bytes:
    """The body's bytes, read after the router's auth dependency (see http/body.py)."""
    return await read_body(request)


def _job_request(raw: bytes) -> JobRequest:
    try:
        return JobRequest.model_validate(parse_json(raw))
    except ValidationError as exc:
        raise RequestValidationError(
            [{**e, "loc": ("body", *e["loc"])} for e in exc.errors(include_url=False)]) from None


@router.post("/jobs", status_code=202, response_model=JobSummary,
             responses={413: {"description": "too many designs"},
                        503: {"description": "queue full or shutting down"}},
             openapi_extra=document_body("#/components/schemas/JobRequest",
                                         "the designs, the tasks and their options"))
def submit_job(raw: Annotated[bytes, Depends(_raw_body)], request: Request,
               response: Response) -> JobSummary:
    """Store the job (durably, before answering) and queue one item per (design, task)."""
    # A plain def: parsed and validated in a thread, not on the event loop.
    job = jobs(request).submit(_job_request(raw), principal(request))
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    return job


@router.get("/jobs", response_model=JobPage)
def list_jobs(
    request: Request,
    limit: int = Query(50, ge=1, le=500, description="jobs per page"),
    # le: SQLite's INTEGER range (a larger offset was a 500, found by the schemathesis run).
    offset: int = Query(0, ge=0, le=2**63 - 1, description="jobs to skip (newest first)"),
) -> JobPage:
    return jobs(request).page(principal(request), limit, offset)


@router.get("/jobs/{job_id}", response_model=JobStatus, response_model_exclude_none=True)
def get_job(
    job_id: str,
    request: Request,
    results: bool = Query(True, description="include per-design results (false: progress only)"),
) -> JobStatus:
    status = jobs(request).status(job_id, principal(request), results)
    if status is None:
        raise _not_found(job_id)
    return status


@router.post("/jobs/{job_id}/cancel", response_model=JobSummary,
             response_model_exclude_none=True)
def cancel_job(job_id: str, request: Request) -> JobSummary:
    """Cancel: queued items never run, running ones are stopped. A finished job is unchanged;
    the job and its results stay readable (``DELETE`` removes them)."""
    summary = jobs(request).cancel(job_id, principal(request))
    if summary is None:
        raise _not_found(job_id)
    return summary


@router.delete("/jobs/{job_id}", status_code=204, response_class=Response,
               responses={204: {"description": "the job and its results are gone"}})
def delete_job(job_id: str, request: Request) -> Response:
    """Delete the job and its results (running items are stopped first); afterwards every route
    answers 404 for it. Until 0.2 this route only cancelled: cancel is now
    ``POST /v1/jobs/{job_id}/cancel``."""
    if not jobs(request).delete(job_id, principal(request)):
        raise _not_found(job_id)
    return Response(status_code=204)


async def _rendered(request: Request, job_id: str, found: Rendering | None) -> FilePath:
    """The rendered item's path, rendered first in a stoppable worker when needed."""
    if found is None:
        raise _not_found(job_id)
    runner: SyncRunner = request.app.state.sync
    refused = await runner.render(request, found)
    if refused is not None:
        raise _Answered(refused)
    return found.path


class _Answered(Exception):
    """The render's own answer (503 past the deadline, 499 when the client left)."""

    def __init__(self, response: Response) -> None:
        super().__init__(response.status_code)
        self.response = response


async def answered(_: Request, exc: Exception) -> Response:
    assert isinstance(exc, _Answered)
    return exc.response


@router.get("/jobs/{job_id}/results/{k}/plots", response_model=JobPlots)
async def list_plots(job_id: str, request: Request, k: int = DesignIndex) -> JobPlots:
    """The figures of design ``k`` (needs the analyze task); rendered on first request, in a
    worker under the synchronous deadline."""
    service, who = jobs(request), principal(request)
    directory = await _rendered(request, job_id,
                                await run_in_threadpool(service.plots, job_id, k, who))
    base = f"/v1/jobs/{job_id}/results/{k}/plots"
    names = [f.removesuffix(".png") for f in service.figure_files(directory)]
    return JobPlots(design=k, plots=[PlotLink(name=n, url=f"{base}/{n}.png") for n in names])


@router.get("/jobs/{job_id}/results/{k}/plots/{name}.png", response_class=FileResponse,
            responses={200: {"content": {"image/png": {}}, "description": "the figure"}})
async def get_plot(job_id: str, name: str, request: Request,
                   k: int = DesignIndex) -> FileResponse:
    """One figure of design ``k`` as PNG (the paper's figures from its analyze result)."""
    service, who = jobs(request), principal(request)
    directory = await _rendered(request, job_id,
                                await run_in_threadpool(service.plots, job_id, k, who))
    return FileResponse(service.plot_file(directory, k, name), media_type="image/png")


# FileResponse (no media type of its own), so the error bodies stay documented as JSON.
@router.get("/jobs/{job_id}/results/{k}/report.html", response_class=FileResponse,
            responses={200: {"content": {"text/html": {}},
                             "description": "the self-contained HTML report"}})
async def get_report(job_id: str, request: Request, k: int = DesignIndex) -> FileResponse:
    """Design ``k``'s interactive report (needs the analyze task; rendered on first request, in
    a worker under the synchronous deadline): one self-contained HTML file that opens offline."""
    service, who = jobs(request), principal(request)
    path = await _rendered(request, job_id,
                           await run_in_threadpool(service.report, job_id, k, who))
    return FileResponse(path, media_type="text/html")
