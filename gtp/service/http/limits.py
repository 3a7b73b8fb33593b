"""Request limits, enforced before any work starts.

- Body size: an ASGI middleware answers 413 from the Content-Length header alone (at the route's
  first read, before a byte of the body is read), and stops a body without one (chunked) as soon
  as it passes the cap, so an oversized upload is never buffered.
- Design size: agents per design (``max_agents``) and simulation steps (``max_sim_steps``) are
  checked by the design schema's validators, before the Laplacian is even built, so a refusal is
  a 422 naming the field. The middleware publishes the server's caps in a context variable for
  the duration of each request; outside a request (the CLI, batch workers) there is no cap.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from gtp.service.design_limits import DesignLimits, design_limits

if TYPE_CHECKING:
    from fastapi import FastAPI

    from gtp.service.settings import Settings


class BodyTooLarge(HTTPException):
    """Raised from ``receive``; an HTTPException so FastAPI's body reader re-raises it as is."""

    def __init__(self, cap: int) -> None:
        super().__init__(
            status_code=413,
            detail=f"request body exceeds this server's limit of {cap} bytes (GTP_MAX_BODY_BYTES)",
        )


class LimitsMiddleware:
    """413 for oversized bodies; publishes the design limits while the request runs."""

    def __init__(self, app: ASGIApp, max_body_bytes: int, limits: DesignLimits) -> None:
        self.app = app
        self.max_body_bytes = max_body_bytes
        self.limits = limits

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        too_large = BodyTooLarge(self.max_body_bytes)
        declared = _content_length(scope)
        received = 0
        started = False

        async def receive_capped() -> Message:
            nonlocal received
            # Refused at the first read, not before routing, so metrics see the route's name.
            if declared is not None and declared > self.max_body_bytes:
                raise too_large
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_body_bytes:
                    raise too_large
            return message

        async def send_tracked(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        with design_limits(self.limits):
            try:
                await self.app(scope, receive_capped, send_tracked)
            except BodyTooLarge:
                if started:
                    raise
                await _send_error(send, too_large)


def _content_length(scope: Scope) -> int | None:
    for name, value in scope.get("headers", ()):
        if name == b"content-length":
            try:
                return int(value)
            except ValueError:
                return None
    return None


async def _send_error(send: Send, error: HTTPException) -> None:
    body = json.dumps({"detail": error.detail}).encode()
    await send({
        "type": "http.response.start",
        "status": error.status_code,
        "headers": [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),
            (b"connection", b"close"),
        ],
    })
    await send({"type": "http.response.body", "body": body})


def install_limits(app: FastAPI, settings: Settings) -> None:
    app.add_middleware(
        LimitsMiddleware,
        max_body_bytes=settings.max_body_bytes,
        limits=DesignLimits(settings.max_agents, settings.max_sim_steps),
    )
