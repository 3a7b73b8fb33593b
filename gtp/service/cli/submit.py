"""`gtp submit FILE... [--url URL] [--tasks T,...] [--wait]`: send designs as one batch job."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from gtp.core.loading import read_document
from gtp.errors import GtpError
from gtp.service.batch.store import TERMINAL_JOBS
from gtp.service.cli.client import add_connection_args, connect, request_json
from gtp.service.cli.output import bar, emit_json, job_items, write_stdout


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("files", nargs="+", metavar="FILE",
                        help="design documents (JSON or YAML, '-' for stdin), one design each")
    parser.add_argument("--tasks", default="spectrum",
                        help="comma-separated analyses to run on every design (default spectrum)")
    parser.add_argument("--wait", action="store_true",
                        help="wait for the job (progress on stderr: a bar on a terminal, a line "
                             "per change otherwise), then print it")
    parser.add_argument("--interval", type=float, default=0.5, help="poll interval with --wait (s)")
    add_connection_args(parser)


def show_progress(progress: dict[str, Any], status: str, last: tuple[str, str] | None,
                  terminal: bool) -> None:
    """A redrawn bar on a terminal; otherwise (CI logs, pipes) one line per change."""
    if terminal:
        sys.stderr.write(f"\r{bar(progress['done'], progress['total'])} {job_items(progress)} "
                         f"{status}" + ("\n" if status in TERMINAL_JOBS else ""))
    elif last != (job_items(progress), status):
        sys.stderr.write(f"job {status}: {job_items(progress)}\n")
    sys.stderr.flush()


def wait_for(client: Any, job_id: str, interval: float) -> dict[str, Any]:
    """Poll the job (progress only) until it ends, showing progress on stderr; return the full
    document."""
    terminal = sys.stderr.isatty()
    last: tuple[str, str] | None = None
    while True:
        doc = request_json(client, "GET", f"/v1/jobs/{job_id}", params={"results": "false"})
        status = doc["status"]
        show_progress(doc["progress"], status, last, terminal)
        last = (job_items(doc["progress"]), status)
        if status in TERMINAL_JOBS:
            full: dict[str, Any] = request_json(client, "GET", f"/v1/jobs/{job_id}")
            return full
        time.sleep(interval)


def labelled(content: Any, path: str) -> Any:
    """The design with its file name as ``name`` when it has none (job results carry it)."""
    if isinstance(content, dict) and "name" not in content and path != "-":
        return {"name": Path(path).name, **content}
    return content


def main(args: argparse.Namespace) -> int:
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    if not tasks:
        raise GtpError("--tasks", "give at least one task name")
    if args.interval <= 0:
        raise GtpError("--interval", "must be positive")
    # The server validates each design on its own, so a bad file fails only its own results.
    body = {"designs": [labelled(read_document(path), path) for path in args.files],
            "tasks": tasks}
    with connect(args) as client:
        job = request_json(client, "POST", "/v1/jobs", json=body)
        if not args.wait:
            write_stdout(job["id"] + "\n")
            return 0
        doc = wait_for(client, job["id"], args.interval)
    emit_json(doc)
    return 0 if doc["status"] == "succeeded" else 1
