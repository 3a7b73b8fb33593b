"""`gtp submit FILE... [--url URL] [--tasks T,...] [--wait]`: send designs as one batch job."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from gtp.analysis.errors import GtpError
from gtp.service.cli.client import add_connection_args, connect, request_json
from gtp.service.cli.output import emit_json
from gtp.service.loading import read_document

_TERMINAL = ("succeeded", "failed", "cancelled")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE",
                        help="design documents (JSON or YAML, '-' for stdin), one design each")
    parser.add_argument("--tasks", default="spectrum",
                        help="comma-separated analyses to run on every design (default spectrum)")
    parser.add_argument("--wait", action="store_true",
                        help="wait for the job with a progress bar on stderr, then print it")
    parser.add_argument("--interval", type=float, default=0.5, help="poll interval with --wait (s)")
    add_connection_args(parser)


def _bar(done: int, total: int, status: str, width: int = 30) -> str:
    filled = width * done // total if total else width
    return f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {status}"


def wait_for(client: Any, job_id: str, interval: float) -> dict[str, Any]:
    """Poll the job (progress only, bar on stderr) until it ends; return the full document."""
    while True:
        doc = request_json(client, "GET", f"/v1/jobs/{job_id}", params={"results": "false"})
        done, total = doc["progress"]["done"], doc["progress"]["total"]
        sys.stderr.write(_bar(done, total, doc["status"]))
        sys.stderr.flush()
        if doc["status"] in _TERMINAL:
            sys.stderr.write("\n")
            full: dict[str, Any] = request_json(client, "GET", f"/v1/jobs/{job_id}")
            return full
        time.sleep(interval)


def main(args: argparse.Namespace) -> int:
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    if not tasks:
        raise GtpError("--tasks", "give at least one task name")
    if args.interval <= 0:
        raise GtpError("--interval", "must be positive")
    # The server validates each design on its own, so a bad file fails only its own results.
    body = {"designs": [read_document(path) for path in args.files], "tasks": tasks}
    with connect(args) as client:
        job = request_json(client, "POST", "/v1/jobs", json=body)
        if not args.wait:
            sys.stdout.write(job["id"] + "\n")
            return 0
        doc = wait_for(client, job["id"], args.interval)
    emit_json(doc)
    return 0 if doc["status"] == "succeeded" else 1
