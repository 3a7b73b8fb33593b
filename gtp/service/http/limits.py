"""Request limits, enforced before any work starts.

- Body size: an ASGI middleware answers 413 from the Content-Length header alone (at the route's
  first read, before a byte of the body is read), and stops a body without one (chunked) as soon
  as it passes the cap, so an oversized upload is never buffered.
- Design size: agents per design (``max_agents``) and simulation steps (``max_sim_steps``) are
  checked by the design schema's validators, before the Laplacian is even built, so a refusal is
  a 422 naming the field. Routes take their design through :data:`Design`, which validates the
  body with the server's caps as pydantic's validation context (a large body: in a worker, with
  the same caps); outside the server (the CLI, batch workers) there is no cap.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated

from fastapi import Depends, Request
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from gtp.core.limits import DesignLimits
from gtp.core.schemas.design import DesignDocument
from gtp.service.http.body import INLINE_BODY_BYTES, design_from_body, document_body, read_body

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


@dataclass(frozen=True)
class DesignInput:
    """A route's design: validated here (a small body) or the raw body, which the synchronous
    runner parses, validates and analyses in a worker process (see http/body.py)."""

    document: DesignDocument | None
    raw: bytes
    limits: DesignLimits


async def _design_input(request: Request) -> DesignInput:
    """The request body as a design, validated with this server's caps (a 422 otherwise)."""
    limits: DesignLimits = request.app.state.design_limits
    raw = await read_body(request)
    if len(raw) > INLINE_BODY_BYTES:
        return DesignInput(None, raw, limits)
    return DesignInput(design_from_body(raw, limits), raw, limits)


# A route's design parameter: ``design: Design`` (with ``openapi_extra=DESIGN_BODY``).
Design = Annotated[DesignInput, Depends(_design_input)]
DESIGN_BODY = document_body("#/components/schemas/DesignDocument",
                            "the design document (SPEC section 6), as JSON")


class LimitsMiddleware:
    """413 for oversized bodies."""

    def __init__(self, app: ASGIApp, max_body_bytes: int) -> None:
        self.app = app
        self.max_body_bytes = max_body_bytes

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
    app.add_middleware(LimitsMiddleware, max_body_bytes=settings.max_body_bytes)
    app.state.design_limits = DesignLimits(settings.max_agents, settings.max_sim_steps)
