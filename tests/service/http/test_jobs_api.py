"""Every job and health route through TestClient: status codes, bodies, error messages; and 200
concurrent submissions against a real server."""

from __future__ import annotations

import asyncio
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from gtp.core.loading import validate_design
from gtp.core.tasks import run_task
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import ring_design, serve, wait_job

TERMINAL = ("succeeded", "failed", "cancelled")


def _app(tmp_path: Path, name: str = "jobs.sqlite3", **settings: Any) -> Any:
    return create_app(Settings(db=str(tmp_path / name), workers=2, **settings))


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with TestClient(_app(tmp_path_factory.mktemp("api"))) as c:
        yield c


def _wait(client: TestClient, job_id: str, timeout: float = 60, **params: Any) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        doc: dict[str, Any] = client.get(f"/v1/jobs/{job_id}", params=params).json()
        if doc["status"] in TERMINAL:
            return doc
        time.sleep(0.05)
    raise TimeoutError(job_id)


def _submit(client: TestClient, designs: list[Any], tasks: list[str] | None = None,
            **kw: Any) -> str:
    body: dict[str, Any] = {"designs": designs}
    if tasks is not None:
        body["tasks"] = tasks
    response = client.post("/v1/jobs", json=body, **kw)
    assert response.status_code == 202, response.text
    job_id: str = response.json()["id"]
    return job_id


def test_health_and_readiness(client: TestClient) -> None:
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz")
    assert ready.status_code == 200
    body = ready.json()
    assert body["ready"] and body["store"] and body["executor"]
    assert (body["executor_kind"], body["capacity"]) == ("local", 2)


def test_submit_then_results_match_the_sync_analysis(client: TestClient,
                                                     paper_document: dict[str, Any]) -> None:
    response = client.post("/v1/jobs", json={"designs": [paper_document], "tasks": ["spectrum"]})
    assert response.status_code == 202
    job = response.json()
    assert response.headers["location"] == f"/v1/jobs/{job['id']}"
    assert job["status"] in ("queued", "running")
    assert job["progress"] == {"done": 0, "cancelled": 0, "total": 1}
    done = _wait(client, job["id"])
    assert done["status"] == "succeeded"
    assert done["progress"] == {"done": 1, "cancelled": 0, "total": 1}
    expected = run_task("spectrum", validate_design(paper_document)).model_dump(mode="json")
    assert done["results"] == [
        {"design": 0, "task": "spectrum", "status": "done", "result": expected}
    ]
    assert client.post("/v1/spectrum", json=paper_document).json() == expected


def test_one_bad_design_fails_only_itself(client: TestClient,
                                          paper_document: dict[str, Any]) -> None:
    bad_graph = {**paper_document, "graph": {"adjacency": [[0, 0, 0], [0, 0, 0], [0, 0, 0]]}}
    job_id = _submit(client, [paper_document, bad_graph, "not a design", paper_document])
    done = _wait(client, job_id)
    assert done["status"] == "succeeded"
    by_design = {r["design"]: r for r in done["results"]}
    assert by_design[0]["status"] == by_design[3]["status"] == "done"
    assert by_design[1]["status"] == "error" and "result" not in by_design[1]
    assert by_design[1]["error"].startswith("designs[1]: ") and "spanning tree" in \
        by_design[1]["error"]
    assert by_design[2]["error"] == "designs[2]: must be a JSON/YAML object (a mapping)"


@pytest.mark.parametrize(("body", "message"), [
    ({"designs": [{}], "tasks": ["spectrum", "nope"]}, "tasks: unknown task 'nope'"),
    ({"designs": [{}], "tasks": ["spectrum", "spectrum"]}, "tasks: each task may be given once"),
    ({"designs": [{}], "tasks": []}, "tasks: "),
    ({"designs": []}, "designs: "),
    ({"tasks": ["spectrum"]}, "designs: "),
    ({"designs": [{}], "extra": 1}, "extra: "),
    ({"designs": [{}], "tasks": ["simulate"], "options": {"simulate": {"series": 0}}},
     "options.simulate.series: Input should be greater than or equal to 1"),
    ({"designs": [{}], "options": {"simulate": {"series": 2}}},
     "options.simulate: 'simulate' is not one of the job's tasks"),
    ({"designs": [{}], "tasks": ["margins"], "options": {"margins": {"bound": 0.1}}},
     "options.margins.bound: unknown option of 'margins' (available: sweep)"),
])
def test_invalid_job_requests_are_422_naming_the_field(client: TestClient, body: dict[str, Any],
                                                       message: str) -> None:
    response = client.post("/v1/jobs", json=body)
    assert response.status_code == 422
    assert message in response.json()["detail"]


def test_unknown_jobs_are_404(client: TestClient) -> None:
    for response in (client.get("/v1/jobs/nope"), client.delete("/v1/jobs/nope"),
                     client.post("/v1/jobs/nope/cancel")):
        assert response.status_code == 404
        assert response.json() == {"detail": "job 'nope' not found"}


def test_progress_only_and_listing_pages(client: TestClient,
                                         paper_document: dict[str, Any]) -> None:
    ids = [_submit(client, [paper_document]) for _ in range(3)]
    slim = _wait(client, ids[-1], results="false")
    assert slim["results"] == [] and slim["progress"]["total"] == 1
    first = client.get("/v1/jobs", params={"limit": 2}).json()
    assert first["limit"] == 2 and first["offset"] == 0 and first["total"] >= 3
    assert [j["id"] for j in first["jobs"]] == ids[::-1][:2]  # newest first
    assert first["next_offset"] == 2
    second = client.get("/v1/jobs", params={"limit": 2, "offset": 2}).json()
    assert second["jobs"][0]["id"] == ids[0]
    assert client.get("/v1/jobs", params={"limit": 0}).status_code == 422


def test_repeated_designs_are_served_from_the_cache(client: TestClient, tmp_path: Path) -> None:
    design = ring_design(12, skew=0.37)
    first = _wait(client, _submit(client, [design]))
    db = client.app.state.settings.db  # type: ignore[attr-defined]
    with sqlite3.connect(db) as con:
        cached = con.execute("SELECT count(*) FROM cache").fetchone()[0]
    # Same design spelt differently (defaults written out): same content hash.
    again = _wait(client, _submit(client, [{**design, "pair": 0}, design]))
    with sqlite3.connect(db) as con:
        assert con.execute("SELECT count(*) FROM cache").fetchone()[0] == cached
    assert [r["result"] for r in again["results"]] == [first["results"][0]["result"]] * 2


def test_task_options_reach_the_job_and_its_cache_key(client: TestClient,
                                                      paper_document: dict[str, Any]) -> None:
    """``options`` are what the route takes as query parameters: the same answer, and a result
    of its own in the cache (with and without the option are different answers)."""
    design = {**paper_document, "simulation": {"t_sim": 0.2, "controllers": ["dob"]}}
    body = {"designs": [design], "tasks": ["simulate"], "options": {"simulate": {"series": 2}}}
    response = client.post("/v1/jobs", json=body)
    assert response.status_code == 202, response.text
    with_series = _wait(client, response.json()["id"])["results"][0]["result"]
    sync = client.post("/v1/simulate?series=2", json=design).json()
    assert with_series["series"] == sync["series"] and len(with_series["series"]["t"]) == 3
    plain = _wait(client, _submit(client, [design], ["simulate"]))["results"][0]["result"]
    assert plain.get("series") is None and plain["controllers"] == with_series["controllers"]


def test_cancel_stops_queued_work(client: TestClient) -> None:
    designs = [ring_design(250 + k, skew=0.1) for k in range(30)]
    job_id = _submit(client, designs)
    response = client.post(f"/v1/jobs/{job_id}/cancel")
    assert response.status_code == 200 and response.json()["status"] == "cancelled"
    time.sleep(0.5)
    doc = client.get(f"/v1/jobs/{job_id}").json()
    assert doc["status"] == "cancelled"
    states = [r["status"] for r in doc["results"]]
    assert states.count("cancelled") >= 20 and "pending" not in states and "running" not in states
    # What ran and what was dropped are counted apart (not "30/30 done").
    assert doc["progress"] == {"done": 30 - states.count("cancelled"),
                               "cancelled": states.count("cancelled"), "total": 30}
    # Cancelling a finished job changes nothing.
    assert client.post(f"/v1/jobs/{job_id}/cancel").json()["status"] == "cancelled"


def test_delete_removes_the_job_and_its_results(client: TestClient) -> None:
    """DELETE deletes (it cancelled and kept the job until 0.2): every route then says 404,
    and the caller's list no longer has it; a running job is stopped first."""
    done = _wait(client, _submit(client, [ring_design(6)]))
    running = _submit(client, [ring_design(250 + k, skew=0.1) for k in range(10)])
    total = client.get("/v1/jobs").json()["total"]
    for job_id in (done["id"], running):
        deleted = client.delete(f"/v1/jobs/{job_id}")
        assert deleted.status_code == 204 and deleted.content == b""
        for method, path in (("GET", f"/v1/jobs/{job_id}"), ("DELETE", f"/v1/jobs/{job_id}"),
                             ("POST", f"/v1/jobs/{job_id}/cancel"),
                             ("GET", f"/v1/jobs/{job_id}/results/0/plots")):
            assert client.request(method, path).status_code == 404, (method, path)
    assert client.get("/v1/jobs").json()["total"] == total - 2


def test_task_timeout(tmp_path: Path) -> None:
    with TestClient(_app(tmp_path, task_timeout=0.1)) as client:
        slow = _wait(client, _submit(client, [ring_design(700, skew=0.2)]))  # ~2 s of work
        assert slow["status"] == "succeeded"  # the item failed, not the job
        assert slow["results"][0]["error"] == "task 'spectrum' timed out after 0.1 s"


def test_job_wall_time(tmp_path: Path) -> None:
    with TestClient(_app(tmp_path, job_wall_time=1.0)) as client:
        many = [ring_design(300 + k, skew=0.3) for k in range(40)]  # ~0.2 s each
        capped = _wait(client, _submit(client, many))
        assert capped["status"] == "failed"
        assert capped["error"] == "job exceeded its wall-time cap of 1 s"
        assert any(r.get("error") == capped["error"] for r in capped["results"])


def test_limits_refuse_before_any_work(tmp_path: Path, paper_document: dict[str, Any]) -> None:
    app = _app(tmp_path, max_designs=2, max_queued=3)
    client = TestClient(app)
    too_many = client.post("/v1/jobs", json={"designs": [paper_document] * 3})
    assert too_many.status_code == 413
    assert too_many.json()["detail"].startswith("designs: 3 designs exceed the limit of 2")
    client.post("/v1/jobs", json={"designs": [ring_design(150)] * 2})
    full = client.post("/v1/jobs", json={"designs": [paper_document] * 2})
    assert full.status_code == 503 and "queue is full" in full.json()["detail"]
    assert full.headers["retry-after"] == "30"
    app.state.jobs.stop()


def test_draining_server_refuses_new_jobs(tmp_path: Path,
                                          paper_document: dict[str, Any]) -> None:
    app = _app(tmp_path)
    with TestClient(app) as client:
        assert client.get("/readyz").status_code == 200
    refused = client.post("/v1/jobs", json={"designs": [paper_document]})
    assert refused.status_code == 503 and "shutting down" in refused.json()["detail"]
    assert client.get("/readyz").status_code == 503


def test_unusable_store_is_not_ready(tmp_path: Path, paper_document: dict[str, Any]) -> None:
    client = TestClient(_app(tmp_path, name="missing/dir/jobs.sqlite3"))
    ready = client.get("/readyz")
    assert ready.status_code == 503 and ready.json()["store"] is False
    refused = client.post("/v1/jobs", json={"designs": [paper_document]})
    assert refused.status_code == 503 and "cannot open the job store" in refused.json()["detail"]


def test_jobs_are_visible_only_to_their_owner(tmp_path: Path,
                                              paper_document: dict[str, Any]) -> None:
    app = _app(tmp_path, api_tokens="alice-token,bob-token")
    alice = {"Authorization": "Bearer alice-token"}
    bob = {"Authorization": "Bearer bob-token"}
    with TestClient(app) as client:
        assert client.post("/v1/jobs", json={"designs": [paper_document]}).status_code == 401
        job_id = _submit(client, [paper_document], headers=alice)
        assert client.get(f"/v1/jobs/{job_id}", headers=alice).status_code == 200
        assert client.get(f"/v1/jobs/{job_id}", headers=bob).status_code == 404
        assert client.delete(f"/v1/jobs/{job_id}", headers=bob).status_code == 404
        assert client.get("/v1/jobs", headers=bob).json()["jobs"] == []
        assert [j["id"] for j in client.get("/v1/jobs", headers=alice).json()["jobs"]] == [job_id]


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_200_concurrent_submissions_all_complete(tmp_path: Path,
                                                 paper_document: dict[str, Any]) -> None:
    designs = [{**paper_document, "axis": [1.0, 2.0, 3.0 + 0.01 * k]} for k in range(200)]

    async def submit_all(url: str) -> list[httpx.Response]:
        limits = httpx.Limits(max_connections=200)
        async with httpx.AsyncClient(base_url=url, timeout=60, limits=limits) as http:
            return await asyncio.gather(*(
                http.post("/v1/jobs", json={"designs": [d]}) for d in designs
            ))

    with serve(tmp_path / "jobs.sqlite3") as server, server.client() as client:
        responses = asyncio.run(submit_all(server.url))
        assert [r.status_code for r in responses] == [202] * 200
        ids = {r.json()["id"] for r in responses}
        assert len(ids) == 200
        finals = [wait_job(client, job_id, timeout=120) for job_id in ids]
    assert all(f["status"] == "succeeded" for f in finals)
    assert all(f["progress"] == {"done": 1, "cancelled": 0, "total": 1} for f in finals)


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_analyze_items_serve_their_figures(client: TestClient,
                                           paper_document: dict[str, Any]) -> None:
    short = {**paper_document, "simulation": {"t_sim": 5.0, "dt": 0.01}}
    job_id = _submit(client, [short], tasks=["spectrum", "analyze"])
    done = _wait(client, job_id, timeout=180)
    assert [(r["task"], r["status"]) for r in done["results"]] == [("spectrum", "done"),
                                                                   ("analyze", "done")]
    listing = client.get(f"/v1/jobs/{job_id}/results/0/plots")
    assert listing.status_code == 200
    plots = listing.json()["plots"]
    names = [p["name"] for p in plots]
    assert "fig02_05_spectrum" in names and len(names) == 7
    figure = client.get(plots[0]["url"])
    assert figure.status_code == 200 and figure.headers["content-type"] == "image/png"
    assert figure.content.startswith(b"\x89PNG")
    missing = client.get(f"/v1/jobs/{job_id}/results/0/plots/nope.png")
    assert missing.status_code == 404 and "available: fig02_05_spectrum" in missing.json()["detail"]
    no_analyze = client.get(f"/v1/jobs/{job_id}/results/1/plots")
    assert no_analyze.status_code == 404 and "no finished 'analyze'" in no_analyze.json()["detail"]
    assert client.get("/v1/jobs/nope/results/0/plots/x.png").status_code == 404


def test_sync_cache_answers_repeated_designs_from_memory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, paper_document: dict[str, Any]
) -> None:
    import gtp.service.http.sync
    from gtp.service.http.results_cache import SYNC_RESULTS

    calls: list[str] = []

    def counting(kind: str, design: Any, **options: Any) -> Any:
        calls.append(kind)
        return run_task(kind, design, **options)

    monkeypatch.setattr(gtp.service.http.sync, "run_task", counting)
    try:
        client = TestClient(_app(tmp_path, sync_cache=4))
        first = client.post("/v1/spectrum", json=paper_document).json()
        # Same design with a default written out: same content hash, no second computation.
        again = client.post("/v1/spectrum", json={**paper_document, "dimension": 3}).json()
        assert first == again and calls == ["spectrum"]
        other = {**paper_document, "axis": [1, 2, 4]}
        assert client.post("/v1/spectrum", json=other).json() != first
        assert calls == ["spectrum", "spectrum"]
    finally:
        SYNC_RESULTS.resize(0)
    TestClient(_app(tmp_path, name="off.sqlite3")).post("/v1/spectrum", json=paper_document)
    assert calls == ["spectrum"] * 3  # off by default: every request computes
