"""Synchronous analyses: POST a design document, get the same JSON the CLI prints.

One route per task of the registry (``gtp.core.tasks.TASKS``): ``POST /v1/<task>`` with the
task's REST options as query parameters. Each route hands the validated design to the app's
:class:`gtp.service.http.sync.SyncRunner`, the one place every synchronous task goes through: it
decides inline vs worker (a design within the task's ``inline_agents`` is answered on the event
loop), applies the deadline and stops abandoned work. The answer is the model's own JSON
(``model_dump_json``, serialised once): letting FastAPI re-validate and re-encode the result
against ``response_model`` cost more than the paper design's whole analysis (1.4 ms of 3.6 ms per
request, measured). ``response_model`` still documents the body in OpenAPI.
"""

from __future__ import annotations

import inspect
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import APIRouter, Query, Request, Response

from gtp.core.tasks import TASKS, Task, resolve
from gtp.service.http.limits import DESIGN_BODY, Design, DesignInput
from gtp.service.http.sync import SyncRunner


def _endpoint(task: Task) -> Callable[..., Awaitable[Response]]:
    """``POST /v1/<task>``: the design as body, the task's REST options as query parameters."""

    async def endpoint(request: Request, design: DesignInput, **options: Any) -> Response:
        runner: SyncRunner = request.app.state.sync
        return await runner.run(request, task, design, options)

    # FastAPI reads the parameters from the signature: declare each option as a query parameter.
    raw = inspect.Parameter("request", inspect.Parameter.KEYWORD_ONLY, annotation=Request)
    # Design: the body validated with this server's caps (see http/limits.py), read after the
    # router's auth dependency (documented by openapi_extra, see http/body.py).
    body = inspect.Parameter("design", inspect.Parameter.KEYWORD_ONLY, annotation=Design)
    queries = [
        inspect.Parameter(o.name, inspect.Parameter.KEYWORD_ONLY,
                          default=Query(None, description=o.help), annotation=o.annotation | None)
        for o in task.http_options
    ]
    endpoint.__signature__ = inspect.Signature([raw, body, *queries])  # type: ignore[attr-defined]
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
            openapi_extra=DESIGN_BODY,
        )
    return router
