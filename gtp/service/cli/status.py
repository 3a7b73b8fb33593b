"""`gtp status ID [--url URL] [--no-results]`: print a batch job's status and results."""

from __future__ import annotations

import argparse

from gtp.service.cli.client import add_connection_args, connect, request_json
from gtp.service.cli.output import emit_json


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("id", help="job id printed by `gtp submit`")
    parser.add_argument("--no-results", action="store_true",
                        help="only status and progress, not the per-design results")
    add_connection_args(parser)


def main(args: argparse.Namespace) -> int:
    with connect(args) as client:
        params = {"results": "false"} if args.no_results else None
        emit_json(request_json(client, "GET", f"/v1/jobs/{args.id}", params=params))
    return 0
