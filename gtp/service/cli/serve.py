"""`gtp serve [--host] [--port] [--db PATH] [--workers N] [--dask ADDRESS] [--http-workers N]`."""

from __future__ import annotations

import argparse
import math
import os
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fastapi import FastAPI

_FIELDS = ("host", "port", "db", "workers", "dask")
_BACKSTOP = 3  # s after the drain grace


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", help="bind address (default 127.0.0.1, GTP_HOST)")
    parser.add_argument("--port", type=int, help="port (default 8000, GTP_PORT)")
    parser.add_argument("--db", help="SQLite job store path (default gtp.sqlite3, GTP_DB)")
    parser.add_argument("--workers", type=int,
                        help="local worker processes for batch jobs (default: cores, GTP_WORKERS)")
    parser.add_argument("--dask", help="run batch jobs on this Dask scheduler, "
                                       "e.g. tcp://scheduler:8786 (GTP_DASK)")
    parser.add_argument("--http-workers", type=int, default=1, metavar="N",
                        help="HTTP server processes (default 1); each runs its own job runner "
                             "on the shared database")


def main(args: argparse.Namespace) -> int:
    from gtp.service.workers import expect_children

    expect_children()  # before anything starts a child process
    import uvicorn
    from pydantic import ValidationError

    from gtp.core.validation import describe_validation_error
    from gtp.errors import InvalidDesign
    from gtp.service.batch.store import JobStore
    from gtp.service.http.app import create_app
    from gtp.service.settings import Settings

    given = {k: getattr(args, k) for k in _FIELDS if getattr(args, k) is not None}
    try:
        settings = Settings(**given)
    except ValidationError as exc:
        raise InvalidDesign("", describe_validation_error(exc)) from None
    if args.http_workers < 1:
        raise InvalidDesign("--http-workers", "must be at least 1")
    # Fail here with a clear message rather than in the middle of the server's start-up.
    JobStore(settings.db).close()
    # The app logs each request itself (observability.py), so uvicorn's access log is off.
    # The app drains synchronous requests within the grace itself (503 to each); uvicorn's own
    # timeout is only the backstop for a request stuck elsewhere.
    grace = math.ceil(settings.drain_grace + _BACKSTOP)
    if args.http_workers == 1:
        uvicorn.run(create_app(settings), host=settings.host, port=settings.port,
                    log_level="info", timeout_graceful_shutdown=grace, access_log=False)
        return 0
    # Several processes need an import string; they read the same settings from the environment.
    os.environ.update({f"GTP_{k.upper()}": str(v) for k, v in given.items()})
    uvicorn.run("gtp.service.cli.serve:worker_app", factory=True, workers=args.http_workers,
                host=settings.host, port=settings.port, log_level="info",
                timeout_graceful_shutdown=grace, access_log=False)
    return 0


def worker_app() -> FastAPI:
    """One of ``--http-workers N`` uvicorn processes: it ends when the supervisor is killed."""
    from gtp.service.workers import expect_children, watch_parent

    watch_parent()  # the supervisor's pid, named by `gtp serve`
    expect_children()  # this process's forkserver watches this process
    from gtp.service.http.app import create_app

    return create_app()
