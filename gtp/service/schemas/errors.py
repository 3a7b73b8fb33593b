"""The error body every refusal uses, declared in OpenAPI for every /v1 route."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field


class ErrorResponse(BaseModel):
    detail: str = Field(description="what is wrong, naming the field when there is one")


def _doc(description: str) -> dict[str, Any]:
    return {"model": ErrorResponse, "description": description}


# Passed to include_router for the /v1 routers (422 replaces FastAPI's default schema).
V1_ERRORS: dict[int | str, dict[str, Any]] = {
    401: _doc("missing or invalid bearer token (only when the server sets GTP_API_TOKENS)"),
    413: _doc("request body or batch larger than this server accepts"),
    422: _doc("invalid input: the message names the field and the problem"),
    500: _doc("a solver could not produce a trustworthy answer for this (valid) design; the "
              "message names the solver and why"),
}
JOB_ERRORS: dict[int | str, dict[str, Any]] = {
    **V1_ERRORS, 404: _doc("no such job for this caller (jobs are visible to their owner only)"),
}
