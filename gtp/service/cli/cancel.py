"""`gtp cancel ID [--url URL]`: cancel a batch job (queued items never run); prints its summary."""

from __future__ import annotations

import argparse

from gtp.service.cli.client import add_connection_args, connect, request_json
from gtp.service.cli.output import emit_json


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("id", help="job id printed by `gtp submit`")
    add_connection_args(parser)


def main(args: argparse.Namespace) -> int:
    with connect(args) as client:
        emit_json(request_json(client, "POST", f"/v1/jobs/{args.id}/cancel"))
    return 0
