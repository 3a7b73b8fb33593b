"""The one configuration object; every field can be set as an environment variable GTP_<NAME>."""

from __future__ import annotations

import os
from typing import Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="GTP_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    db: str = Field("gtp.sqlite3", description="SQLite job store path")
    workers: int = Field(default_factory=lambda: os.cpu_count() or 1, ge=1)
    dask: str | None = Field(None, description="Dask scheduler address, e.g. tcp://host:8786")
    # Batch jobs (service/batch/jobs.py).
    task_timeout: float = Field(600.0, gt=0, description="per-task timeout (s)")
    job_wall_time: float = Field(24 * 3600.0, gt=0, description="per-job wall-time cap (s)")
    max_designs: int = Field(10_000, ge=1, description="designs per job (more -> 413)")
    max_queued: int = Field(200_000, ge=1, description="pending items over all jobs (more -> 503)")
    drain_grace: float = Field(2.0, ge=0, description="on SIGTERM, wait this long for tasks")
    plots_dir: str | None = Field(None, description="job figures cache (default: <db>.plots)")
    sync_cache: int = Field(0, ge=0, description="sync results kept in memory (0: off)")
    # Synchronous analyses (service/http/sync.py).
    sync_timeout: float = Field(
        30.0, gt=0, description="deadline of a synchronous analysis (s); past it -> 503"
    )
    sync_workers: int = Field(
        default_factory=lambda: os.cpu_count() or 1, ge=1,
        description="worker processes for synchronous analyses, per HTTP process",
    )
    max_series: int = Field(10_000, ge=1, description="series samples K per request (more -> 422)")
    # Auth, request limits and logging (service/http/security.py, limits.py, observability.py).
    api_tokens: SecretStr | None = Field(
        None, description="comma-separated bearer tokens; when set every /v1 route needs one"
    )
    max_body_bytes: int = Field(16 * 1024 * 1024, ge=1, description="request body cap (-> 413)")
    max_agents: int = Field(2000, ge=3, description="agents per design (more -> 422)")
    max_sim_steps: int = Field(
        2_000_000, ge=1, description="simulation steps t_sim/dt per design (more -> 422)"
    )
    log_format: Literal["json", "text"] = Field("json", description="server log lines")
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = "INFO"

    @field_validator("api_tokens")
    @classmethod
    def _some_token(cls, value: SecretStr | None) -> SecretStr | None:
        # A set-but-empty variable must not silently switch auth off.
        if value is not None and not _split(value.get_secret_value()):
            raise ValueError("GTP_API_TOKENS is set but holds no token")
        return value

    def tokens(self) -> frozenset[str]:
        """The accepted bearer tokens; empty when auth is off."""
        if self.api_tokens is None:
            return frozenset()
        return frozenset(_split(self.api_tokens.get_secret_value()))


def _split(tokens: str) -> list[str]:
    return [t.strip() for t in tokens.split(",") if t.strip()]
