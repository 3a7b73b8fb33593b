"""`gtp jobs [--limit N] [--offset K] [--format json|table]`: the caller's batch jobs, newest
first."""

from __future__ import annotations

import argparse
from typing import Any

from gtp.service.cli.client import add_connection_args, connect, request_json
from gtp.service.cli.output import emit_json, job_items, write_stdout


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--limit", type=int, default=20, help="jobs per page (default 20)")
    parser.add_argument("--offset", type=int, default=0, help="jobs to skip (newest first)")
    parser.add_argument("--format", choices=["json", "table"], default="json")
    add_connection_args(parser)


def table(page: dict[str, Any]) -> str:
    jobs = page["jobs"]
    lines = [f"{'id':<32}  {'status':<9}  {'items':<24}  {'created (UTC)':<19}  tasks"]
    for job in jobs:
        created = job["created"].replace("T", " ")[:19]
        lines.append(f"{job['id']:<32}  {job['status']:<9}  {job_items(job['progress']):<24}  "
                     f"{created:<19}  {','.join(job['tasks'])}")
    first, total = page["offset"] + 1, page["total"]
    if not jobs:
        lines.append(f"no jobs from number {first} on ({total} in all)" if total else "no jobs")
    else:
        more = f"; next page: --offset {page['next_offset']}" if page.get("next_offset") else ""
        lines.append(f"jobs {first}-{first + len(jobs) - 1} of {total}, newest first{more}")
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    params = {"limit": str(args.limit), "offset": str(args.offset)}
    with connect(args) as client:
        page = request_json(client, "GET", "/v1/jobs", params=params)
    if args.format == "table":
        write_stdout(table(page) + "\n")
    else:
        emit_json(page)
    return 0
