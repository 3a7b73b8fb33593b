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
