"""Large bodies never stall the event loop, and the bearer token is checked before a byte of the
body is read (issue 22, findings 1 and 9)."""

from __future__ import annotations

import asyncio
import json
import statistics
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from gtp.service.http.app import create_app
from gtp.service.http.body import INLINE_BODY_BYTES
from gtp.service.settings import Settings
from tests.helpers import serve

TOKEN = "token-big-bodies-0123456789"
CYCLE3 = {"graph": {"laplacian": [[1, -1, 0], [0, 1, -1], [-1, 0, 1]]}}


def big_design(agents: int = 30, edges: int = 330_000) -> bytes:
    """The red team's body: 30 agents, 330 000 edges (every ordered pair, over and over)."""
    pairs = [(a, b) for a in range(agents) for b in range(agents) if a != b]
    listed = [{"from": pairs[k % len(pairs)][0], "to": pairs[k % len(pairs)][1], "weight": 1.0}
              for k in range(edges)]
    return json.dumps({"graph": {"edges": listed, "n": agents}}).encode()


def _asgi_post(app: Any, path: str, headers: list[tuple[bytes, bytes]]) -> tuple[int, int]:
    """POST ``path`` straight to the ASGI app with a 12 MiB Content-Length whose body never
    comes: (status, times the app asked for the body)."""
    asked = 0
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        nonlocal asked
        asked += 1
        await asyncio.sleep(3600)  # a client that never sends its body
        raise AssertionError("unreachable")

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1",
             "method": "POST", "scheme": "http", "path": path, "raw_path": path.encode(),
             "query_string": b"", "root_path": "", "client": ("127.0.0.1", 1),
             "server": ("127.0.0.1", 80),
             "headers": [(b"content-type", b"application/json"),
                         (b"content-length", str(12 * 2**20).encode()), *headers]}

    async def run() -> None:
        await asyncio.wait_for(app(scope, receive, send), timeout=5)

    asyncio.run(run())
    return sent[0]["status"], asked


@pytest.mark.parametrize("path", ["/v1/spectrum", "/v1/margins", "/v1/jobs"])
def test_the_token_is_checked_before_the_body_is_read(tmp_path: Path, path: str) -> None:
    app = create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1, api_tokens=TOKEN))
    assert _asgi_post(app, path, []) == (401, 0)
    assert _asgi_post(app, path, [(b"authorization", b"Bearer wrong")]) == (401, 0)


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    db = tmp_path_factory.mktemp("bodies") / "jobs.sqlite3"
    return TestClient(create_app(Settings(db=str(db), workers=1, sync_workers=1)))


def test_a_large_body_is_answered_like_a_small_one(client: TestClient) -> None:
    """Above INLINE_BODY_BYTES the worker parses, validates and analyses: same answer, same
    refusals (caps included)."""
    n = 40
    ring = {"graph": {"edges": [{"from": (i + 1) % n, "to": i, "weight": 1.0 + i / 1e3}
                                for i in range(n)], "n": n}}
    small = client.post("/v1/spectrum", json=ring)
    big = json.dumps(ring, indent=INLINE_BODY_BYTES // 300)  # the same design, spaced out
    assert len(big) > INLINE_BODY_BYTES
    large = client.post("/v1/spectrum", content=big, headers={"content-type": "application/json"})
    assert small.status_code == large.status_code == 200
    assert small.json() == large.json()
    bad = big.replace('"n": 40', '"n": -1')
    refused = client.post("/v1/spectrum", content=bad,
                          headers={"content-type": "application/json"})
    assert refused.status_code == 422 and refused.json()["detail"].startswith("graph.n: ")


@pytest.mark.parametrize(("content", "media", "message"), [
    ('{"graph": 1}'.encode("utf-32"), "application/json",
     "body: cannot be read as JSON (not UTF-8 text)"),
    (b"graph: [1, 2", "text/plain",
     "body: must be a JSON document sent as application/json, got Content-Type text/plain"),
    (b"", "application/json", "body: is empty: send a JSON document"),
    (b"[1, 2]", "application/json", "body: must be a JSON object (a design document)"),
])
def test_bodies_that_are_not_json_objects_name_the_body(client: TestClient, content: bytes,
                                                       media: str, message: str) -> None:
    """UTF-32 is refused as the CLI refuses it (both read UTF-8); text/plain names the body."""
    for path in ("/v1/spectrum", "/v1/jobs"):
        r = client.post(path, content=content, headers={"content-type": media})
        assert r.status_code == 422, (path, r.text)
        if path == "/v1/spectrum" or "object" not in message:
            assert r.json()["detail"] == message, path


def test_the_cli_refuses_utf32_too(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gtp.service.cli.main import main

    path = tmp_path / "d.json"
    path.write_bytes(json.dumps(CYCLE3).encode("utf-32"))
    assert main(["spectrum", str(path)]) == 2
    assert "cannot be read" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_healthz_stays_fast_while_two_huge_bodies_are_analysed(tmp_path: Path) -> None:
    """Two 12.7 MiB POST /v1/spectrum in flight: /healthz p99 under 0.5 s (it was 4.1 s while
    the event loop parsed the bodies; a fresh-clone run at load 4-5 on 2 cores gave 54.6 ms, so
    a 50 ms bar failed on load, not on a blocked loop)."""
    body = big_design()
    assert 12 * 2**20 < len(body) < 16 * 2**20
    answers: list[int] = []
    with serve(tmp_path / "jobs.sqlite3", workers=1,
               env={"GTP_SYNC_WORKERS": "2", "GTP_SYNC_TIMEOUT": "120"}) as server:
        def post() -> None:
            with httpx.Client(base_url=server.url, timeout=180) as c:
                answers.append(c.post("/v1/spectrum", content=body,
                                      headers={"content-type": "application/json"}).status_code)

        posts = [threading.Thread(target=post) for _ in range(2)]
        latencies = []
        with server.client() as c:
            c.get("/healthz")  # connection open before the clock starts
            for thread in posts:
                thread.start()
            for _ in range(20_000):  # bounded: ~100 s at 5 ms per probe
                if not any(t.is_alive() for t in posts):
                    break
                start = time.perf_counter()
                assert c.get("/healthz").status_code == 200
                latencies.append(time.perf_counter() - start)
                time.sleep(0.005)
        for thread in posts:
            thread.join(timeout=180)
    assert answers == [200, 200]
    assert len(latencies) > 20
    p99 = statistics.quantiles(latencies, n=100)[98]
    assert p99 < 0.5, f"/healthz p99 {p99 * 1e3:.1f} ms over {len(latencies)} probes"
