"""`gtp serve [--host] [--port] [--db PATH] [--workers N] [--dask ADDRESS]`."""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", help="bind address (default 127.0.0.1, GTP_HOST)")
    parser.add_argument("--port", type=int, help="port (default 8000, GTP_PORT)")
    parser.add_argument("--db", help="SQLite job store path (GTP_DB)")
    parser.add_argument("--workers", type=int, help="local worker processes (default: cores)")
    parser.add_argument("--dask", help="Dask scheduler address, e.g. tcp://scheduler:8786")


def main(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError

    from analysis.errors import InvalidDesign
    from service.app import create_app
    from service.errors import describe_validation_error
    from service.settings import Settings

    given = {k: getattr(args, k) for k in ("host", "port", "db", "workers", "dask")}
    try:
        settings = Settings(**{k: v for k, v in given.items() if v is not None})
    except ValidationError as exc:
        raise InvalidDesign("", describe_validation_error(exc)) from None
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="info")
    return 0
