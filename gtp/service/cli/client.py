"""The HTTP client side of `gtp submit` / `gtp status`: server URL, token, error mapping.

Built on urllib so that the client commands work on the base install (no HTTP library extra).
"""

from __future__ import annotations

import argparse
import json as jsonlib
import os
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from gtp.errors import GtpError

DEFAULT_URL = "http://127.0.0.1:8000"


def default_url() -> str:
    """GTP_URL, else the local server on GTP_PORT (the port `gtp serve` reads), else 8000."""
    if os.environ.get("GTP_URL"):
        return os.environ["GTP_URL"]
    port = os.environ.get("GTP_PORT")
    return f"http://127.0.0.1:{port}" if port else DEFAULT_URL


def add_connection_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--url", default=default_url(),
                        help=f"server base URL (default GTP_URL, else http://127.0.0.1:GTP_PORT, "
                             f"else {DEFAULT_URL})")
    parser.add_argument("--token", default=os.environ.get("GTP_TOKEN"),
                        help="bearer token when the server requires one (GTP_TOKEN)")
    parser.add_argument("--timeout", type=float, default=30.0, help="HTTP timeout (s)")


@dataclass(frozen=True)
class Connection:
    """Where and how to send requests; a context manager so callers read as with a session."""

    base_url: str
    timeout: float
    headers: dict[str, str] = field(default_factory=dict)

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc: object) -> None:
        return None


def connect(args: argparse.Namespace) -> Connection:
    headers = {"Authorization": f"Bearer {args.token}"} if args.token else {}
    return Connection(base_url=args.url.rstrip("/"), timeout=args.timeout, headers=headers)


def request_json(client: Connection, method: str, path: str, *,
                 params: Mapping[str, str] | None = None, json: Any = None) -> Any:
    """The response's JSON; a refused request or an unreachable server becomes a GtpError."""
    url = client.base_url + path + (f"?{urllib.parse.urlencode(params)}" if params else "")
    headers = dict(client.headers)
    data = None
    if json is not None:
        data = jsonlib.dumps(json).encode()
        headers["Content-Type"] = "application/json"
    request = urllib.request.Request(url, data=data, headers=headers, method=method)
    try:
        with urllib.request.urlopen(request, timeout=client.timeout) as response:
            body: bytes = response.read()
    except urllib.error.HTTPError as err:  # before URLError: an answer, not a connection failure
        raise GtpError("", f"server answered {err.code}: {_detail(err.read())}") from None
    except (urllib.error.URLError, OSError, ValueError) as err:  # ValueError: malformed URL
        reason = err.reason if isinstance(err, urllib.error.URLError) else err
        raise GtpError("--url",
                       f"cannot reach the server at {client.base_url} ({reason})") from None
    return jsonlib.loads(body)


def _detail(body: bytes) -> str:
    text = body.decode(errors="replace")
    try:
        doc = jsonlib.loads(text)
    except ValueError:
        return text
    return str(doc.get("detail", text)) if isinstance(doc, dict) else text
