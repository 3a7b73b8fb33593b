"""Synchronous requests: hopeless ones refused before they start, the series cap, and what the
worker path answers for a domain error and for a bug (no internals)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gtp.core.loading import validate_design
from gtp.core.schemas.spectrum import SpectrumResponse
from gtp.core.tasks import TASKS, Task
from gtp.core.tasks.context import DesignContext
from gtp.errors import InvalidDesign
from gtp.service.cost import estimate
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import ring_design


def run_invalid(ctx: DesignContext) -> SpectrumResponse:
    raise InvalidDesign("graph", "not this one")


def run_buggy(ctx: DesignContext) -> SpectrumResponse:
    raise RuntimeError("secret internal state")


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    for name in ("invalid", "buggy"):
        TASKS[name] = Task(name, "a test task", runner=f"{__name__}:run_{name}",
                           response="gtp.core.schemas.spectrum:SpectrumResponse")
    settings = Settings(db=str(tmp_path_factory.mktemp("sync") / "jobs.sqlite3"), workers=1,
                        sync_workers=1, max_series=100)
    try:
        with TestClient(create_app(settings)) as c:
            yield c
    finally:
        del TASKS["invalid"], TASKS["buggy"]


def test_the_paper_design_is_never_refused(paper_document: dict[str, Any]) -> None:
    design = validate_design(paper_document)
    for kind in ("spectrum", "margins", "simulate", "analyze"):
        assert estimate(kind, design, {})[0] < 30


def test_the_estimate_grows_with_agents_steps_and_series() -> None:
    small, big = validate_design(ring_design(20)), validate_design(ring_design(200))
    longer = validate_design({**ring_design(20), "simulation": {"t_sim": 1000.0}})
    assert estimate("margins", big, {})[0] > 100 * estimate("margins", small, {})[0]
    assert estimate("simulate", longer, {})[0] > 9 * estimate("simulate", small, {})[0]
    assert estimate("simulate", small, {"series": 10_000})[0] > estimate("simulate", small, {})[0]


def test_the_estimate_counts_the_sweep(paper_document: dict[str, Any]) -> None:
    """K sweep points are K more worst cases and certificates (the estimate ignored them)."""
    design = validate_design(paper_document)
    alone = estimate("margins", design, {})[0]
    assert estimate("margins", design, {"sweep": [0.001, 0.1]})[0] > 9 * alone
    assert estimate("margins", design, {"sweep": [0.001, 0.1, 200]}) [0] > 30


def test_a_hopeless_sweep_is_refused_at_once(client: TestClient,
                                             paper_document: dict[str, Any]) -> None:
    r = client.post("/v1/margins", params={"sweep": [0.001, 0.1, 200]}, json=paper_document)
    assert r.status_code == 422
    assert r.json()["detail"].startswith("sweep: the margins analysis of 5 agents needs about ")


@pytest.mark.parametrize(("path", "doc", "where"), [
    ("/v1/margins", ring_design(300), "graph"),
    ("/v1/simulate", ring_design(2000), "simulation"),
    ("/v1/analyze", ring_design(300), "simulation"),
])
def test_hopeless_requests_are_refused_before_they_start(
    client: TestClient, path: str, doc: dict[str, Any], where: str
) -> None:
    response = client.post(path, json=doc)
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert detail.startswith(f"{where}: the ")
    assert detail.endswith("over this server's synchronous deadline of 30 s (GTP_SYNC_TIMEOUT); "
                           "submit it as a batch job: POST /v1/jobs")


def test_series_is_capped(client: TestClient, paper_document: dict[str, Any]) -> None:
    r = client.post("/v1/simulate", params={"series": 101}, json=paper_document)
    assert r.status_code == 422
    assert r.json()["detail"] == "series: 101 samples exceed this server's limit of 100 " \
                                 "(GTP_MAX_SERIES)"
    doc = {**paper_document, "simulation": {**paper_document["simulation"], "series": 500}}
    r = client.post("/v1/analyze", json=doc)
    assert r.status_code == 422 and r.json()["detail"].startswith("simulation.series: 500 ")


def test_a_domain_error_in_a_worker_is_a_422(client: TestClient) -> None:
    r = client.post("/v1/invalid", json=ring_design(40))  # above inline_agents: a worker
    assert r.status_code == 422 and r.json() == {"detail": "graph: not this one"}


def test_a_bug_in_a_worker_shows_no_internals(client: TestClient) -> None:
    r = client.post("/v1/buggy", json=ring_design(40))
    assert r.status_code == 500
    detail = r.json()["detail"]
    assert detail.startswith("internal error while running task 'buggy' (reference ")
    assert "secret" not in r.text and "RuntimeError" not in r.text
    # The worker lives on: the next request is served.
    assert client.post("/v1/spectrum", json=ring_design(40)).status_code == 200


def test_settings_defaults() -> None:
    s = Settings(db=str(Path("unused.sqlite3")))
    assert (s.sync_timeout, s.max_series) == (30.0, 10_000) and s.sync_workers >= 1
