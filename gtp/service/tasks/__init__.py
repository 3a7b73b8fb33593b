"""Analysis tasks by name: one module each, imported lazily so the CLI starts light.

Every task is ``run(ctx: DesignContext, **options) -> pydantic model``; the CLI, the REST routes
and the batch executors all call :func:`run_task`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from importlib import import_module
from typing import Any

from pydantic import BaseModel

from gtp.service.schemas.design import DesignDocument
from gtp.service.tasks.context import DesignContext

TASKS: dict[str, str] = {
    "spectrum": "gtp.service.tasks.spectrum",
    "margins": "gtp.service.tasks.margins",
    "simulate": "gtp.service.tasks.simulate",
    "analyze": "gtp.service.tasks.analyze",
    "design": "gtp.service.tasks.design",
}


# Called as observer(kind, seconds, error or None) after each task run in this process; the HTTP
# app registers its metrics here (gtp.service.http.observability), the CLI registers nothing.
TASK_OBSERVERS: list[Callable[[str, float, BaseException | None], None]] = []


def run_task(kind: str, design: DesignDocument | DesignContext, **options: Any) -> BaseModel:
    ctx = design if isinstance(design, DesignContext) else DesignContext(design)
    module = import_module(TASKS[kind])
    start, error = time.perf_counter(), None
    try:
        result: BaseModel = module.run(ctx, **options)
    except BaseException as exc:
        error = exc
        raise
    finally:
        for observe in TASK_OBSERVERS:
            observe(kind, time.perf_counter() - start, error)
    return result
