"""The probes' documents: ``GET /healthz`` (liveness) and ``GET /readyz`` (readiness)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field


class Health(BaseModel):
    status: Literal["ok"] = Field("ok", description="always 'ok': the process answers")


class Readiness(BaseModel):
    ready: bool = Field(description="true when the server takes work: store and executor usable, "
                                    "not draining (the status is then 200, else 503)")
    store: bool = Field(description="the job store accepts a write transaction")
    executor: bool = Field(description="the job runner is alive and its executor takes work")
    executor_kind: str | None = Field(None, description="'local' (process pool) or 'dask'")
    capacity: int = Field(0, description="items the executor runs at once")
    queued: int | None = Field(None, description="items waiting in the store (null when the "
                                                 "store cannot be read)")
    draining: bool = Field(False, description="true after SIGTERM: running work finishes, new "
                                              "work is refused")
    detail: str | None = Field(None, description="why the store could not be opened, if so")
