"""Job figures and reports render in a stoppable worker under the synchronous deadline, never in
the HTTP process and behind no global lock (issue 22, finding 3: a second report waited 17.7 s
behind an n = 20 one; the server burned 3.4 CPU-s more after its client left)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

import gtp.core.tasks.simulate as simulate_task
from gtp.service.http.app import create_app
from gtp.service.settings import Settings
from tests.helpers import PAPER_JSON

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = Settings(db=str(tmp_path / "jobs.sqlite3"), workers=1, sync_workers=2,
                        sync_timeout=2)
    with TestClient(create_app(settings)) as c:
        yield c


def _analyzed(client: TestClient, designs: list[dict[str, Any]]) -> str:
    job = client.post("/v1/jobs", json={"designs": designs, "tasks": ["analyze"]}).json()
    deadline = time.monotonic() + 240
    while client.get(f"/v1/jobs/{job['id']}").json()["status"] != "succeeded":
        assert time.monotonic() < deadline
        time.sleep(0.2)
    job_id: str = job["id"]
    return job_id


def test_rendering_is_stopped_at_the_deadline_and_not_done_here(
        client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    """A report re-simulates its design and builds its plots (seconds): past the 2 s deadline
    it is a 503 naming it, for figures and report alike; the HTTP process never rendered
    anything itself, nothing half-written is left, and the workers still answer."""
    import json

    def not_here(*_: Any) -> None:
        raise AssertionError("rendered in the HTTP process")

    # Both renderings re-simulate first (9-13 s for the paper on a quiet machine): patched here
    # only, since the workers come from the forkserver's own imports. (Patching the rendering
    # functions themselves made them unpicklable: the calls never reached a worker.)
    monkeypatch.setattr(simulate_task, "run_simulation", not_here)
    paper = json.loads(PAPER_JSON.read_text())
    job_id = _analyzed(client, [paper])
    for route in ("report.html", "plots", "plots/fig05_reference_patterns.png"):
        late = client.get(f"/v1/jobs/{job_id}/results/0/{route}")
        assert late.status_code == 503, late.text[:200]
        assert late.json()["detail"].startswith("the rendering did not finish within this "
                                                "server's synchronous deadline of 2 s")
    plots_root = Path(client.app.state.jobs.plots_root)  # type: ignore[attr-defined]
    assert [p.name for p in plots_root.iterdir() if "tmp" not in p.name] == []
    assert client.post("/v1/spectrum", json=paper).status_code == 200
