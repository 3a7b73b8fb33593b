"""The probabilistic job gives identical results with 1 worker, 2 workers and on a Dask cluster
(where its chunks are spread over the cluster's workers)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gtp.service.batch.jobs import JobService
from gtp.service.schemas.jobs import JobRequest
from gtp.service.settings import Settings
from tests.helpers import PAPER_JSON

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]

OPTIONS = {"probabilistic": {"samples": 2500}}  # three chunks of samples


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def _run(settings: Settings) -> list[dict[str, Any]]:
    service = JobService(settings)
    service.start()
    try:
        paper = json.loads(PAPER_JSON.read_text())
        other = paper | {"uncertainty": {"bound": 1e-3, "distribution": "normal"}}
        request = JobRequest(designs=[paper, other], tasks=["probabilistic"], options=OPTIONS)
        job = service.submit(request, owner=None)
        deadline = time.monotonic() + 240
        while (status := service.status(job.id, None)) is not None and \
                status.status in ("queued", "running"):
            assert time.monotonic() < deadline, "job did not finish"
            time.sleep(0.2)
        assert status is not None and status.status == "succeeded", status
        return [r.model_dump() for r in status.results]
    finally:
        service.stop()


def test_same_results_on_one_two_workers_and_dask(tmp_path: Path, scheduler: str) -> None:
    one = _run(Settings(db=str(tmp_path / "one.db"), workers=1))
    two = _run(Settings(db=str(tmp_path / "two.db"), workers=2))
    dask = _run(Settings(db=str(tmp_path / "dask.db"), dask=scheduler))
    assert [r["status"] for r in one] == ["done", "done"]
    assert one[0]["result"]["samples"] == 2500
    assert one == two == dask
