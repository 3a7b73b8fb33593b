"""The one configuration object; every field can be set as an environment variable GTP_<NAME>."""

from __future__ import annotations

import os

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="GTP_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    db: str = Field("gtp.sqlite3", description="SQLite job store path")
    workers: int = Field(default_factory=lambda: os.cpu_count() or 1, ge=1)
    dask: str | None = Field(None, description="Dask scheduler address, e.g. tcp://host:8786")
    # Batch jobs (service/jobs.py).
    task_timeout: float = Field(600.0, gt=0, description="per-task timeout (s)")
    job_wall_time: float = Field(24 * 3600.0, gt=0, description="per-job wall-time cap (s)")
    max_designs: int = Field(10_000, ge=1, description="designs per job (more -> 413)")
    max_queued: int = Field(200_000, ge=1, description="pending items over all jobs (more -> 503)")
    drain_grace: float = Field(2.0, ge=0, description="on SIGTERM, wait this long for tasks")
