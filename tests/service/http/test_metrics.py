"""/metrics (Prometheus text): request counts and latency by route template, task durations by
kind, solver failures, job queue depth; JSON log lines carrying request and job ids."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

import gtp.service.batch.jobs
from gtp.core import tasks
from gtp.errors import SolverFailure
from gtp.service.http.app import create_app
from gtp.service.http.observability import JsonFormatter, job_context, observe_task
from gtp.service.settings import Settings
from tests.helpers import PAPER_JSON

CYCLE4 = {"graph": {"laplacian": [[1, -1, 0, 0], [0, 1, -1, 0], [0, 0, 1, -1], [-1, 0, 0, 1]]}}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1))) as c:
        yield c
    # The app's log handler wrote to this test's captured stderr: do not leave it behind.
    root = logging.getLogger()
    for handler in [h for h in root.handlers if getattr(h, "_gtp_handler", False)]:
        root.removeHandler(handler)


def _sample(client: TestClient, name: str, **labels: str) -> float:
    text = client.get("/metrics").text
    for family in text_string_to_metric_families(text):
        for s in family.samples:
            if s.name == name and all(s.labels.get(k) == v for k, v in labels.items()):
                return float(s.value)
    return 0.0


def test_exposition_format(client: TestClient) -> None:
    r = client.get("/metrics")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/plain; version=")
    names = {f.name for f in text_string_to_metric_families(r.text)}
    assert {"gtp_http_requests", "gtp_http_request_duration_seconds", "gtp_task_duration_seconds",
            "gtp_solver_failures", "gtp_job_queue_depth", "process_resident_memory_bytes"} <= names
    assert "/metrics" not in client.get("/openapi.json").json()["paths"]


def test_requests_counted_by_route_template(client: TestClient) -> None:
    ok = {"method": "POST", "route": "/v1/spectrum", "status": "200"}
    before = _sample(client, "gtp_http_requests_total", **ok)
    latency = _sample(client, "gtp_http_request_duration_seconds_count", method="POST",
                      route="/v1/spectrum")
    assert client.post("/v1/spectrum", json=CYCLE4).status_code == 200
    assert client.post("/v1/spectrum", json={"graph": {}}).status_code == 422
    assert _sample(client, "gtp_http_requests_total", **ok) == before + 1
    assert _sample(client, "gtp_http_request_duration_seconds_count", method="POST",
                   route="/v1/spectrum") == latency + 2
    assert _sample(client, "gtp_http_requests_total", route="/v1/spectrum", status="422") >= 1

    client.get("/v1/jobs/abc123")
    client.get("/no/such/path/42")
    text = client.get("/metrics").text
    assert 'route="/v1/jobs/{job_id}"' in text
    assert "abc123" not in text and "/no/such/path" not in text  # ids never become labels
    assert _sample(client, "gtp_http_requests_total", route="unmatched", status="404") >= 1


def test_task_durations_by_kind(client: TestClient) -> None:
    before = _sample(client, "gtp_task_duration_seconds_count", kind="spectrum")
    ok = _sample(client, "gtp_tasks_total", kind="spectrum", outcome="ok")
    client.post("/v1/spectrum", content=PAPER_JSON.read_bytes(),
                headers={"content-type": "application/json"})
    assert _sample(client, "gtp_task_duration_seconds_count", kind="spectrum") == before + 1
    assert _sample(client, "gtp_tasks_total", kind="spectrum", outcome="ok") == ok + 1
    assert _sample(client, "gtp_task_duration_seconds_sum", kind="spectrum") > 0


def test_run_task_reports_to_observers(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[tuple[str, float, BaseException | None]] = []
    monkeypatch.setattr(tasks, "TASK_OBSERVERS", [lambda *a: seen.append(a)])
    from gtp.core.loading import validate_design

    tasks.run_task("spectrum", validate_design(CYCLE4))
    assert [(k, e) for k, _, e in seen] == [("spectrum", None)] and seen[0][1] > 0


def test_solver_failures_counted(client: TestClient) -> None:
    before = _sample(client, "gtp_solver_failures_total", kind="margins")
    errors = _sample(client, "gtp_tasks_total", kind="margins", outcome="error")
    observe_task("margins", 0.5, SolverFailure("worst_case", "IPOPT did not converge"))
    assert _sample(client, "gtp_solver_failures_total", kind="margins") == before + 1
    assert _sample(client, "gtp_tasks_total", kind="margins", outcome="error") == errors + 1


def test_job_queue_depth(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    # Hold the scheduler so the items stay queued: depth = what was submitted.
    monkeypatch.setattr(gtp.service.batch.jobs.JobRunner, "_step", lambda self: None)
    base = _sample(client, "gtp_job_queue_depth")
    r = client.post("/v1/jobs", json={"designs": [CYCLE4] * 3, "tasks": ["spectrum"]})
    assert r.status_code == 202
    assert _sample(client, "gtp_job_queue_depth") == base + 3
    client.post(f"/v1/jobs/{r.json()['id']}/cancel")
    assert _sample(client, "gtp_job_queue_depth") == base


def _log_lines(err: str) -> list[dict[str, Any]]:
    return [json.loads(line) for line in err.splitlines() if line.startswith("{")]


def test_json_request_log_with_request_id(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    app = create_app(Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1))
    try:
        with TestClient(app) as c:
            given = c.post("/v1/spectrum", json=CYCLE4, headers={"X-Request-ID": "ci-run-17"})
            fresh = c.post("/v1/spectrum", json=CYCLE4, headers={"X-Request-ID": "bad id\n"})
            job_id = c.post("/v1/jobs", json={"designs": [CYCLE4]}).json()["id"]
            c.get(f"/v1/jobs/{job_id}")
        requests = [e for e in _log_lines(capsys.readouterr().err)
                    if e["logger"] == "gtp.http" and e["message"] == "request"]
    finally:
        root = logging.getLogger()
        for handler in [h for h in root.handlers if getattr(h, "_gtp_handler", False)]:
            root.removeHandler(handler)
    assert given.headers["x-request-id"] == "ci-run-17"
    assert fresh.headers["x-request-id"] != "bad id\n" and len(fresh.headers["x-request-id"]) == 32
    by_id = {e["request_id"]: e for e in requests}
    entry = by_id["ci-run-17"]
    assert entry["route"] == "/v1/spectrum" and entry["status"] == 200
    assert entry["method"] == "POST" and entry["duration_ms"] > 0 and entry["level"] == "INFO"
    assert fresh.headers["x-request-id"] in by_id
    jobs = [(e["route"], e["status"]) for e in requests if e.get("job_id") == job_id]
    assert jobs == [("/v1/jobs", 202), ("/v1/jobs/{job_id}", 200)]


def test_json_formatter_job_id_extras_and_exceptions() -> None:
    fmt = JsonFormatter()
    record = logging.LogRecord("gtp.jobs", logging.WARNING, __file__, 1, "item %d failed", (3,),
                               None)
    record.task = "margins"
    with job_context("job-42"):
        entry = json.loads(fmt.format(record))
    assert entry["message"] == "item 3 failed" and entry["level"] == "WARNING"
    assert entry["job_id"] == "job-42" and entry["task"] == "margins"
    try:
        raise ValueError("boom")
    except ValueError:
        import sys

        record = logging.LogRecord("gtp", logging.ERROR, __file__, 1, "oops", (), sys.exc_info())
    entry = json.loads(fmt.format(record))
    assert "job_id" not in entry and "ValueError: boom" in entry["exception"]


_CHILD = """
import sys
from fastapi.testclient import TestClient
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
app = create_app(Settings(db=sys.argv[1], workers=1))
client = TestClient(app)  # no lifespan: the job runner is not needed here
for _ in range(int(sys.argv[2])):
    assert client.post("/v1/spectrum", json=%r).status_code == 200
print(client.get("/metrics").text)
"""


@pytest.mark.slow  # 5 s CPU
def test_metrics_sum_over_http_processes(tmp_path: Path) -> None:
    """PROMETHEUS_MULTIPROC_DIR: what `gtp serve --http-workers N` needs; a scrape of any
    process reports the requests of all of them."""
    import os
    import subprocess
    import sys

    shared = tmp_path / "prom"
    shared.mkdir()
    env = {**os.environ, "PROMETHEUS_MULTIPROC_DIR": str(shared)}
    texts = [subprocess.run([sys.executable, "-c", _CHILD % CYCLE4, str(tmp_path / "j.db"),
                             str(count)], env=env, capture_output=True, text=True, timeout=120,
                            check=True).stdout for count in (2, 3)]
    total = 0.0
    for family in text_string_to_metric_families(texts[-1]):
        for s in family.samples:
            if s.name == "gtp_http_requests_total" and s.labels == {
                    "method": "POST", "route": "/v1/spectrum", "status": "200"}:
                total += s.value
    assert total == 5


def test_text_log_format_keeps_the_fields() -> None:
    from gtp.service.http.observability import TextFormatter

    record = logging.LogRecord("gtp.http", logging.INFO, __file__, 1, "request", (), None)
    record.status = 200
    with job_context("job-7"):
        line = TextFormatter().format(record)
    assert "INFO gtp.http: request" in line and line.endswith("job_id=job-7 status=200")
