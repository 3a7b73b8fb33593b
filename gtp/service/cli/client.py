"""The HTTP client side of `gtp submit` / `gtp status`: server URL, token, error mapping."""

from __future__ import annotations

import argparse
import os
from typing import Any

from gtp.analysis.errors import GtpError

DEFAULT_URL = "http://127.0.0.1:8000"


def add_connection_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--url", default=os.environ.get("GTP_URL", DEFAULT_URL),
                        help=f"server base URL (default {DEFAULT_URL}, GTP_URL)")
    parser.add_argument("--token", default=os.environ.get("GTP_TOKEN"),
                        help="bearer token when the server requires one (GTP_TOKEN)")
    parser.add_argument("--timeout", type=float, default=30.0, help="HTTP timeout (s)")


def connect(args: argparse.Namespace) -> Any:
    import httpx  # only the client commands need it

    headers = {"Authorization": f"Bearer {args.token}"} if args.token else {}
    return httpx.Client(base_url=args.url, headers=headers, timeout=args.timeout)


def request_json(client: Any, method: str, path: str, **kwargs: Any) -> Any:
    """The response's JSON; a refused request or an unreachable server becomes a GtpError."""
    import httpx

    try:
        response = client.request(method, path, **kwargs)
    except httpx.HTTPError as err:
        raise GtpError("--url", f"cannot reach the server at {client.base_url} ({err})") from None
    if response.status_code >= 400:
        try:
            detail = response.json().get("detail", response.text)
        except ValueError:
            detail = response.text
        raise GtpError("", f"server answered {response.status_code}: {detail}")
    return response.json()
