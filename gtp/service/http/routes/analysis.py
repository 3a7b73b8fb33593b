"""Synchronous analyses: POST a design document, get the same JSON the CLI prints.

One route per task of the registry (``gtp.service.tasks.TASKS``): ``POST /v1/<task>`` with the
task's REST options as query parameters. Each route returns the model's own JSON
(``model_dump_json``): letting FastAPI re-validate and re-encode the result against
``response_model`` cost more than the paper design's whole analysis (1.4 ms of 3.6 ms per request,
measured). ``response_model`` still documents the body in OpenAPI. Numerical work runs in the
thread pool, off the event loop; only a design small enough for the task's ``inline_agents`` (a
spectrum: well under a millisecond, less than the thread hand-off itself) is answered on the loop.
"""

from __future__ import annotations

import inspect
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import APIRouter, Query, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel

from gtp.service.http.limits import Design
from gtp.service.http.results_cache import SYNC_RESULTS
from gtp.service.schemas.design import DesignDocument
from gtp.service.tasks import TASKS, Task, resolve, run_task


def _json(result: BaseModel, exclude_none: bool = False) -> Response:
    return Response(result.model_dump_json(exclude_none=exclude_none),
                    media_type="application/json")


def _run(kind: str, design: DesignDocument, **options: Any) -> BaseModel:
    # run_task looked up at call time: tests replace it on this module.
    return SYNC_RESULTS.run(run_task, kind, design, **options)


def _endpoint(task: Task) -> Callable[..., Awaitable[Response]]:
    """``POST /v1/<task>``: the design as body, the task's REST options as query parameters."""

    async def endpoint(design: DesignDocument, **options: Any) -> Response:
        if design.network.n <= task.inline_agents:
            return _json(_run(task.name, design, **options), task.exclude_none)
        result = await run_in_threadpool(_run, task.name, design, **options)
        return _json(result, task.exclude_none)

    # FastAPI reads the parameters from the signature: declare each option as a query parameter.
    # Design: the body validated with this server's caps (see http/limits.py).
    body = inspect.Parameter("design", inspect.Parameter.KEYWORD_ONLY, annotation=Design)
    queries = [
        inspect.Parameter(o.name, inspect.Parameter.KEYWORD_ONLY,
                          default=Query(None, description=o.help), annotation=o.annotation | None)
        for o in task.http_options
    ]
    endpoint.__signature__ = inspect.Signature([body, *queries])  # type: ignore[attr-defined]
    endpoint.__name__ = f"post_{task.name}"  # keeps the operationIds
    endpoint.__doc__ = task.summary
    return endpoint


def build_router() -> APIRouter:
    """One POST route per task of the registry, as it stands when the app is created."""
    router = APIRouter(prefix="/v1", tags=["analysis"])
    for task in TASKS.values():
        router.add_api_route(
            f"/{task.name}", _endpoint(task), methods=["POST"],
            response_model=resolve(task.response), response_model_exclude_none=task.exclude_none,
        )
    return router
