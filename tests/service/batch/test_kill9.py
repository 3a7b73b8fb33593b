"""kill -9 the server in the middle of a 120-design job; a restart on the same database finishes
it with every result present exactly once, and results stored before the crash are kept."""

from __future__ import annotations

import os
import signal
import sqlite3
import time
from pathlib import Path

import httpx
import pytest

from tests.helpers import kill_group, ring_design, serve, wait_job

pytestmark = [pytest.mark.slow, pytest.mark.integration, pytest.mark.timeout(240)]

DESIGNS = 120


def _designs() -> list[dict[str, object]]:
    # Distinct sizes and weights: no two designs share a cache key, each takes ~0.1 s.
    return [ring_design(250 + k % 40, skew=0.01 * k) for k in range(DESIGNS)]


def _wait_done(client: httpx.Client, job_id: str, at_least: int, timeout: float = 60) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        doc = client.get(f"/v1/jobs/{job_id}", params={"results": "false"}).json()
        if doc["progress"]["done"] >= at_least:
            return int(doc["progress"]["done"])
        time.sleep(0.05)
    raise TimeoutError(f"fewer than {at_least} results after {timeout} s")


def _stored(db: Path, job_id: str) -> dict[str, int]:
    with sqlite3.connect(db) as con:
        rows = con.execute(
            "SELECT status, count(*) FROM items WHERE job_id = ? GROUP BY status", (job_id,)
        ).fetchall()
    return dict(rows)


def test_kill9_then_restart_completes_every_result_once(tmp_path: Path) -> None:
    db = tmp_path / "jobs.sqlite3"
    with serve(db) as server, server.client() as client:
        response = client.post("/v1/jobs", json={"designs": _designs(), "tasks": ["spectrum"]})
        assert response.status_code == 202
        job_id = response.json()["id"]
        _wait_done(client, job_id, at_least=15)
        os.kill(server.process.pid, signal.SIGKILL)  # the crash: no shutdown code runs
        server.process.wait(timeout=10)
        kill_group(server.process)  # and its orphaned workers
    stored = _stored(db, job_id)
    assert 15 <= stored.get("done", 0) < DESIGNS, "the crash must hit a job in progress"
    with sqlite3.connect(db) as con:
        kept = dict(con.execute(
            "SELECT items.k, cache.result FROM items JOIN cache ON cache.key = items.key"
            " WHERE items.job_id = ? AND items.status = 'done'", (job_id,)
        ).fetchall())

    with serve(db) as server, server.client() as client:
        final = wait_job(client, job_id, timeout=120)
        assert final["status"] == "succeeded"
        assert final["progress"] == {"done": DESIGNS, "cancelled": 0, "total": DESIGNS}
        results = client.get(f"/v1/jobs/{job_id}").json()["results"]

    assert len(results) == DESIGNS
    assert sorted(r["design"] for r in results) == list(range(DESIGNS))  # none duplicated
    assert all(r["status"] == "done" and "result" in r for r in results)
    for r in results:  # each result belongs to its own design
        assert r["result"]["n"] == 250 + r["design"] % 40
    with sqlite3.connect(db) as con:
        rows = con.execute("SELECT count(*) FROM items WHERE job_id = ?", (job_id,)).fetchone()
        cached = con.execute("SELECT count(*) FROM cache").fetchone()
        after = dict(con.execute(
            "SELECT items.k, cache.result FROM items JOIN cache ON cache.key = items.key"
            " WHERE items.job_id = ?", (job_id,)
        ).fetchall())
    assert rows[0] == DESIGNS and cached[0] == DESIGNS
    assert all(after[k] == text for k, text in kept.items())  # stored results untouched
