"""Batch job documents: the request, the status with per-design results, and the job list."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Self

from pydantic import BaseModel, Field, WithJsonSchema, field_validator, model_validator

from gtp.core.schemas.common import StrictModel, Text
from gtp.core.tasks import TASKS
from gtp.core.validation import clip, register_key_root
from gtp.errors import InvalidDesign
from gtp.service.batch.store import ItemState, JobState

# Each design is validated on its own when the job is stored, so the body accepts any value;
# documented as a design document, so clients and Swagger see the real shape.
JobDesign = Annotated[Any, WithJsonSchema({"$ref": "#/components/schemas/DesignDocument"})]


class JobRequest(StrictModel):
    designs: list[JobDesign] = Field(
        min_length=1,
        description="design documents (the same as POST /v1/spectrum takes); each is validated "
        "on its own, so an invalid design fails only its own results",
    )
    tasks: list[Text] = Field(
        default_factory=lambda: ["spectrum"], min_length=1,
        description="analyses to run on every design: " + ", ".join(sorted(TASKS)),
    )
    options: dict[Text, dict[Text, Any]] = Field(
        default_factory=dict,
        description="per task, the options its POST /v1/<task> route takes as query parameters, "
        'e.g. {"simulate": {"series": 100}}; they apply to every design of the job',
    )

    @field_validator("tasks")
    @classmethod
    def _known_tasks(cls, tasks: list[str]) -> list[str]:
        unknown = [t for t in tasks if t not in TASKS]
        if unknown:
            raise ValueError(f"unknown task {clip(unknown[0])!r}; available: "
                             f"{', '.join(sorted(TASKS))}")
        if len(set(tasks)) != len(tasks):
            raise ValueError("each task may be given once")
        return tasks

    @model_validator(mode="after")
    def _known_options(self) -> Self:
        """Each option is one the task's REST route takes, checked as the route checks it."""
        for task, given in self.options.items():
            if task not in self.tasks:
                raise ValueError(f"options.{clip(task)}: {clip(task)!r} is not one of the job's "
                                 "tasks")
            offered = {o.name: o for o in TASKS[task].http_options}
            for name, value in given.items():
                if name not in offered:
                    available = ", ".join(offered) or "none"
                    raise ValueError(f"options.{task}.{clip(name)}: unknown option of {task!r} "
                                     f"(available: {available})")
                try:
                    offered[name].validate(value, f"options.{task}.{name}")
                except InvalidDesign as err:
                    raise ValueError(str(err)) from None
        return self

    def task_options(self, task: str) -> dict[str, Any]:
        """The options of ``task`` as its runner takes them (validated, not-given left out)."""
        offered = {o.name: o for o in TASKS[task].http_options}
        return {name: offered[name].validate(value, name)
                for name, value in self.options.get(task, {}).items() if value is not None}


class Progress(BaseModel):
    done: int = Field(description="(design, task) items that ran to an end: a result or an "
                                  "error (cancelled items are not counted here)")
    cancelled: int = Field(0, description="items cancelled before they finished (never ran, or "
                                          "dropped while running)")
    total: int = Field(description="(design, task) items in the job")


class JobResult(BaseModel):
    design: int = Field(description="index of the design in the request (from 0)")
    label: str | None = Field(None, description="the design's `name` (gtp submit sets the file "
                                                "name); null for an invalid design")
    task: str = Field(description="the task's name")
    status: ItemState = Field(description="pending, running, done, error or cancelled")
    result: dict[str, Any] | None = Field(None, description="the task's document, when done")
    error: str | None = Field(None, description="why this item failed, when it did")


class JobSummary(BaseModel):
    id: str = Field(description="job id (32 hex digits)")
    status: JobState = Field(description="queued, running, succeeded, failed or cancelled")
    progress: Progress = Field(description="done, cancelled and total (design, task) items")
    tasks: list[Text] = Field(description="tasks run on every design")
    created: datetime = Field(description="when the job was stored (UTC)")
    started: datetime | None = Field(None, description="when its first item started (UTC)")
    finished: datetime | None = Field(None, description="when its last item ended (UTC)")
    error: str | None = Field(None, description="why the job as a whole failed, when it did")


class JobStatus(JobSummary):
    results: list[JobResult] = Field(
        description="one entry per (design, task) in request order; empty with ?results=false"
    )


class JobPage(BaseModel):
    jobs: list[JobSummary] = Field(description="the caller's jobs on this page, newest first")
    total: int = Field(description="the caller's jobs in all")
    limit: int = Field(description="page size asked for")
    offset: int = Field(description="jobs skipped before this page")
    next_offset: int | None = Field(None, description="offset of the next page, if any")


class PlotLink(BaseModel):
    name: str = Field(description="figure name (the file name without .png)")
    url: str = Field(description="where to GET the PNG")


class JobPlots(BaseModel):
    design: int = Field(description="index of the design in the job (from 0)")
    plots: list[PlotLink] = Field(description="every figure of the design, with its URL")


register_key_root(JobRequest)
