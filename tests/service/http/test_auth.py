"""Bearer tokens (GTP_API_TOKENS): 401 with a challenge on every /v1 route, open probes and
metrics, and jobs visible only to the token that created them (404 to others)."""

from __future__ import annotations

import hashlib
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from gtp.service.http.app import create_app
from gtp.service.http.security import principal_of
from gtp.service.settings import Settings

TOKEN_A, TOKEN_B = "token-alpha-0123456789", "token-bravo-9876543210"
CYCLE3 = {"graph": {"laplacian": [[1, -1, 0], [0, 1, -1], [-1, 0, 1]]}}


def _auth(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1,
                        api_tokens=f"{TOKEN_A}, {TOKEN_B}")
    with TestClient(create_app(settings)) as c:
        yield c


@pytest.fixture
def open_client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1))) as c:
        yield c


def _v1_operations(client: TestClient) -> list[tuple[str, str]]:
    paths = client.get("/openapi.json").json()["paths"]
    ops = [(method, path.replace("{job_id}", "some-id").replace("{k}", "0"))
           for path, item in paths.items() if path.startswith("/v1")
           for method in item]
    assert len(ops) >= 5, ops  # spectrum + the four jobs operations at least
    return ops


def test_every_v1_route_needs_a_token(client: TestClient) -> None:
    for method, path in _v1_operations(client):
        r = client.request(method, path, json=CYCLE3)
        assert r.status_code == 401, (method, path, r.status_code)
        assert r.headers["WWW-Authenticate"] == 'Bearer realm="gtp"'
        assert "missing bearer token" in r.json()["detail"]


def test_wrong_token_and_wrong_scheme(client: TestClient) -> None:
    r = client.post("/v1/spectrum", json=CYCLE3, headers=_auth("not-a-token"))
    assert r.status_code == 401
    assert r.json() == {"detail": "invalid bearer token"}
    assert 'error="invalid_token"' in r.headers["WWW-Authenticate"]
    r = client.post("/v1/spectrum", json=CYCLE3, headers={"Authorization": f"Basic {TOKEN_A}"})
    assert r.status_code == 401


def test_each_listed_token_is_accepted(client: TestClient) -> None:
    for token in (TOKEN_A, TOKEN_B):
        r = client.post("/v1/spectrum", json=CYCLE3, headers=_auth(token))
        assert r.status_code == 200, r.text
        assert r.json()["n"] == 3


def test_probes_docs_and_metrics_stay_open(client: TestClient) -> None:
    for path in ("/healthz", "/readyz", "/metrics", "/docs", "/openapi.json"):
        assert client.get(path).status_code == 200, path


def test_openapi_declares_bearer_scheme(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()
    assert schema["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    assert schema["paths"]["/v1/spectrum"]["post"]["security"] == [{"bearer": []}]
    assert "security" not in schema["paths"]["/healthz"]["get"]


def _submit(client: TestClient, token: str) -> str:
    r = client.post("/v1/jobs", json={"designs": [CYCLE3], "tasks": ["spectrum"]},
                    headers=_auth(token))
    assert r.status_code == 202, r.text
    job_id: str = r.json()["id"]
    return job_id


def _wait(client: TestClient, job_id: str, token: str) -> dict[str, Any]:
    deadline = time.monotonic() + 60
    while True:
        r = client.get(f"/v1/jobs/{job_id}", headers=_auth(token))
        assert r.status_code == 200, r.text
        doc: dict[str, Any] = r.json()
        if doc["status"] not in ("queued", "running") or time.monotonic() > deadline:
            return doc
        time.sleep(0.1)


def test_jobs_are_visible_only_to_their_token(client: TestClient) -> None:
    job_a = _submit(client, TOKEN_A)
    job_b = _submit(client, TOKEN_B)
    assert _wait(client, job_a, TOKEN_A)["status"] == "succeeded"

    r = client.get(f"/v1/jobs/{job_a}", headers=_auth(TOKEN_B))
    assert r.status_code == 404
    assert job_a in r.json()["detail"]
    assert client.delete(f"/v1/jobs/{job_a}", headers=_auth(TOKEN_B)).status_code == 404
    assert client.get(f"/v1/jobs/{job_a}", headers=_auth(TOKEN_A)).status_code == 200

    listed_a = [j["id"] for j in client.get("/v1/jobs", headers=_auth(TOKEN_A)).json()["jobs"]]
    listed_b = [j["id"] for j in client.get("/v1/jobs", headers=_auth(TOKEN_B)).json()["jobs"]]
    assert listed_a == [job_a]
    assert listed_b == [job_b]
    assert client.get(f"/v1/jobs/{job_b}").status_code == 401


def test_auth_off_means_open_routes(open_client: TestClient) -> None:
    assert open_client.post("/v1/spectrum", json=CYCLE3).status_code == 200
    # A token sent to a server without tokens is ignored, not an error.
    assert open_client.post("/v1/spectrum", json=CYCLE3, headers=_auth("x")).status_code == 200


def test_tokens_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GTP_API_TOKENS", f" {TOKEN_A},,{TOKEN_B} ,")
    assert Settings().tokens() == {TOKEN_A, TOKEN_B}
    assert TOKEN_A not in repr(Settings())  # a SecretStr: never printed
    monkeypatch.setenv("GTP_API_TOKENS", " , ")
    with pytest.raises(ValidationError, match="holds no token"):
        Settings()
    monkeypatch.delenv("GTP_API_TOKENS")
    assert Settings().tokens() == frozenset()


def test_principal_is_the_token_digest() -> None:
    assert principal_of(TOKEN_A) == hashlib.sha256(TOKEN_A.encode()).hexdigest()
    assert principal_of(TOKEN_A) != principal_of(TOKEN_B)
