"""Request bodies, read by the routes themselves (not by FastAPI), so that

- the bearer token is checked before a byte of the body is read: FastAPI reads a declared body
  before it resolves any dependency, auth included; these routes declare none (their OpenAPI
  request body is added by :func:`document_body`), and the auth dependency of the router runs
  before the body dependency;
- a large body never stalls the event loop: JSON parsing and pydantic validation hold the GIL
  (a 12.7 MiB design takes seconds), so a thread would stall the loop as well. A body above
  :data:`INLINE_BODY_BYTES` is only collected here; the synchronous analyses parse, validate and
  run it in a worker process, a batch job's body is parsed and validated in one;
- every body is UTF-8 JSON, as the CLI reads files (json.loads would also accept UTF-16/32).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from gtp.core.limits import DesignLimits
from gtp.core.validation import clip
from gtp.errors import InvalidDesign

if TYPE_CHECKING:  # at run time only the HTTP process has a request (workers import this too)
    from fastapi import Request

    from gtp.core.schemas.design import DesignDocument

# Below this, parsing and validating on the loop (~1 ms per 10 KiB) is cheaper than a hand-off.
INLINE_BODY_BYTES = 64 * 1024
_JSON_TYPES = ("application/json", "application/problem+json")


def _check_media_type(request: Request) -> None:
    """A body is JSON: say so when the client sent it as something else (text/plain, a form)."""
    given = request.headers.get("content-type")
    if given is None:
        return
    media = given.split(";")[0].strip().lower()
    if media not in _JSON_TYPES and not media.endswith("+json"):
        raise InvalidDesign("body", f"must be a JSON document sent as application/json, got "
                                    f"Content-Type {clip(media)}")


async def read_body(request: Request) -> bytes:
    """The raw body (the size cap of http/limits.py applies while it is read)."""
    _check_media_type(request)
    return await request.body()


def parse_json(raw: bytes) -> Any:
    """The body as JSON, or InvalidDesign naming the body (UTF-8 only, as the CLI reads)."""
    if not raw.strip():
        raise InvalidDesign("body", "is empty: send a JSON document")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InvalidDesign("body", "cannot be read as JSON (not UTF-8 text)") from None
    from gtp.core.loading import MAX_NESTING, json_nesting

    if text.count("[") + text.count("{") > MAX_NESTING and json_nesting(text) > MAX_NESTING:
        raise InvalidDesign("body", f"is nested deeper than {MAX_NESTING} levels")
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise InvalidDesign("body", f"not valid JSON ({err.msg} at character {err.pos})") from None
    except ValueError as err:  # an integer literal over Python's digit limit
        raise InvalidDesign("body", f"not valid JSON ({str(err).split(':')[0]})") from None


def design_from_body(raw: bytes, limits: DesignLimits) -> DesignDocument:
    """A body as a validated design within ``limits``, or InvalidDesign naming the field."""
    from gtp.core.loading import validate_design

    content = parse_json(raw)
    if not isinstance(content, dict):
        raise InvalidDesign("body", "must be a JSON object (a design document)")
    return validate_design(content, limits=limits)


def document_body(schema_ref: str, description: str) -> dict[str, Any]:
    """The ``openapi_extra`` of a route that reads its body itself: a required JSON body."""
    return {"requestBody": {
        "required": True, "description": description,
        "content": {"application/json": {"schema": {"$ref": schema_ref}}},
    }}
