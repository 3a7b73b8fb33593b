"""Analysis tasks by name: one module each, imported lazily so the CLI starts light.

Every task is ``run(ctx: DesignContext, **options) -> pydantic model``; the CLI, the REST routes
and the batch executors all call :func:`run_task`.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from pydantic import BaseModel

from service.schemas.design import DesignDocument
from service.tasks.context import DesignContext

TASKS: dict[str, str] = {
    "spectrum": "service.tasks.spectrum",
}


def run_task(kind: str, design: DesignDocument | DesignContext, **options: Any) -> BaseModel:
    ctx = design if isinstance(design, DesignContext) else DesignContext(design)
    module = import_module(TASKS[kind])
    result: BaseModel = module.run(ctx, **options)
    return result
