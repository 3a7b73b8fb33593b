"""Optional bearer-token auth for every /v1 route (tokens from ``GTP_API_TOKENS``).

The caller's identity (``request.state.principal``) is the SHA-256 hex digest of its token, so the
job store can record owners without ever holding a token; it is None when auth is off.
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Awaitable, Callable
from typing import Annotated, Any

from fastapi import HTTPException, Request, Security
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from gtp.service.settings import Settings

_REALM = 'Bearer realm="gtp"'
# Declared in OpenAPI only when the server has tokens (the document says what this server
# does); auto_error=False lets us answer with our own 401 and challenge header.
_SCHEME = HTTPBearer(
    auto_error=False,
    scheme_name="bearer",
    description="one of the tokens in GTP_API_TOKENS (only when the server sets it)",
)


def principal_of(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


class BearerAuth:
    """FastAPI dependency: 401 (with ``WWW-Authenticate: Bearer``) unless a listed token is sent.

    Async on purpose: it does no I/O, and a sync dependency would cost a thread hop per request.
    """

    def __init__(self, settings: Settings) -> None:
        self._digests = tuple(principal_of(t) for t in sorted(settings.tokens()))

    @property
    def enabled(self) -> bool:
        return bool(self._digests)

    async def __call__(
        self,
        request: Request,
        credentials: Annotated[HTTPAuthorizationCredentials | None, Security(_SCHEME)],
    ) -> str | None:
        principal = self._authenticate(credentials)
        request.state.principal = principal
        return principal

    def _authenticate(self, credentials: HTTPAuthorizationCredentials | None) -> str | None:
        if not self.enabled:
            return None
        if credentials is None:
            raise _unauthorized("missing bearer token: send 'Authorization: Bearer <token>'", "")
        digest = principal_of(credentials.credentials)
        # Compare against every digest so the time taken does not depend on which one matched.
        matches = [hmac.compare_digest(digest, known) for known in self._digests]
        if not any(matches):
            raise _unauthorized("invalid bearer token", ', error="invalid_token"')
        return digest


def auth_dependency(settings: Settings) -> Callable[..., Awaitable[Any]]:
    """The /v1 routers' dependency: the bearer check when tokens are set, else open access
    (no security scheme in OpenAPI, no Authorization header expected)."""
    auth = BearerAuth(settings)
    if auth.enabled:
        return auth

    async def open_access(request: Request) -> None:
        request.state.principal = None

    return open_access


def _unauthorized(message: str, challenge_suffix: str) -> HTTPException:
    return HTTPException(
        status_code=401, detail=message, headers={"WWW-Authenticate": _REALM + challenge_suffix}
    )
