"""A Dask LocalCluster on loopback (2 worker processes) runs a 50-design job through the same
runner code path, with results identical to the local process pool."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gtp.service.batch.jobs import JobService
from gtp.service.schemas.jobs import JobRequest
from gtp.service.settings import Settings
from tests.helpers import ring_design

pytestmark = [pytest.mark.slow, pytest.mark.timeout(240)]

DESIGNS = 50


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def _run(settings: Settings) -> tuple[str, list[dict[str, Any]]]:
    service = JobService(settings)
    service.start()
    try:
        designs = [ring_design(5 + k, skew=0.05 * k) for k in range(DESIGNS)] + [{"graph": {}}]
        job = service.submit(JobRequest(designs=designs, tasks=["spectrum"]), owner=None)
        deadline = time.monotonic() + 120
        while (status := service.status(job.id, None)) is not None and \
                status.status in ("queued", "running"):
            assert time.monotonic() < deadline, "job did not finish"
            time.sleep(0.1)
        assert status is not None and status.status == "succeeded"
        kind = service.readiness().executor_kind
        assert kind is not None
        return kind, [r.model_dump() for r in status.results]
    finally:
        service.stop()


def test_dask_results_identical_to_local_pool(tmp_path: Path, scheduler: str) -> None:
    dask_kind, on_dask = _run(Settings(db=str(tmp_path / "dask.db"), dask=scheduler))
    local_kind, on_pool = _run(Settings(db=str(tmp_path / "local.db"), workers=2))
    assert (dask_kind, local_kind) == ("dask", "local")
    assert len(on_dask) == DESIGNS + 1
    assert [r["status"] for r in on_dask[:DESIGNS]] == ["done"] * DESIGNS
    assert on_dask[DESIGNS]["status"] == "error"  # the bad design fails on both the same way
    assert on_dask == on_pool
