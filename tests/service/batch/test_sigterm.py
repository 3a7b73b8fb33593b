"""SIGTERM drains: the server stops taking work, re-queues running items in the store, exits 0;
a restart finishes the job with nothing lost."""

from __future__ import annotations

import signal
import sqlite3
import time
from pathlib import Path

import pytest

from tests.helpers import ring_design, serve, wait_job

pytestmark = [pytest.mark.slow, pytest.mark.integration, pytest.mark.timeout(240)]

DESIGNS = 60


def test_sigterm_requeues_running_items_and_restart_finishes(tmp_path: Path) -> None:
    db = tmp_path / "jobs.sqlite3"
    designs = [ring_design(250 + k % 30, skew=0.01 * k) for k in range(DESIGNS)]
    # No grace: every item running at SIGTERM must go back to pending rather than finish.
    with serve(db, env={"GTP_DRAIN_GRACE": "0"}) as server, server.client() as client:
        job_id = client.post("/v1/jobs", json={"designs": designs}).json()["id"]
        wait_job(client, job_id, timeout=60, until=("running",))
        time.sleep(0.5)
        server.process.send_signal(signal.SIGTERM)
        # uvicorn re-raises the signal once its shutdown (our drain) has completed.
        assert server.process.wait(timeout=60) in (0, -signal.SIGTERM), server.output()
        assert "Application shutdown complete" in server.output()
        assert "re-queued" in server.output()

    with sqlite3.connect(db) as con:
        states = dict(con.execute(
            "SELECT status, count(*) FROM items WHERE job_id = ? GROUP BY status", (job_id,)
        ).fetchall())
        job_status = con.execute("SELECT status FROM jobs WHERE id = ?", (job_id,)).fetchone()[0]
    assert "running" not in states  # every running item was handed back to the queue
    assert states.get("pending", 0) > 0 and sum(states.values()) == DESIGNS
    assert job_status == "running"

    with serve(db) as server, server.client() as client:
        final = wait_job(client, job_id, timeout=120)
        results = client.get(f"/v1/jobs/{job_id}").json()["results"]
    assert final["status"] == "succeeded"
    assert sorted(r["design"] for r in results) == list(range(DESIGNS))
    assert all(r["status"] == "done" for r in results)
