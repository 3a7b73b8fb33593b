"""Request limits: 413 for big bodies before they are read, 422 naming the field for designs
with too many agents or simulation steps before any work, and error bodies without tracebacks."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from collections.abc import Iterator, MutableMapping
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

import gtp.core.schemas.design
import gtp.service.http.sync
from gtp.core.limits import DesignLimits
from gtp.core.loading import validate_design
from gtp.errors import InvalidDesign
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import PAPER_JSON

MIB = 1024 * 1024
JSON = {"content-type": "application/json"}


def _client(tmp_path: Path, **limits: Any) -> TestClient:
    return TestClient(create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1,
                                          **limits)))


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with _client(tmp_path, max_agents=10, max_sim_steps=200_000) as c:
        yield c


def test_defaults() -> None:
    s = Settings()
    assert (s.max_body_bytes, s.max_agents, s.max_sim_steps) == (16 * MIB, 2000, 2_000_000)


@pytest.mark.parametrize("path", ["/v1/spectrum", "/v1/jobs"])
def test_24_mib_body_is_refused_with_413(client: TestClient, path: str) -> None:
    r = client.post(path, content=b" " * (24 * MIB), headers=JSON)
    assert r.status_code == 413
    assert r.json() == {"detail": f"request body exceeds this server's limit of {16 * MIB} bytes "
                                  "(GTP_MAX_BODY_BYTES)"}


def test_body_under_the_cap_is_served(tmp_path: Path) -> None:
    body = PAPER_JSON.read_bytes()
    with _client(tmp_path, max_body_bytes=len(body)) as c:
        assert c.post("/v1/spectrum", content=body, headers=JSON).status_code == 200
    with _client(tmp_path, max_body_bytes=len(body) - 1) as c:
        assert c.post("/v1/spectrum", content=body, headers=JSON).status_code == 413


def test_chunked_body_is_cut_off_at_the_cap(tmp_path: Path) -> None:
    """No Content-Length: the middleware stops reading as soon as the cap is passed."""
    app = create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1, max_body_bytes=1000))
    reads = 0

    async def receive() -> dict[str, Any]:
        nonlocal reads
        reads += 1
        return {"type": "http.request", "body": b" " * 400, "more_body": reads < 100}

    sent: list[MutableMapping[str, Any]] = []

    async def send(message: MutableMapping[str, Any]) -> None:
        sent.append(message)

    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": "POST",
             "scheme": "http", "path": "/v1/spectrum", "raw_path": b"/v1/spectrum",
             "root_path": "", "query_string": b"", "server": ("test", 80),
             "headers": [(b"content-type", b"application/json"), (b"host", b"test")]}
    asyncio.run(app(scope, receive, send))
    assert sent[0]["status"] == 413
    assert reads == 3  # 1200 bytes > 1000: nothing after the chunk that crossed the cap
    assert b"GTP_MAX_BODY_BYTES" in sent[1]["body"]


def _never(*_: Any) -> Any:
    raise AssertionError("the graph was built although the design is over the limit")


@pytest.mark.parametrize(("graph", "field"), [
    ({"edges": [{"from": i, "to": i + 1} for i in range(10)], "n": 11}, "graph.n"),
    ({"adjacency": [[0.0] * 11 for _ in range(11)]}, "graph.adjacency"),
    ({"laplacian": [[0.0] * 11 for _ in range(11)]}, "graph.laplacian"),
])
def test_too_many_agents_is_422_naming_the_field_before_any_work(
    client: TestClient, graph: dict[str, Any], field: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    for builder in ("laplacian", "edge_list", "validate_laplacian"):
        monkeypatch.setattr(gtp.core.schemas.design, builder, _never)
    r = client.post("/v1/spectrum", json={"graph": graph})
    assert r.status_code == 422
    assert r.json() == {"detail": f"{field}: 11 agents exceed this server's limit of 10 "
                                  "(GTP_MAX_AGENTS)"}


@pytest.mark.parametrize("n", ["8000", 2500.0, 11.0, "11", True])
def test_the_agent_cap_cannot_be_bypassed_with_a_string_or_float_n(
    client: TestClient, n: Any
) -> None:
    chain = [{"from": i, "to": i + 1} for i in range(10)]
    r = client.post("/v1/spectrum", json={"graph": {"edges": chain, "n": n}})
    assert r.status_code == 422
    assert r.json()["detail"] == "graph.n: Input should be a valid integer"


def test_too_many_simulation_steps_is_422_naming_simulation_dt(client: TestClient) -> None:
    doc = json.loads(PAPER_JSON.read_text())
    doc["simulation"]["dt"] = 1e-4  # 1e6 steps over t_sim = 100 s: more than 2e5
    r = client.post("/v1/spectrum", json=doc)
    assert r.status_code == 422
    assert r.json()["detail"].startswith("simulation.dt: t_sim/dt = 1e+06 steps exceed this "
                                         "server's limit of 200000 (GTP_MAX_SIM_STEPS)")
    doc["simulation"]["dt"] = 1e-3
    assert client.post("/v1/spectrum", json=doc).status_code == 200


@pytest.mark.parametrize(("n", "needle"), [(11, "GTP_MAX_AGENTS"), ("8000", "valid integer"),
                                           (2500.0, "valid integer")])
def test_job_designs_are_held_to_the_same_limits(client: TestClient, n: Any, needle: str
                                                 ) -> None:
    big = {"graph": {"edges": [], "n": n}}
    r = client.post("/v1/jobs", json={"designs": [big], "tasks": ["spectrum"]})
    assert r.status_code == 202
    results = client.get(f"/v1/jobs/{r.json()['id']}").json()["results"]
    assert [res["status"] for res in results] == ["error"]
    assert results[0]["error"].startswith("designs[0]: graph.n: ") and needle in results[0]["error"]


def test_limits_are_passed_explicitly() -> None:
    """The CLI and batch workers validate without the server's caps; the server passes its
    own (no state is shared between validations)."""
    chain = {"graph": {"edges": [{"from": i, "to": i + 1} for i in range(10)], "n": 11},
             "simulation": {"t_sim": 100.0, "dt": 1e-4}}
    assert validate_design(chain).network.n == 11
    with pytest.raises(InvalidDesign, match=r"graph\.n: 11 agents exceed"):
        validate_design(chain, limits=DesignLimits(max_agents=10))
    with pytest.raises(InvalidDesign, match="1e\\+06 steps exceed"):
        validate_design(chain, limits=DesignLimits(max_sim_steps=10**5))
    assert validate_design(chain).network.n == 11


def test_internal_error_body_has_no_traceback(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*_: Any, **__: Any) -> Any:
        raise RuntimeError("secret internal state")

    monkeypatch.setattr(gtp.service.http.sync, "run_task", broken)
    r = client.post("/v1/spectrum", content=PAPER_JSON.read_bytes(), headers=JSON)
    assert r.status_code == 500
    detail = r.json()["detail"]
    assert detail.startswith("internal error (request id ")
    assert r.headers["x-request-id"] in detail
    assert "Traceback" not in r.text and "secret" not in r.text


@pytest.mark.slow  # 2 s CPU
def test_unwritable_database_is_a_clear_startup_error(tmp_path: Path) -> None:
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("")
    # A subprocess with a timeout: if the check ever regressed, a server would start and block.
    done = subprocess.run([sys.executable, "-m", "gtp", "serve", "--port", "0", "--db",
                           str(blocker / "gtp.sqlite3")], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.startswith("error: db: cannot open the job store"), done.stderr
    assert "Traceback" not in done.stderr
